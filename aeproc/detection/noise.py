"""Noise levels and the detection threshold of a trace.

**Burst-free noise** (:func:`burst_free_sigma`, the default): the record is cut into
blocks of :data:`NOISE_BLOCK_SAMPLES` samples (at most :data:`NOISE_MAX_BLOCKS` of them,
evenly spread, so the cost does not grow with the record); each block's standard
deviation ``s_b`` about its own mean is computed. For Gaussian noise of standard deviation
σ, ``n·s_b²/σ² ~ χ²(n − 1)`` exactly; a block that holds any part of a burst has a larger
``s_b``. Two steps:

1. ``σ₀ = q_0.1(s_b) / c(0.1)``, the 10 % quantile of the block deviations divided by
   the same quantile of a pure-noise block, ``c(p) = sqrt(χ²_p(n − 1)/n)``: exact when
   at most a few per cent of the blocks hold bursts, and at most ~1 % high when half of
   them do (the 10 % quantile of the whole is then the 20 % one of the quiet blocks);
2. ``σ = median{s_b : s_b ≤ σ₀·(1 + 2·δ)} / c(0.5·F(2))``, ``δ = 1/sqrt(2n)`` the
   relative spread of one block's deviation: the median of the blocks that look like
   noise, corrected for the truncation at +2 spreads (``F`` the normal CDF).

On a dense record of decaying bursts (one every ~4 ms, SNR 2–200) the whole-record MAD
(:func:`noise_sigma`, what ``threshold_sigma`` used before) is 18 % high; this estimate is
within 1 % (``tests/aeproc/detection/test_noise.py``). It fails only when nearly every
block holds a burst (fewer than ~10 % quiet blocks): then give ``threshold_V``.

**A noise track** (:func:`noise_track`): the same estimate in consecutive windows of
``noise_window_s`` for long records whose noise level drifts (temperature, gain,
machine noise); the detector then takes each window's own threshold (piecewise
constant: each sample against its window's), and each hit's tails its window's σ.

:func:`trace_threshold` turns a :class:`~aeproc.settings.HitDefinition` into volts for one
trace: as given, from dB_AE at the sensor, ``threshold_sigma`` burst-free sigmas, or —
nothing given — :data:`~aeproc.settings.detection.DEFAULT_THRESHOLD_SIGMA` (6) of them.
Six sigmas because Gaussian noise exceeds ±6σ with probability 2·10⁻⁹ per sample (0.002
false triggers per second at 1 MHz) while 5σ gives 0.6 per second and 4σ 63; a fixed
dB_AE (the Vallen/MISTRAS habit, e.g. 40 dB_AE) means nothing without the system's noise
and gain, which this file does know. The threshold is logged in V, dB_AE and σ.
"""

# ruff: noqa: N815  (unit suffixes such as _V are the project convention)
from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._pages import releasable, release
from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError
from aeproc.detection.blocks import read_block, source_length
from aeproc.detection.hits import amplitude_dBAE, threshold_from_dBAE
from aeproc.settings.detection import DEFAULT_THRESHOLD_SIGMA

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Trace

    from aeproc.settings.detection import HitDefinition

__all__ = [
    "LOW_THRESHOLD_SIGMA",
    "NOISE_BLOCK_SAMPLES",
    "NOISE_MAX_BLOCKS",
    "TRACK_MAX_BLOCKS",
    "TraceThreshold",
    "burst_free_sigma",
    "noise_sigma",
    "noise_threshold",
    "noise_track",
    "trace_threshold",
]

log = get_logger(__name__)

#: 1 / Φ⁻¹(3/4): turns a median absolute deviation into a Gaussian standard deviation.
MAD_TO_SIGMA = 1.4826
#: Samples per noise block (1 ms at 1 MHz; the spread of one block's sigma is 2.2 %).
NOISE_BLOCK_SAMPLES = 1024
#: Most blocks one estimate reads (evenly spread): 4·10⁶ samples, whatever the record.
NOISE_MAX_BLOCKS = 4096
#: Most blocks per window of the detector's noise track (``noise_window_s``): the median
#: of 512 block sigmas has a spread of ~0.1 %, and a 1 s window at 1 MHz is read at 1/2.
TRACK_MAX_BLOCKS = 512
#: A threshold below this many noise sigmas is warned about (63 noise crossings/s at 1 MHz).
LOW_THRESHOLD_SIGMA = 4.0
#: Fewest blocks an estimate needs (a window of a noise track included).
_MIN_BLOCKS = 8


