"""Sample-exact times at MHz rates, in integer nanoseconds.

A float64 number of seconds since 1970 has a resolution of about 240 ns today, coarser
than one sample period at 5 MHz (200 ns). aeproc therefore never turns an event time into
float seconds on its way: a time is the trace start in integer nanoseconds
(``trace.stats.starttime.ns``) plus a sample index converted with integer arithmetic.

The rule
--------
The time of sample ``k`` of a trace sampled at ``fs`` is::

    t_ns(k) = start_ns + round_half_even(k * 1e9 / fs)

evaluated exactly (integer or rational arithmetic on the binary value of ``fs``), each
sample from the trace start, never by accumulating periods. Consequences:

- When the period is a whole number of nanoseconds (``1e9 / fs`` an integer: 5 MHz →
  200 ns, 4 MHz → 250 ns, 3.90625 MHz → 256 ns, 2.5 MHz → 400 ns, 1 MHz, 500 kHz, …)
  every sample time is exact.
- Otherwise (3 MHz → 333.3… ns) each sample time is the exact time rounded to the nearest
  nanosecond: error ≤ 0.5 ns, the same for sample 10 and sample 10¹⁰ (no drift).
- :func:`sample_index` inverts it: ``sample_index(start_ns, t_ns(k), fs) == k`` for every
  ``k`` as long as the period exceeds 1 ns (``fs`` < 1 GHz).

Examples
--------
>>> onset_ns_from(1_000_000_000_000_000_000, 3, fs=5e6)
1000000000000000600
>>> sample_index(1_000_000_000_000_000_000, 1000000000000000600, fs=5e6)
3
"""

from __future__ import annotations

from fractions import Fraction
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from aeproc.core.errors import AeprocError
from models._checks import positive

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Trace

__all__ = [
    "NS_PER_S",
    "is_whole_ns_period",
    "ns_to_samples",
    "onset_ns",
    "onset_ns_from",
    "period_ns",
    "sample_index",
    "samples_to_ns",
]

NS_PER_S = 1_000_000_000
_Rounding = Literal["nearest", "floor", "ceil"]
_ROUNDINGS = ("nearest", "floor", "ceil")


def _rate(fs: Any) -> Fraction:
    """The exact rational value of a sampling rate (Hz), validated."""
    return Fraction(positive("fs", fs, unit="Hz", error=AeprocError))


def period_ns(fs: float) -> Fraction:
    """Return the sample period in nanoseconds as an exact fraction.

    Examples
    --------
    >>> period_ns(5e6)
    Fraction(200, 1)
    >>> period_ns(3e6)
    Fraction(1000, 3)
    """
    return NS_PER_S / _rate(fs)


def is_whole_ns_period(fs: float) -> bool:
    """True when ``1e9 / fs`` is an integer, so that every sample time is exact in ns."""
    return period_ns(fs).denominator == 1


def _div_round(num: Any, den: int, rounding: _Rounding) -> Any:
    """Integer division of (arrays of) Python/NumPy ints with the given rounding."""
    if rounding not in _ROUNDINGS:  # an unknown word must not silently mean "nearest"
        raise AeprocError(f"Unknown rounding {rounding!r}, must be one of: "
                          f"{', '.join(_ROUNDINGS)}")
    q, r = divmod(num, den)
    if rounding == "floor":
        return q
    if rounding == "ceil":
        return q + (r != 0)
    # nearest, ties to even
    twice = 2 * r
    up = (twice > den) | ((twice == den) & (q % 2 == 1))
    return q + up


def _scale(x: Any, num: int, den: int, rounding: _Rounding, what: str) -> Any:
    """``x * num / den`` rounded to an integer, exactly (int, or int64 array for arrays)."""
    if np.ndim(x) == 0:
        return int(_div_round(int(x) * num, den, rounding))
    a = np.asarray(x)
    if a.dtype.kind not in "iu":
        raise AeprocError(f"{what} must be integers, got dtype {a.dtype}")
    a = a.astype(np.int64)
    if a.size:
        big = max(abs(int(a.max())), abs(int(a.min())))
        if (big * num + den - 1) // den >= 2**63:
            raise AeprocError(f"{what} up to {big} scaled by {num}/{den} overflow int64; the "
                              f"results must stay below 2**63 (about 292 years in ns)")
    if num < 2**31 and den < 2**31:
        # x = h*den + r, so x*num/den = h*num + r*num/den with r*num < 2**62: no overflow
        h, r = np.divmod(a, den)
        return h * num + _div_round(r * num, den, rounding)
    # huge numerator or denominator: exact Python integers (slower, rare)
    out = [int(_div_round(int(v) * num, den, rounding)) for v in a.ravel()]
    return np.asarray(out, dtype=np.int64).reshape(a.shape)


def samples_to_ns(n_samples: Any, fs: float, *, rounding: _Rounding = "nearest") -> Any:
    """Return ``n_samples * 1e9 / fs`` as integer nanoseconds (int or int64 array).

    Exact integer arithmetic on the binary value of ``fs``; ``rounding`` says how a
    result that is not a whole nanosecond is rounded (``"nearest"``: half to even).
    """
    rate = _rate(fs)  # fs = p / q exactly
    return _scale(n_samples, NS_PER_S * rate.denominator, rate.numerator, rounding,
                  "sample indices")


def ns_to_samples(duration_ns: Any, fs: float, *, rounding: _Rounding = "nearest") -> Any:
    """Return ``duration_ns * fs / 1e9`` as a whole number of samples (int or int64 array)."""
    rate = _rate(fs)
    return _scale(duration_ns, rate.numerator, NS_PER_S * rate.denominator, rounding,
                  "durations in ns")


def onset_ns_from(start_ns: int, sample_index: Any, *, fs: float) -> Any:
    """Return ``start_ns + round(sample_index * 1e9 / fs)`` in integer ns (see module rule)."""
    return start_ns + samples_to_ns(sample_index, fs)


def onset_ns(trace: Trace, sample_index: Any) -> Any:
    """Return the time (int ns since 1970) of sample(s) ``sample_index`` of ``trace``.

    Parameters
    ----------
    trace : obspy.Trace
        Its ``stats.starttime.ns`` and ``stats.sampling_rate`` are used.
    sample_index : int or array of int
        Index (or indices) into ``trace.data``.

    Returns
    -------
    int or numpy.ndarray of int64
        Exact when the sample period is a whole number of ns, else within 0.5 ns.

    Examples
    --------
    >>> import numpy as np
    >>> from obspy import Trace, UTCDateTime
    >>> tr = Trace(np.zeros(10), header={"sampling_rate": 5e6,
    ...            "starttime": UTCDateTime(ns=1_700_000_000_000_000_100)})
    >>> onset_ns(tr, 7)
    1700000000000001500
    """
    return onset_ns_from(int(trace.stats.starttime.ns), sample_index, fs=trace.stats.sampling_rate)


def sample_index(
    start_ns: int, time_ns: Any, *, fs: float, rounding: _Rounding = "nearest"
) -> Any:
    """Return the sample index at ``time_ns`` of a trace starting at ``start_ns``.

    ``rounding="nearest"`` inverts :func:`onset_ns_from` exactly; ``"ceil"`` gives the
    first sample at or after ``time_ns``, ``"floor"`` the last sample at or before it.
    """
    if np.ndim(time_ns) == 0:
        return ns_to_samples(int(time_ns) - int(start_ns), fs, rounding=rounding)
    return ns_to_samples(np.asarray(time_ns, dtype=np.int64) - int(start_ns), fs, rounding=rounding)
