"""Onset refinement with the Akaike Information Criterion picker (array layer).

A threshold trigger fires when the wave has already grown to the threshold: for a
wave that rises out of the noise over tens of samples it is late by that rise. The
AIC picker (Maeda 1985, *Zisin (J. Seismol. Soc. Japan)* 38, 365–379; for AE:
Kurz et al. 2005, *Ultrasonics* 43, 538–546) finds instead the sample that
best splits a window into two stationary parts, noise and signal, directly on the
waveform:

    AIC(k) = k·log(var(x[0:k])) + (N − k − 1)·log(var(x[k+1:N])),   2 ≤ k ≤ N − 3,

(Python slices; ``var`` the population variance), and the onset is the first
``k`` minimising it. ``k`` is bounded so that both parts hold at least two samples.
The window runs from ``lo``, ``pretrigger_samples`` before the threshold trigger
(but not before the record or segment start, nor into the previous hit: at least
its last crossing + 1), to ``hi``, the hit's peak sample — or ``post_samples``
after the trigger if that is later, so that a hit that peaks a sample or two after
its trigger still leaves a signal part to estimate, but never beyond the hit's
last crossing — inclusive: ``N = hi − lo + 1``.

**O(N) per window.** With the window centred on its mean (``y = x − mean``, which
removes the cancellation of ``Σy²/n − (Σy/n)²``) and the cumulative sums
``C1[j] = Σ_{i<j} y_i``, ``C2[j] = Σ_{i<j} y_i²`` (``C[0] = 0``), every variance
is a difference of two prefix sums:

    var(x[0:k])   = C2[k]/k − (C1[k]/k)²
    var(x[k+1:N]) = (C2[N] − C2[k+1])/b − ((C1[N] − C1[k+1])/b)²,   b = N − k − 1,

so the whole curve costs two cumulative sums. Windows are processed many at a
time: padded into 2-D arrays of power-of-two widths (at most twice their length),
each row summed on its own, so a hit's pick does not depend on its neighbours or
on how the record is chunked.

**Variance floor.** A part without noise (a clean record's zeros) has variance 0
and ``log 0 = −∞``. Variances are floored at ``floor_rel × var(window)`` (default
:data:`AIC_FLOOR_REL` = 1e-12, i.e. amplitudes 10⁻⁶ of the window's rms count as
silence): on a noise-free record the pick is then the first sample at which the
wave exceeds that level, and the round-off of the prefix sums (≲ 1e-16 relative)
stays far below it. A window shorter than five samples, or without any variance,
keeps the threshold trigger.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from aeproc.core._pages import release
from aeproc.core.errors import AeprocError
from aeproc.detection.blocks import read_block
from aeproc.detection.hits import HitWindows, compilable

__all__ = ["AIC_FLOOR_REL", "aic_curve", "aic_onsets", "aic_pick", "aic_windows"]

#: Variance floor relative to the window's variance (see the module docstring).
AIC_FLOOR_REL = 1e-12

#: Fewest samples for which the criterion is defined (two on each side of ``k``).
MIN_WINDOW = 5

_I64 = np.int64


def _curves(w: np.ndarray, n: np.ndarray, floor_rel: float) -> np.ndarray:
    """AIC curves of the rows of ``w`` (zero-padded to width L; row r has ``n[r]`` samples).

    Returns an (m, L) array, ``+inf`` where the criterion is undefined.
    """
    m, width = w.shape
    rows = np.arange(m)
    valid = np.arange(width) < n[:, None]
    mean = w.sum(axis=1) / np.maximum(n, 1)
    y = np.where(valid, w - mean[:, None], 0.0)
    c1 = np.zeros((m, width + 1))
    c2 = np.zeros((m, width + 1))
    np.cumsum(y, axis=1, out=c1[:, 1:])
    np.cumsum(y * y, axis=1, out=c2[:, 1:])
    del y
    t1, t2 = c1[rows, n][:, None], c2[rows, n][:, None]
    floor = floor_rel * t2 / np.maximum(n, 1)[:, None]
    k = np.arange(width, dtype=np.float64)[None, :]
    b = n[:, None] - k - 1.0
    ok = (k >= 2) & (b >= 2)
    a_safe = np.where(ok, k, 1.0)
    b_safe = np.where(ok, b, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        var_l = c2[:, :width] / a_safe - (c1[:, :width] / a_safe) ** 2
        s1 = t1 - c1[:, 1:]
        var_r = (t2 - c2[:, 1:]) / b_safe - (s1 / b_safe) ** 2
        aic = a_safe * np.log(np.maximum(var_l, floor)) + b_safe * np.log(
            np.maximum(var_r, floor)
        )
    aic[~ok | ~(floor > 0)] = np.inf
    return aic


def _check_floor(floor_rel: float) -> float:
    v = float(floor_rel)
    if not (np.isfinite(v) and 0 < v < 1):
        raise AeprocError(f"floor_rel must be in (0, 1), got {floor_rel!r}")
    return v


def aic_curve(x: Any, *, floor_rel: float = AIC_FLOOR_REL) -> np.ndarray:
    """Maeda's AIC of one window, O(N) (formula in :mod:`aeproc.detection.aic`).

    Parameters
    ----------
    x : array-like, 1-D
        The window's samples (any unit; computed in float64).
    floor_rel : float
        Variance floor relative to the window's variance.

    Returns
    -------
    ndarray of float64
        ``AIC(k)`` for ``k = 0 … N − 1``; ``+inf`` where undefined (``k < 2``,
        ``k > N − 3``, or a window without variance).

    Examples
    --------
    >>> x = np.r_[0.1 * np.cos(np.arange(20)), 2.0 * np.cos(np.arange(10))]  # jump at 20
    >>> int(np.argmin(aic_curve(x)))
    20
    """
    w = np.asarray(x, dtype=np.float64)
    if w.ndim != 1:
        raise AeprocError(f"x must be 1-D, got shape {w.shape}")
    if not np.isfinite(w).all():
        raise AeprocError("x holds non-finite samples; the AIC needs finite ones")
    fr = _check_floor(floor_rel)
    if w.size == 0:
        return np.empty(0)
    return _curves(w[None, :], np.array([w.size], dtype=_I64), fr)[0]


def aic_pick(x: Any, *, floor_rel: float = AIC_FLOOR_REL) -> int:
    """Index of the AIC onset in one window (the first minimum; ``-1`` if undefined).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(0, 0.1, 300); x[200:] += np.sin(0.3 * np.arange(100))  # x[200] += 0
    >>> aic_pick(x)
    201
    """
    c = aic_curve(x, floor_rel=floor_rel)
    if c.size == 0 or not np.isfinite(c).any():
        return -1
    return int(np.argmin(c))


def aic_windows(
    windows: HitWindows, *, pretrigger_samples: int, post_samples: int = 0, n_total: int
) -> tuple[np.ndarray, np.ndarray]:
    """First and last sample (inclusive) of each hit's AIC window.

    ``lo = max(trigger − pretrigger_samples, previous hit's end + 1, 0)`` and
    ``hi = min(max(peak, trigger + post_samples), end)``; hits are in time order
    within one record of ``n_total`` samples.

    Examples
    --------
    >>> w = HitWindows(start=[0, 0], trigger=[5, 40], peak=[6, 60], end=[30, 70])
    >>> lo, hi = aic_windows(w, pretrigger_samples=20, post_samples=10, n_total=100)
    >>> lo.tolist(), hi.tolist()
    ([0, 31], [15, 60])
    """
    for nm, v in (("pretrigger_samples", pretrigger_samples), ("post_samples", post_samples)):
        if isinstance(v, bool) or int(v) != v or v < 0:
            raise AeprocError(f"{nm} must be an integer ≥ 0, got {v!r}")
    if len(windows) and (windows.trigger.min() < 0 or windows.end.max() >= n_total):
        raise AeprocError(f"hit windows must lie in the record's {n_total} samples")
    prev_end = np.r_[-1, windows.end[:-1]] if len(windows) else windows.end
    lo = np.maximum(windows.trigger - int(pretrigger_samples), prev_end + 1)
    lo = np.minimum(np.maximum(lo, 0), windows.trigger)
    hi = np.minimum(np.maximum(windows.peak, windows.trigger + int(post_samples)), windows.end)
    return lo, hi


def aic_onsets(
    x: Any,
    windows: HitWindows,
    *,
    pretrigger_samples: int,
    post_samples: int,
    floor_rel: float = AIC_FLOOR_REL,
    batch_samples: int = 1 << 20,
    name: str = "x",
) -> np.ndarray:
    """AIC onset sample of every hit, vectorised over hits.

    Parameters
    ----------
    x : array-like, 1-D
        The record (any sliceable source; read per hit group), volts.
    windows : HitWindows
        Hits in time order (threshold or STA/LTA), e.g. from
        :func:`aeproc.detection.hits.threshold_hits`.
    pretrigger_samples : int
        Samples before the trigger in the AIC window (the noise it learns from);
        the window is clipped at the record start and at the previous hit's end.
    post_samples : int
        The window reaches at least this far after the trigger (within the hit),
        even when the peak comes earlier. With 0 a hit that peaks at its trigger
        has no signal part after it and its pick falls before the trigger; a few
        signal periods are enough (:func:`aeproc.detection.detector.detect`: 20 µs).
    floor_rel : float
        Variance floor relative to the window's variance.
    batch_samples : int
        Padded samples processed at once (bounds memory: about 7 float64 arrays
        of this size).
    name : str
        Record name for error messages.

    Returns
    -------
    ndarray of int64
        Onset samples on ``x``'s index; the trigger where the window is shorter
        than five samples or has no variance.

    Examples
    --------
    >>> from aeproc.detection.hits import threshold_hits
    >>> rng = np.random.default_rng(1)
    >>> x = rng.normal(0, 0.01, 2000)
    >>> t = np.arange(600)
    >>> x[1000:1600] += np.sin(2 * np.pi * 0.05 * t) * (1 - np.exp(-t / 15.0)) * np.exp(-t / 200)
    >>> w = threshold_hits(x, fs=1e6, threshold_V=0.3, hdt_s=1e-4)
    >>> int(w.trigger[0]), int(aic_onsets(x, w, pretrigger_samples=200, post_samples=20)[0])
    (1006, 1001)
    """
    fr = _check_floor(floor_rel)
    from aeproc.detection.blocks import source_length

    n_total = source_length(x, name=name)
    lo, hi = aic_windows(
        windows, pretrigger_samples=pretrigger_samples, post_samples=post_samples, n_total=n_total
    )
    out = windows.trigger.copy()
    n = hi - lo + 1
    use = np.flatnonzero(n >= MIN_WINDOW)
    if use.size == 0:
        return out
    width = 1 << np.ceil(np.log2(n[use])).astype(_I64)
    if compilable(x):
        src, at = x, lo[use]
    else:  # any other source: each window read once, end to end, in float64
        src = np.concatenate([read_block(x, int(lo[h]), int(hi[h]) + 1, name=name)
                              for h in use.tolist()]).astype(np.float64, copy=False)
        at = np.r_[0, np.cumsum(n[use])[:-1]].astype(_I64)
    _compiled_onsets(src, at, n[use], width, lo[use], fr, out, use,
                     batch_samples=int(batch_samples), source=x, name=name)
    return out


_KERNELS: Any = None


def _kernels() -> Any:
    """The compiled AIC passes (:mod:`aeproc.detection._tail_kernels`, loaded on first use)."""
    global _KERNELS
    if _KERNELS is None:
        from aeproc.detection import _tail_kernels

        _KERNELS = (_tail_kernels.aic_arguments, _tail_kernels.aic_picks)
    return _KERNELS


def _compiled_onsets(src: np.ndarray, at: np.ndarray, n: np.ndarray, width: np.ndarray,
                     lo: np.ndarray, floor_rel: float, out: np.ndarray, use: np.ndarray, *,
                     batch_samples: int, source: Any, name: str) -> None:
    """``out[use]``: the picks of :func:`_curves` for windows ``src[at:at + n]``, bit for bit.

    Two compiled passes per batch of hits (at most ``batch_samples`` window samples): the
    floored variances of every defined ``k``, packed (no padded 2-D arrays), then the
    criterion and its first minimum; between them ``np.log`` on the packed values (NumPy's
    logarithm, as :func:`_curves`: a compiled ``log`` may round otherwise). Samples are read
    from ``src`` as stored (float32 widened per sample) and checked finite.
    """
    arguments, picks = _kernels()
    at, n, width, lo = (np.ascontiguousarray(v, dtype=_I64) for v in (at, n, width, lo))
    row = np.empty(int(width.max()))
    c1, c2 = np.empty(row.size + 1), np.empty(row.size + 1)
    k0 = 0
    while k0 < n.size:
        k1 = k0 + max(1, int(np.searchsorted(np.cumsum(n[k0:]), batch_samples, side="right")))
        size = int((n[k0:k1] - 4).sum())
        vl, vr = np.empty(size), np.empty(size)
        ok = np.zeros(k1 - k0, dtype=np.uint8)
        release(source)  # a memory map: the earlier batches' pages are not kept
        bad = arguments(src, at[k0:k1], n[k0:k1], width[k0:k1], floor_rel, row, c1, c2, vl,
                        vr, ok)
        if bad >= 0:
            _raise_non_finite(source, src, int(bad), at, lo, name=name)
        used = int((n[k0:k1] - 4)[ok.astype(bool)].sum())
        res = out[use[k0:k1]]
        picks(lo[k0:k1], n[k0:k1], ok, np.log(vl[:used]), np.log(vr[:used]), res)
        out[use[k0:k1]] = res
        k0 = k1
    release(source)


def _raise_non_finite(source: Any, src: np.ndarray, bad: int, at: np.ndarray, lo: np.ndarray,
                      *, name: str) -> None:
    """Raise :func:`read_block`'s error for the non-finite sample ``src[bad]``."""
    if src is not source:  # the windows were read end to end: back to the record's index
        h = int(np.searchsorted(at, bad, side="right")) - 1
        bad = int(lo[h]) + bad - int(at[h])
    read_block(source, bad, bad + 1, name=name)
    raise AeprocError(f"{name} holds a non-finite sample at index {bad}")  # pragma: no cover