def noise_sigma(x: Any) -> float:
    """Robust noise standard deviation 1.4826 × MAD of samples ``x`` (V), whole record.

    Bursts bias it upwards on dense records; :func:`burst_free_sigma` excludes them.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> round(noise_sigma(rng.normal(0, 0.01, 100_000)), 4)
    0.01
    """
    x = np.asarray(x, dtype=np.float64)
    return MAD_TO_SIGMA * float(np.median(np.abs(x - np.median(x))))


#: ``0.5·F(2)``, ``F`` the standard normal CDF: ``0.5 * float(scipy.special.ndtr(2.0))``, the
#: same double (tested), so the default estimate imports no ``scipy.special``.
_HALF_NORMAL_CDF_2 = 0.4886249340259104
#: ``_chi_quantile(p, n)`` for the default block length, as scipy computes it (the same
#: doubles, tested against ``scipy.special.gammaincinv``); other ``(p, n)`` are computed.
_CHI_QUANTILES: dict[tuple[float, int], float] = {
    (0.1, NOISE_BLOCK_SAMPLES): 0.9710039406128408,
    (_HALF_NORMAL_CDF_2, NOISE_BLOCK_SAMPLES): 0.998555863779871,
}


def _chi_quantile(p: float, n: int) -> float:
    """``sqrt(χ²_p(n − 1)/n)``: the ``p`` quantile of a pure-noise block's sigma / σ."""
    known = _CHI_QUANTILES.get((p, n))
    if known is not None:
        return known
    # scipy.stats.chi2.ppf(p, k) is 2·gammaincinv(k/2, p); scipy.special avoids importing
    # scipy.stats (seconds of start-up for every command)
    from scipy.special import gammaincinv

    return math.sqrt(2.0 * float(gammaincinv(0.5 * (n - 1), p)) / n)


def _sigma_from_blocks(s: np.ndarray, n: int) -> float:
    """The two-step estimate of the module docstring from block deviations ``s``."""
    s0 = float(np.quantile(s, 0.1)) / _chi_quantile(0.1, n)
    keep = s[s <= s0 * (1.0 + 2.0 / math.sqrt(2.0 * n))]
    if len(keep) == 0:
        return s0
    return float(np.median(keep)) / _chi_quantile(_HALF_NORMAL_CDF_2, n)


def _block_sigmas(x: Any, lo: int, hi: int, *, block: int, max_blocks: int,
                  name: str) -> np.ndarray:
    """Standard deviations of (at most ``max_blocks``, evenly spread) blocks of ``x[lo:hi]``."""
    m = (hi - lo) // block
    if m <= max_blocks:  # every block: one read of the span
        y = read_block(x, lo, lo + m * block, name=name).astype(np.float64)
        return y.reshape(m, block).std(axis=1)
    starts = lo + np.linspace(0, (m - 1) * block, max_blocks).astype(np.int64)
    if isinstance(x, np.ndarray):
        # each block is a contiguous slice copied (and widened) into its row: no index
        # array of max_blocks × block int64s and no gather (same samples, same order).
        # A memory map: a sparse read maps whole page-cache folios (~0.4 MB a touch), so
        # its pages are released every 32 blocks
        y = np.empty((len(starts), block))
        step = 32 if releasable(x) else len(starts)
        xv = x.view(np.ndarray)  # a plain view: slices of a memmap object cost ~10 µs each
        for r, a in enumerate(starts.tolist()):
            y[r] = xv[a:a + block]
            if r % step == step - 1:
                release(x)
        release(x)
        if not np.isfinite(y).all():
            read_block(x, lo, hi, name=name)  # raises, naming the first bad sample
        return y.std(axis=1)
    return np.array([read_block(x, int(a), int(a) + block, name=name).astype(np.float64).std()
                     for a in starts.tolist()])


