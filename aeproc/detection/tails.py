"""Tail-complete hit energies, and the envelope end rule (array layer).

The hardware integrals ``signal_strength_Vs`` and ``energy_V2s`` run from the trigger to
the last threshold crossing: they miss the rise before the trigger and the decaying tail
below the threshold (−12 % median at 6 σ on a dense record, more for weak hits). This
module measures each hit over the whole burst instead:

``signal_strength_total_Vs`` (∫|s| dt) and ``energy_total_V2s`` (∫s² dt) of the burst ``s``
under noise ``n`` of standard deviation σ (burst-free, :mod:`aeproc.detection.noise`):

1. **Window.** From ``a = max(onset − W, previous hit's last crossing + 1)`` (``onset``
   the AIC pick, ``W`` the envelope window, :data:`ENVELOPE_WINDOW_S` = 32 µs) to ``b``,
   the first sample after the peak + W/2 and after the last crossing at which the local
   mean square ``m`` (centred moving mean of x² over W samples) falls to
   ``σ²·(1 + 3·sqrt(2/W))`` — where the burst's own power is no longer distinguishable
   from the noise's (three spreads of ``m`` in pure noise). ``b`` is also at most the
   next hit's ``a`` and :data:`TAIL_MAX_S` after the last crossing.
2. **Noise removed inside the window.** ``Σ x²/fs − σ²·N/fs`` (exact: ``E(s + n)² = s² +
   σ²``). For ``|x|`` the noise adds ``E|s + n| − |s|``, which is σ·sqrt(2/π) where
   ``s = 0`` but less under the burst (``≈ σ²/(π·a)`` for a tone of amplitude ``a ≫ σ``):
   subtracting σ·sqrt(2/π) everywhere would remove 1.25/SNR of the burst. The excess is
   therefore subtracted at the local amplitude ``â = sqrt(2·(m − σ²))`` of a tone:
   ``σ·e(â/σ)``, ``e(r)`` the phase average of ``E|r·sin φ + z| − r|sin φ|`` (z standard
   normal), and ``e(0) = sqrt(2/π)`` where ``m`` is not significantly above σ².
3. **The tail below the noise** is extrapolated: the envelope after the peak is fitted by
   an exponential, ``log(m − σ²) = α − 2t/τ`` (least squares on [peak + W/2, b)), and
   ``(2/π)·A_b·τ`` (|s|) and ``A_b²·τ/4`` (s²) are added, ``A_b`` the fitted amplitude at
   ``b`` (capped at the next hit). Without a decay to fit (fewer than W samples, or a
   rising fit) nothing is added. ``decay_time_s`` reports τ.

Bias and variance (derivation in ``docs/features.md``): the v² estimate is unbiased
inside the window, variance ``(4σ²·Σs² + 2σ⁴·N)/fs²``; the |v| estimate has variance
``≈ σ²·(N_s + (1 − 2/π)·N_n)/fs²`` (``N_s`` samples under the burst, ``N_n`` of noise) and
a bias of at most ~1/SNR² from ``e`` at an estimated amplitude. The extrapolated tail holds
~1.2σ·(2/π)·τ, i.e. 1.2/SNR of the |v| total, and is exact for an exponential decay; a
relative error ε of τ moves the total by ε·1.2/SNR.

**Speed.** Steps 1–2 run compiled over all hits at once (:mod:`aeproc.detection._tail_kernels`,
bit-identical to the NumPy formulation: NumPy's summation orders, its ``log`` and BLAS
``dot`` for the fit); a hit is analysed again, alone, only when a tail joins it.

**Envelope end rule** (``end_rule="envelope"``; :func:`tail_energies` with ``merge=True``):
a threshold hit that triggers before the previous hit's ``b`` (its envelope has not returned to the
noise) and whose peak is at most the previous hit's fitted envelope there + 5 σ is that
hit's decaying tail re-crossing the threshold, and joins it; a new burst rises above the
envelope and stays a hit of its own (two bursts 1 ms apart stay two hits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aeproc.core._pages import release
from aeproc.core.errors import AeprocError
from aeproc.detection.blocks import read_block, source_length
from aeproc.detection.hits import HitWindows, find_peaks

__all__ = ["ENVELOPE_WINDOW_S", "TAIL_COLUMNS", "TAIL_MAX_S", "TailResult", "tail_energies",
           "tail_windows", "tone_noise_excess"]

#: Moving window of the local mean square (s): one period of 31 kHz.
ENVELOPE_WINDOW_S = 32e-6
#: Longest tail searched after a hit's last crossing (s).
TAIL_MAX_S = 10e-3
#: Peak margin over the previous envelope, in σ, below which a hit is a tail (end rule).
TAIL_MARGIN_SIGMA = 5.0
#: The columns :func:`tail_energies` adds (name -> unit, description).
TAIL_COLUMNS: dict[str, tuple[str, str]] = {
    "signal_strength_total_Vs": ("V s", "∫|s| dt of the whole burst: rise and tail below the "
                                 "threshold included, noise removed"),
    "energy_total_V2s": ("V² s", "∫s² dt of the whole burst, noise removed"),
    "tail_end_sample": ("samples", "where the burst's envelope returned to the noise"),
    "decay_time_s": ("s", "fitted exponential decay time of the envelope (NaN: none)"),
}

_TABLE: tuple[np.ndarray, np.ndarray] | None = None


def tone_noise_excess(r: Any) -> np.ndarray:
    """``e(r)``: mean excess of ``E|r·sin φ + z|`` over ``r·|sin φ|`` (σ = 1), φ uniform.

    ``e(0) = sqrt(2/π)``; ``e(r) → 1/(π·r)`` for ``r ≫ 1``.

    Examples
    --------
    >>> np.round(tone_noise_excess([0.0, 1.0, 100.0]), 3).tolist()
    [0.798, 0.349, 0.003]
    """
    grid, val = _table()
    r = np.asarray(r, dtype=np.float64)
    big = r > grid[-1]
    out = np.interp(r, grid, val)
    return np.where(big, val[-1] * grid[-1] / np.where(big, r, 1.0), out)


def _table() -> tuple[np.ndarray, np.ndarray]:
    """The grid of ``r`` and ``e(r)`` that :func:`tone_noise_excess` interpolates."""
    global _TABLE
    if _TABLE is None:
        from scipy.special import erf

        grid = np.r_[0.0, np.geomspace(1e-3, 1e3, 600)]
        phi = (np.arange(2048) + 0.5) / 2048 * (np.pi / 2)
        s = grid[:, None] * np.sin(phi)[None, :]
        f = s * erf(s / math.sqrt(2.0)) + math.sqrt(2.0 / math.pi) * np.exp(-0.5 * s * s)
        _TABLE = (grid, (f - s).mean(axis=1))
    return _TABLE


@dataclass(frozen=True)
class TailResult:
    """Hits after the end rule, and their tail-complete columns.

    Attributes
    ----------
    windows : HitWindows
        The hits (tails joined to their hits under the envelope rule).
    kept : ndarray of int64
        Index of each hit in the input windows (the first of a joined group).
    columns : dict of str -> ndarray
        :data:`TAIL_COLUMNS`, one value per hit.
    """

    windows: HitWindows
    kept: np.ndarray
    columns: dict[str, np.ndarray]


@dataclass
class _Hit:
    """One hit's analysis (sample indices relative to the record)."""

    b: int  # integration end (exclusive), capped at the next hit
    b_free: int  # where the envelope returned to the noise, ignoring the next hit
    alpha: float  # fit: log(m − σ²) = alpha − 2 (i − a)/tau
    tau: float  # samples; nan without a fit
    a: int
    abs_sum: float
    sq_sum: float

    def envelope(self, i: int) -> float:
        """Fitted amplitude at sample ``i`` (0 without a fit)."""
        if not np.isfinite(self.tau):
            return 0.0
        return math.sqrt(2.0 * math.exp(self.alpha - 2.0 * (i - self.a) / self.tau))

    def add_tail(self, limit: int) -> None:
        """Add the fitted exponential tail beyond ``b``, up to the next hit's ``limit``."""
        if np.isfinite(self.tau):
            amp = self.envelope(self.b)
            span = max(limit - self.b, 0)  # the tail continues up to the next hit's window
            self.abs_sum += (2.0 / math.pi) * amp * self.tau * -math.expm1(-span / self.tau)
            self.sq_sum += amp * amp * self.tau / 4.0 * -math.expm1(-2.0 * span / self.tau)


class _Hits:
    """The analyses of many hits as arrays (one entry per hit; no per-hit objects kept)."""

    __slots__ = ("a", "abs_sum", "alpha", "b", "b_free", "sq_sum", "tau")

    def __init__(self, n: int) -> None:
        self.b = np.zeros(n, dtype=np.int64)
        self.b_free = np.zeros(n, dtype=np.int64)
        self.a = np.zeros(n, dtype=np.int64)
        self.alpha = np.full(n, np.nan)
        self.tau = np.full(n, np.nan)
        self.abs_sum = np.zeros(n)
        self.sq_sum = np.zeros(n)

    def __len__(self) -> int:
        return len(self.b)

    def put(self, k: int, h: _Hit) -> None:
        """Store hit ``k``."""
        self.b[k], self.b_free[k], self.a[k] = h.b, h.b_free, h.a
        self.alpha[k], self.tau[k] = h.alpha, h.tau
        self.abs_sum[k], self.sq_sum[k] = h.abs_sum, h.sq_sum

    def get(self, k: int) -> _Hit:
        """Hit ``k`` as a :class:`_Hit`."""
        return _Hit(b=int(self.b[k]), b_free=int(self.b_free[k]), alpha=float(self.alpha[k]),
                    tau=float(self.tau[k]), a=int(self.a[k]), abs_sum=float(self.abs_sum[k]),
                    sq_sum=float(self.sq_sum[k]))