def burst_free_sigma(x: Any, *, block_samples: int = NOISE_BLOCK_SAMPLES,
                     max_blocks: int = NOISE_MAX_BLOCKS, name: str = "x") -> float:
    """Noise standard deviation of a record, bursts excluded (V), as the module says.

    Parameters
    ----------
    x : array-like, 1-D, or list of them
        Samples in volts (any sliceable source, or the gap-free segments of one trace,
        whose blocks are pooled).
    block_samples : int
        Samples per block (≥ 16).
    max_blocks : int
        Most blocks read (evenly spread over the record).
    name : str
        Record name for error messages.

    Returns
    -------
    float
        σ in volts (0.0 for a constant record).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(0, 0.01, 200_000)
    >>> x[::4000] += 1.0  # spikes: the whole-record MAD would not notice, std would
    >>> round(burst_free_sigma(x), 4)
    0.01
    """
    parts = x if isinstance(x, list) else [x]
    if isinstance(block_samples, bool) or int(block_samples) < 16:
        raise AeprocError(f"block_samples must be an integer ≥ 16, got {block_samples!r}")
    block = int(block_samples)
    lengths = [source_length(p, name=name) for p in parts]
    total = sum(n // block for n in lengths)
    if total < _MIN_BLOCKS:  # too short for blocks: the whole-record MAD
        return noise_sigma(np.concatenate([np.asarray(p[:], dtype=np.float64) for p in parts]))
    s = np.concatenate([
        _block_sigmas(p, 0, n, block=block, name=name,
                      max_blocks=max(1, math.ceil(max_blocks * (n // block) / total)))
        for p, n in zip(parts, lengths, strict=True) if n >= block])
    return _sigma_from_blocks(s, block)


def noise_track(x: Any, *, window_samples: int, block_samples: int = NOISE_BLOCK_SAMPLES,
                max_blocks: int = NOISE_MAX_BLOCKS,
                name: str = "x") -> tuple[np.ndarray, np.ndarray]:
    """Burst-free noise sigma in consecutive windows of a record (a slowly varying level).

    Parameters
    ----------
    x : array-like, 1-D
        Samples in volts (any sliceable source).
    window_samples : int
        Window length in samples; at least 8 noise blocks. The last window takes the
        remainder (or joins the previous one when shorter than half a window).
    block_samples : int
        Samples per noise block.
    max_blocks : int
        Most blocks read per window (evenly spread): the detector reads
        :data:`TRACK_MAX_BLOCKS`, a fraction of a long window.
    name : str
        Record name for error messages.

    Returns
    -------
    edges : ndarray of int64
        Window edges, ``edges[0] = 0``, ``edges[-1] = len(x)``.
    sigma : ndarray of float64
        σ of each window (V), ``len(edges) - 1`` values.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> x = np.r_[rng.normal(0, 1.0, 50_000), rng.normal(0, 2.0, 50_000)]
    >>> edges, sig = noise_track(x, window_samples=50_000)
    >>> edges.tolist(), np.round(sig, 1).tolist()
    ([0, 50000, 100000], [1.0, 2.0])
    """
    n = source_length(x, name=name)
    block = int(block_samples)
    w = int(window_samples)
    if isinstance(window_samples, bool) or w < _MIN_BLOCKS * block:
        raise AeprocError(f"{name}: the noise window must hold at least {_MIN_BLOCKS} blocks of "
                          f"{block} samples ({_MIN_BLOCKS * block}), got {window_samples!r}")
    edges = [*range(0, n, w), n]
    if len(edges) > 2 and edges[-1] - edges[-2] < w // 2:
        del edges[-2]
    sig = [_sigma_from_blocks(_block_sigmas(x, a, b, block=block, max_blocks=int(max_blocks),
                                            name=name), block)
           if (b - a) // block >= _MIN_BLOCKS else noise_sigma(read_block(x, a, b, name=name))
           for a, b in itertools.pairwise(edges)]
    return np.asarray(edges, dtype=np.int64), np.asarray(sig, dtype=np.float64)


def noise_threshold(traces: list[Trace], *, k: float) -> float:
    """``k`` burst-free noise standard deviations of the noisiest trace, in V.

    Examples
    --------
    >>> from obspy import Trace
    >>> rng = np.random.default_rng(0)
    >>> round(noise_threshold([Trace(rng.normal(0, 0.01, 100_000))], k=5.0), 3)
    0.05
    """
    sig = max((burst_free_sigma(tr.data, name=tr.id) for tr in traces), default=0.0)
    if sig <= 0:
        raise AeprocError(f"traces {[t.id for t in traces]} are constant: give threshold_V")
    return k * sig


@dataclass(frozen=True)
class TraceThreshold:
    """The threshold of one trace and the noise it was judged against.

    Attributes
    ----------
    threshold_V : float or None
        Threshold in volts as recorded (None: STA/LTA without a threshold).
    sigma_V : float
        Burst-free noise sigma of the trace (V).
    source : str
        ``"threshold_V"``, ``"threshold_dBAE"``, ``"threshold_sigma"`` or ``"default"``.
    """

    threshold_V: float | None
    sigma_V: float
    source: str


def _given_threshold(hits: HitDefinition, gain_dB: float, name: str) -> tuple[float, str] | None:
    if hits.threshold_V is not None:
        return hits.threshold_V, "threshold_V"
    if hits.threshold_dBAE is not None:
        v = threshold_from_dBAE(hits.threshold_dBAE, gain_dB=gain_dB)
        if not (np.isfinite(v) and v > 0):
            raise AeprocError(f"{name}: threshold_dBAE={hits.threshold_dBAE!r} with gain "
                              f"{gain_dB:g} dB is {v!r} V; give a threshold a recorder can hold")
        return v, "threshold_dBAE"
    return None


def trace_threshold(hits: HitDefinition, segments: list[Any], *, gain_dB: float, name: str,
                    automatic: bool = True) -> TraceThreshold:
    """The threshold of one trace (its gap-free ``segments``: Traces or arrays) and its noise.

    ``automatic``: with no threshold given, take ``DEFAULT_THRESHOLD_SIGMA`` burst-free
    sigmas (the threshold detector); otherwise leave it None (STA/LTA). Warns when the
    threshold is below :data:`LOW_THRESHOLD_SIGMA` noise sigmas.
    """
    data = [getattr(s, "data", s) for s in segments]
    sig = burst_free_sigma(data, name=name)
    given = _given_threshold(hits, gain_dB, name)
    if given is None:
        k = hits.threshold_sigma
        source = "threshold_sigma"
        if k is None:
            if not automatic:
                return TraceThreshold(None, sig, "none")
            k, source = DEFAULT_THRESHOLD_SIGMA, "default"
        if sig <= 0:
            raise AeprocError(f"{name} is constant (noise sigma 0): give threshold_V")
        thr = float(k) * sig
    else:
        thr, source = given
    db = float(amplitude_dBAE(thr, gain_dB=gain_dB))
    log.info("%s: threshold %.4g V = %.1f dB_AE = %.2f σ of the burst-free noise (σ = %.4g V, "
             "%s)", name, thr, db, thr / sig if sig > 0 else math.inf, sig, source)
    if sig > 0 and thr < LOW_THRESHOLD_SIGMA * sig:
        msg = (f"{name}: the threshold {thr:.4g} V ({db:.1f} dB_AE) is only {thr / sig:.2f} σ "
               f"of the noise (σ = {sig:.4g} V): noise alone crosses it "
               f"{_crossing_fraction(thr / sig):.2%} of the time, so hits run together; "
               f"use ≥ {LOW_THRESHOLD_SIGMA:g} σ (threshold_sigma=6 is the default)")
        warnings.warn(msg, stacklevel=2)
        log.warning(msg)
    return TraceThreshold(thr, sig, source)


def _crossing_fraction(k: float) -> float:
    """P(|n| ≥ kσ) for Gaussian noise."""
    return math.erfc(k / math.sqrt(2.0))