_KERNELS: Any = None
#: Most fit samples (envelope values) one kernel call holds (a batch of hits).
_FIT_BATCH = 1 << 21


def _kernels() -> Any:
    """The compiled scan of the hits (:mod:`aeproc.detection._tail_kernels`, on first use)."""
    global _KERNELS
    if _KERNELS is None:
        from aeproc.detection import _tail_kernels

        _KERNELS = (_tail_kernels.scan, _tail_kernels.means)
    return _KERNELS


def _analyse_many(x: Any, a: np.ndarray, peak: np.ndarray, end: np.ndarray,
                  limit: np.ndarray, sig: np.ndarray, *, w: int, n_tail: int,
                  name: str) -> _Hits:
    """Tail analysis of hits ``x[a[k]:…]`` (``limit`` the next hit's ``a``), compiled."""
    if not isinstance(x, np.ndarray) or isinstance(x, np.ma.MaskedArray):
        out = _Hits(len(a))  # any other source: read what each hit needs, and scan that
        n = source_length(x, name=name)
        for k in range(len(a)):
            lo, hi = int(a[k]), min(n, int(end[k]) + 1 + n_tail)
            y = read_block(x, lo, hi, name=name)
            h = _analyse_many(y, a[k:k + 1] - lo, peak[k:k + 1] - lo, end[k:k + 1] - lo,
                              limit[k:k + 1] - lo, sig[k:k + 1], w=w, n_tail=n_tail,
                              name=name).get(0)
            out.put(k, _Hit(b=h.b + lo, b_free=h.b_free + lo, alpha=h.alpha, tau=h.tau,
                            a=h.a + lo, abs_sum=h.abs_sum, sq_sum=h.sq_sum))
        return out
    scan, means = _kernels()
    gx, gv = _table()
    i64 = np.int64
    a, peak, end, limit = (np.ascontiguousarray(v, dtype=i64) for v in (a, peak, end, limit))
    sig = np.ascontiguousarray(sig, dtype=np.float64)
    n = len(x)
    w_i = int(w)
    # a bound of each hit's fit samples: batches of hits whose fits fit in the buffers
    bound = np.maximum(np.minimum(np.minimum(n, end + 1 + n_tail), limit) - (peak + w_i // 2), 0)
    out = _Hits(len(a))
    k0 = 0
    while k0 < len(a):
        k1 = k0 + max(1, int(np.searchsorted(np.cumsum(bound[k0:]), _FIT_BATCH, side="right")))
        size = int(bound[k0:k1].sum())
        ints = np.zeros((k1 - k0, 4), dtype=i64)
        sums = np.zeros((k1 - k0, 3))
        tbuf, pbuf = np.empty(size), np.empty(size)
        bad = scan(x, a[k0:k1], peak[k0:k1], end[k0:k1], limit[k0:k1], sig[k0:k1], w_i,
                   int(n_tail), gx, gv, ints, sums, tbuf, pbuf)
        if bad >= 0:
            read_block(x, int(bad), int(bad) + 1, name=name)  # raises, naming the sample
        release(x)  # a memory map: this batch's pages are not kept
        vbuf = np.log(pbuf[:int((ints[:, 2] + ints[:, 3]).max(initial=0))])
        mv = np.zeros((k1 - k0, 2))
        means(tbuf, vbuf, ints, mv)
        for k in range(k1 - k0):
            out.put(k0 + k, _finish(k0 + k, ints[k], sums[k], mv[k], tbuf, vbuf, a=a,
                                    limit=limit, sigma=float(sig[k0 + k])))
        k0 = k1
    return out


def _finish(k: int, ints: np.ndarray, sums: np.ndarray, mv: np.ndarray, tbuf: np.ndarray,
            vbuf: np.ndarray, *, a: np.ndarray, limit: np.ndarray, sigma: float) -> _Hit:
    """One hit from the scan: the decay fit, the noise removed and the extrapolated tail."""
    ak = int(a[k])
    b_free, b, o, cnt = (int(v) for v in ints)
    tau, alpha = math.nan, math.nan
    if cnt:
        t, v = tbuf[o:o + cnt], vbuf[o:o + cnt]
        tm, vm = mv[0], mv[1]
        dt = t - tm
        slope = float(dt @ (v - vm)) / float(dt @ dt)
        icpt = vm - slope * tm
        if slope < 0:
            tau, alpha = -2.0 / float(slope), float(icpt)
    abs_sum = float(sums[0] - sigma * sums[1])
    sq_sum = float(sums[2] - sigma * sigma * b)
    hit = _Hit(b=ak + b, b_free=ak + b_free, alpha=alpha, tau=tau, a=ak, abs_sum=abs_sum,
               sq_sum=sq_sum)
    hit.add_tail(int(limit[k]))
    return hit


def tail_energies(x: Any, windows: HitWindows, *, fs: float, sigma: float | np.ndarray,
                  onset: np.ndarray, merge: bool = False, n_pdt: int | None = None,
                  name: str = "x", prev_end: int = -1) -> TailResult:
    """Tail-complete energies of every hit, and the envelope end rule (module docstring).

    Parameters
    ----------
    x : array-like, 1-D
        The record in volts (any sliceable source; read per hit).
    windows : HitWindows
        Hits in time order.
    fs : float
        Sampling rate (Hz).
    sigma : float or ndarray
        Burst-free noise sigma (V): one value, or one per hit.
    onset : ndarray of int64
        Arrival of each hit (the AIC pick; the trigger will do).
    merge : bool
        Apply the envelope end rule (join re-triggered tails to their hits).
    n_pdt : int or None
        Peak definition time in samples, for the peaks of joined hits.
    name : str
        Record name for error messages.
    prev_end : int
        Last crossing of the hit before ``windows[0]`` (-1: none), when ``windows`` are a
        run of a record's hits: the first hit's window starts after it, as in the call on
        all hits. The last hit's analysis then runs up to the record's end (not the next
        hit's window), and a joined group may still grow: a caller measuring a record a
        run at a time keeps the last group (:attr:`TailResult.kept`) for the next run.

    Returns
    -------
    TailResult

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(3000.0)
    >>> s = np.where(t >= 1000, np.sin(0.4 * (t - 1000)) * np.exp(-(t - 1000) / 200), 0.0)
    >>> x = 0.01 * rng.normal(size=t.size) + s
    >>> w = HitWindows(start=[1000], trigger=[1000], peak=[1004], end=[1450])
    >>> r = tail_energies(x, w, fs=1.0, sigma=0.01, onset=np.array([1000]))
    >>> truth = np.abs(s).sum()
    >>> bool(abs(r.columns["signal_strength_total_Vs"][0] / truth - 1) < 0.02)
    True
    """
    n_hits = len(windows)
    sig, w, n_tail, n, (trig, peak, end), a = _setup(x, windows, fs=fs, sigma=sigma,
                                                     onset=onset, name=name,
                                                     prev_end=prev_end)
    kw = {"w": w, "n_tail": n_tail, "name": name}
    # every hit analysed at once up to the next hit; again, alone, when a tail joins it
    first = _analyse_many(x, a, peak, end, np.r_[a[1:], n], sig, **kw)
    kept = np.empty(n_hits, dtype=np.int64)
    hits = _Hits(n_hits)
    n_kept = k = 0
    while k < n_hits:
        j = k + 1  # the next hit not (yet) joined to this one
        if not merge:  # no joins: the first analysis is the result
            break
        h = first.get(k)
        while (merge and j < n_hits and trig[j] < h.b_free and
               abs(float(x[int(peak[j])])) <= h.envelope(int(peak[j]))
               + TAIL_MARGIN_SIGMA * float(sig[k])):
            end[k] = end[j]  # the tail joins the hit
            if abs(float(x[int(peak[j])])) > abs(float(x[int(peak[k])])) or n_pdt is not None:
                peak[k] = find_peaks(x, trig[k:k + 1], end[k:k + 1], n_pdt=n_pdt)[0]
            j += 1
            limit = np.array([a[j] if j < n_hits else n])
            h = _analyse_many(x, a[k:k + 1], peak[k:k + 1], end[k:k + 1], limit, sig[k:k + 1],
                              **kw).get(0)
        kept[n_kept] = k
        hits.put(n_kept, h)
        n_kept += 1
        k = j
    if not merge:
        return _result(windows, (trig, peak, end), np.arange(n_hits, dtype=np.int64), first, fs)
    return _result(windows, (trig, peak, end), kept[:n_kept], _take(hits, n_kept), fs)


def _take(hits: _Hits, n: int) -> _Hits:
    """The first ``n`` hits of ``hits``."""
    out = _Hits(0)
    for f in _Hits.__slots__:
        setattr(out, f, getattr(hits, f)[:n])
    return out


def tail_windows(fs: float) -> tuple[int, int]:
    """The reach of the tail analysis around each hit, in samples at ``fs``.

    Parameters
    ----------
    fs : float
        Sampling rate (Hz).

    Returns
    -------
    n_W : int
        The envelope window: :data:`ENVELOPE_WINDOW_S`, at least 8 samples.
    n_tail : int
        The longest tail searched after a hit's last crossing: :data:`TAIL_MAX_S`, at
        least ``n_W``.

    Examples
    --------
    >>> tail_windows(1e6)
    (32, 10000)
    """
    w = max(8, round(ENVELOPE_WINDOW_S * fs))
    return w, max(w, round(TAIL_MAX_S * fs))


def _setup(x: Any, windows: HitWindows, *, fs: float, sigma: Any, onset: np.ndarray,
           name: str, prev_end: int = -1
           ) -> tuple[np.ndarray, int, int, int, tuple[np.ndarray, ...], np.ndarray]:
    """Checked per-hit sigmas, W, the longest tail, the record length, copies of the
    trigger, peak and end arrays, and each hit's window start ``a``."""
    n_hits = len(windows)
    sig = np.asarray(sigma, dtype=np.float64)
    if sig.size != 1 and sig.shape != (n_hits,):
        raise AeprocError(f"{name}: noise sigma must be one value or one per hit ({n_hits}), "
                          f"got shape {sig.shape}")
    sig = np.broadcast_to(sig.reshape(()) if sig.size == 1 else sig, (n_hits,))
    if n_hits and not (np.isfinite(sig).all() and (sig >= 0).all()):
        raise AeprocError(f"{name}: noise sigma must be finite and ≥ 0, got {sig!r}")
    onset = np.asarray(onset)
    if onset.shape != (n_hits,):  # one value would broadcast: every window from its onset
        raise AeprocError(f"{name}: onset must hold one sample per hit ({n_hits}), got shape "
                          f"{onset.shape}")
    w, n_tail = tail_windows(fs)
    n = source_length(x, name=name)
    trig, peak, end = (windows.trigger.copy(), windows.peak.copy(), windows.end.copy())
    before = np.r_[np.int64(prev_end), end[:-1]]
    a = np.minimum(np.maximum(np.maximum(onset - w, before + 1), 0), trig)
    return sig, w, n_tail, n, (trig, peak, end), a


def _result(windows: HitWindows, tpe: tuple[np.ndarray, np.ndarray, np.ndarray],
            kept: np.ndarray, hits: _Hits | list[_Hit], fs: float) -> TailResult:
    """The kept hits (``tpe``: their trigger, peak, end arrays) and their columns."""
    if isinstance(hits, list):  # per-hit objects (the NumPy reference loop of the tests)
        arr = _Hits(len(hits))
        for k, h in enumerate(hits):
            arr.put(k, h)
        hits = arr
    trig, peak, end = tpe
    idx = np.asarray(kept, dtype=np.int64)
    out = HitWindows(start=windows.start[idx], trigger=trig[idx], peak=peak[idx], end=end[idx])
    cols = {
        "signal_strength_total_Vs": hits.abs_sum / fs,
        "energy_total_V2s": hits.sq_sum / fs,
        "tail_end_sample": hits.b.astype(np.int64, copy=True),
        "decay_time_s": hits.tau / fs,
    }
    return TailResult(windows=out, kept=idx, columns=cols)
