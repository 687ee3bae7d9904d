"""Constant-threshold hit detection as AE acquisition systems define it (array layer).

Definitions (Vallen AMSY / ASTM E1316 vocabulary), all on sample indices:

- **crossing**: a sample with ``|x[i]| >= threshold``. The comparison is exact
  in float64 — a float32 record is never compared against a threshold rounded to
  float32. Vallen stores a threshold that is not a whole number of ADC steps, so
  a sample exactly at the step just below the stored threshold counts as *below*.
- **trigger** (hit start, arrival): the first crossing that is not locked out.
- **HDT** (hit definition time, ``n_hdt = round(hdt_s·fs)`` samples): a hit goes
  on while the next crossing comes at most ``n_hdt`` samples after the previous
  one; ``end`` is the hit's **last crossing** (inclusive), so the duration is
  ``(end - trigger) / fs``. The hit is *closed* at ``C = end + n_hdt + 1``, the
  first sample at which the absence of a crossing for HDT is known.
- **maximum duration** (``n_max``): crossings at ``trigger + n_max`` or later do
  not belong to the hit; the hit is then closed at ``C = trigger + n_max``. In
  general ``C = min(end + n_hdt + 1, trigger + n_max)``.
- **HLT** (hit lockout time, ``n_hlt``): after the close, crossings before
  ``C + n_hlt`` are ignored (they neither extend the hit nor start a new one);
  the next hit triggers at the first crossing at or after ``C + n_hlt``.
- **PDT** (peak definition time, ``n_pdt``): scanning ``|x|`` from the trigger,
  each new maximum restarts the PDT; the **peak** is the last new maximum that
  is not followed by a higher sample within ``n_pdt`` samples. ``pdt_s=None``
  takes the maximum of the whole hit (Vallen's amplitude). Ties keep the earlier
  sample.
- **pretrigger**: the feature window (noise RMS before the hit) starts at
  ``start = max(segment start, trigger - n_pre)``.

The work is vectorised over samples — crossings come from one comparison per
block, chains from ``np.diff`` of the crossing indices — with a Python loop over
hits only. Records are processed in blocks (any sliceable 1-D source, e.g. an
h5py dataset) with the grouping state carried across block edges, so chunked and
whole-record results are identical by construction.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from aeproc.core._pages import release
from aeproc.core.errors import AeprocError
from aeproc.detection.blocks import (
    DEFAULT_CHUNK_SAMPLES,
    chunk_bounds,
    progress_bar,
    read_block,
    source_length,
)
from aeproc.settings.detection import HitDefinition
from models._checks import positive

_I64 = np.int64


@dataclass(frozen=True)
class HitWindows:
    """Sample indices of detected hits (int64 arrays of equal length).

    Attributes
    ----------
    start : ndarray of int64
        First sample of the feature window (``trigger`` minus the pretrigger,
        clipped at the record start).
    trigger : ndarray of int64
        First threshold crossing (the hit's arrival).
    peak : ndarray of int64
        Sample of the peak amplitude (see PDT in the module docstring).
    end : ndarray of int64
        Last threshold crossing, inclusive: the hit is ``x[trigger:end + 1]``.
    """

    start: np.ndarray
    trigger: np.ndarray
    peak: np.ndarray
    end: np.ndarray

    def __post_init__(self) -> None:
        for f in ("start", "trigger", "peak", "end"):
            object.__setattr__(self, f, np.asarray(getattr(self, f), dtype=_I64))
        n = {len(getattr(self, f)) for f in ("start", "trigger", "peak", "end")}
        if len(n) != 1:
            raise AeprocError(f"HitWindows arrays must have equal lengths, got {sorted(n)}")

    def __len__(self) -> int:
        return len(self.trigger)

    @classmethod
    def empty(cls) -> HitWindows:
        """No hits."""
        e = np.empty(0, dtype=_I64)
        return cls(e, e, e, e)

    def shifted(self, offset: int) -> HitWindows:
        """The same windows with ``offset`` added to every index."""
        return HitWindows(
            self.start + offset, self.trigger + offset, self.peak + offset, self.end + offset
        )

    @classmethod
    def concat(cls, parts: list[HitWindows]) -> HitWindows:
        """Concatenate windows (in the given order)."""
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in cls._fields()))

    @staticmethod
    def _fields() -> tuple[str, ...]:
        return ("start", "trigger", "peak", "end")


def threshold_from_dBAE(threshold_dBAE: float, *, gain_dB: float = 0.0) -> float:  # noqa: N802
    """Threshold in volts as recorded, from dB_AE at the sensor.

    ``dB_AE = 20·log10(V_sensor / 1 µV)``; the record holds the sensor voltage
    amplified by ``gain_dB``, so ``V = 1 µV · 10^((dB_AE + gain_dB)/20)``.

    Examples
    --------
    >>> round(threshold_from_dBAE(40.0), 12)
    0.0001
    >>> round(threshold_from_dBAE(40.0, gain_dB=34.0), 9)
    0.005011872
    """
    if not math.isfinite(float(threshold_dBAE)):
        raise AeprocError(f"threshold_dBAE must be finite, got {threshold_dBAE!r}")
    return 1e-6 * 10.0 ** ((float(threshold_dBAE) + float(gain_dB)) / 20.0)


def amplitude_dBAE(amplitude_V: Any, *, gain_dB: float = 0.0) -> np.ndarray:  # noqa: N802
    """dB_AE at the sensor of recorded amplitudes (V): ``20·log10(V/1 µV) - gain_dB``."""
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.asarray(amplitude_V, dtype=float) / 1e-6) - float(gain_dB)


def resolve_threshold(
    threshold_V: float | None, threshold_dBAE: float | None, *, gain_dB: float = 0.0
) -> float:
    """Return the threshold in volts from exactly one of ``threshold_V`` / ``threshold_dBAE``."""
    if (threshold_V is None) == (threshold_dBAE is None):
        raise AeprocError(
            "give exactly one of threshold_V and threshold_dBAE, got "
            f"threshold_V={threshold_V!r}, threshold_dBAE={threshold_dBAE!r}"
        )
    thr = threshold_from_dBAE(threshold_dBAE, gain_dB=gain_dB) if threshold_V is None else None
    v = float(threshold_V) if thr is None else thr
    if not (math.isfinite(v) and v > 0):
        raise AeprocError(f"threshold_V must be finite and > 0, got {threshold_V!r}")
    return v


def seconds_to_samples(
    name: str, seconds: float | None, fs: float, *, minimum: int = 0, none: int | None = None
) -> int | None:
    """``round(seconds·fs)`` checked to be ≥ ``minimum`` (``None`` passes through as ``none``)."""
    if seconds is None:
        return none
    s = float(seconds)
    bound = "> 0" if minimum > 0 else "≥ 0"
    if not math.isfinite(s) or s < 0 or (minimum > 0 and s <= 0):
        raise AeprocError(f"{name} must be finite and {bound} s, got {seconds!r}")
    n = round(s * fs)
    if n < minimum:
        raise AeprocError(
            f"{name}={seconds!r} s is {s * fs:g} samples at fs={fs:g} Hz; it must round to at "
            f"least {minimum} sample(s)"
        )
    return n


def check_fs(fs: Any) -> float:
    """Return ``fs`` as a float, or raise unless finite and > 0."""
    return positive("fs", fs, unit="Hz", error=AeprocError)


def crossing_mask(block: np.ndarray, threshold_V: float) -> np.ndarray:
    """Boolean mask ``|block| >= threshold_V`` compared exactly (no float32 rounding).

    For float32 data the float64 threshold is replaced by the smallest float32
    ``t`` with ``t >= threshold_V``: for every float32 ``v``, ``v >= t`` exactly
    when ``v >= threshold_V``, so the comparison stays in float32 (fast) and exact.
    """
    t = _exact_threshold(threshold_V, block.dtype)
    return (block >= t) | (block <= -t)


def _exact_threshold(threshold_V: float, dtype: np.dtype) -> Any:
    if dtype == np.float32:
        t = np.float32(threshold_V)
        if float(t) < threshold_V:
            t = np.nextafter(t, np.float32(np.inf))
        return t
    return np.float64(threshold_V)


class _HitGrouper:
    """Group crossing indices into hits (HDT, HLT, max duration), block by block.

    The closed hits are kept as one pair of int64 arrays per block (16 bytes a hit) until
    :meth:`take` hands them out, so a caller that takes them block by block holds none.
    """

    def __init__(self, n_hdt: int, n_hlt: int, n_max: int | None) -> None:
        self.n_hdt = n_hdt
        self.n_hlt = n_hlt
        self.n_max = n_max
        self.dead_until = -(1 << 62)  # first sample at which a new hit may trigger
        self.open: tuple[int, int] | None = None  # (trigger, last crossing) of an open hit
        self._blocks: list[tuple[np.ndarray, np.ndarray]] = []  # closed (triggers, ends)
        self._new: list[tuple[int, int]] = []  # hits closed by the current feed

    def _close(self, s: int, e: int) -> None:
        close = e + self.n_hdt + 1
        if self.n_max is not None:
            close = min(close, s + self.n_max)
        self._new.append((s, e))
        self.dead_until = close + self.n_hlt
        self.open = None

    def _flush(self) -> None:
        """The hits closed by the last feed, as one block of arrays."""
        if self._new:
            a = np.asarray(self._new, dtype=_I64).reshape(-1, 2)
            self._blocks.append((a[:, 0].copy(), a[:, 1].copy()))
            self._new = []

    def take(self) -> tuple[np.ndarray, np.ndarray]:
        """Triggers and ends of the hits closed since the last call (and forget them)."""
        self._flush()
        if not self._blocks:
            e = np.empty(0, dtype=_I64)
            return e, e.copy()
        trig = np.concatenate([b[0] for b in self._blocks])
        end = np.concatenate([b[1] for b in self._blocks])
        self._blocks = []
        return trig, end

    def feed(self, c: np.ndarray, seen: int) -> None:
        """Add sorted crossings ``c`` (after all earlier ones); samples < ``seen`` are known.

        Compiled (:func:`aeproc.detection._feature_kernels.group_crossings`): a hit opens at
        the first crossing at or after the lockout, grows while the next crossing is at most
        HDT after its last one (and before the maximum duration), and closes once a
        non-member follows or its close sample has been seen.
        """
        c = np.ascontiguousarray(c, dtype=_I64)
        state = np.array([self.dead_until, self.open is not None,
                          *(self.open if self.open is not None else (0, 0))], dtype=_I64)
        out_s, out_e = np.empty(len(c) + 1, dtype=_I64), np.empty(len(c) + 1, dtype=_I64)
        m = _kernels().group_crossings(c, int(seen), self.n_hdt, self.n_hlt,
                                       -1 if self.n_max is None else self.n_max, state,
                                       out_s, out_e)
        self._flush()  # hits closed before (finish's): they come first
        if m:
            self._blocks.append((out_s[:m].copy(), out_e[:m].copy()))
        self.dead_until = int(state[0])
        self.open = (int(state[2]), int(state[3])) if state[1] else None

    def finish(self) -> None:
        """Close an open hit at the end of the record (or segment)."""
        if self.open is not None:
            self._close(*self.open)
        self._flush()


def peak_index(abs_hit: np.ndarray, n_pdt: int | None) -> int:
    """Index of the peak in ``|x|`` of one hit (from its trigger), with PDT semantics.

    Examples
    --------
    >>> a = np.array([1.0, 3.0, 2.0, 2.0, 2.0, 5.0])
    >>> peak_index(a, None), peak_index(a, 4), peak_index(a, 3)
    (5, 5, 1)
    """
    if n_pdt is None or len(abs_hit) <= 1:
        return int(np.argmax(abs_hit))
    running = np.maximum.accumulate(abs_hit)
    new_max = np.flatnonzero(abs_hit[1:] > running[:-1]) + 1
    new_max = np.concatenate(([0], new_max))
    late = np.flatnonzero(np.diff(new_max) > n_pdt)
    return int(new_max[late[0]] if len(late) else new_max[-1])


def threshold_hits(
    x: Any,
    definition: HitDefinition | None = None,
    *,
    fs: float,
    gain_dB: float = 0.0,
    chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
    progress: bool = False,
    name: str = "x",
    threshold_track: tuple[Any, Any] | None = None,
    **options: Any,
) -> HitWindows:
    """Detect constant-threshold hits in a 1-D record.

    Parameters
    ----------
    x : array-like, 1-D
        Samples in volts (as recorded). Any sliceable source (NumPy array,
        memmap, h5py dataset); read in blocks of ``chunk_samples``. Must be finite.
    definition : aeproc.settings.HitDefinition, optional
        The hit definition (default ``HitDefinition()``), with:
        ``threshold_V`` / ``threshold_dBAE``: the detection threshold, exactly one
        of volts as recorded, or dB_AE at the sensor (converted with ``gain_dB``, see
        :func:`threshold_from_dBAE`); ``hdt_s``: hit definition time (> 0, at least
        one sample); ``pdt_s``: peak definition time (``None``: the peak is the hit's
        maximum); ``hlt_s``: lockout after a hit is closed (≥ 0); ``max_duration_s``:
        a longer hit is closed there and the next crossing after the lockout starts
        a new hit (``None``: unlimited); ``pretrigger_s``: window before the trigger
        kept for noise features. All in seconds.
    fs : float
        Sampling rate in Hz.
    gain_dB : float
        Preamplifier gain between sensor and record, in dB.
    chunk_samples : int or None
        Block length; ``None`` reads the record at once. The result does not
        depend on it.
    progress : bool
        Show a tqdm progress bar.
    name : str
        Name of the record in error messages (e.g. the trace id).
    threshold_track : (edges, thresholds) or None
        A threshold that follows the noise (:func:`aeproc.detection.noise.noise_track`):
        ``thresholds[i]`` (V) holds for the samples ``edges[i] ≤ j < edges[i + 1]``,
        ``edges[0] = 0``, ``edges[-1] = len(x)``; it replaces the definition's threshold.
        Each sample is compared with its own window's threshold (piecewise constant); the
        grouping (HDT, HLT, maximum duration) is unchanged.
    **options
        Fields of the hit definition by name, over ``definition`` (``hdt_s=2e-4``).

    Returns
    -------
    HitWindows
        ``start``, ``trigger``, ``peak``, ``end`` sample indices, in time order.

    See Also
    --------
    aeproc.detection.hits : the definitions of crossing, HDT, PDT, HLT and maximum duration.

    Examples
    --------
    >>> x = np.zeros(100); x[[10, 12, 30]] = [1.0, -2.0, 1.0]
    >>> w = threshold_hits(x, fs=1.0, threshold_V=0.5, hdt_s=5)
    >>> w.trigger.tolist(), w.peak.tolist(), w.end.tolist()
    ([10, 30], [12, 30], [12, 30])
    """
    steps = iter_threshold_hits(x, definition, fs=fs, gain_dB=gain_dB,
                                chunk_samples=chunk_samples, progress=progress, name=name,
                                threshold_track=threshold_track, **options)
    return HitWindows.concat([w for _, w in steps])


def iter_threshold_hits(
    x: Any,
    definition: HitDefinition | None = None,
    *,
    fs: float,
    gain_dB: float = 0.0,
    chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
    progress: bool = False,
    name: str = "x",
    threshold_track: tuple[Any, Any] | None = None,
    **options: Any,
) -> Iterator[tuple[int, HitWindows]]:
    """:func:`threshold_hits` block by block: yield ``(hi, windows)`` after each block.

    ``windows`` are the hits closed once samples ``< hi`` are known (the last yield, at
    ``hi = len(x)``, closes the hit still open); concatenated they are
    :func:`threshold_hits`' result exactly. Parameters as :func:`threshold_hits`.
    """
    d = (HitDefinition() if definition is None else definition).with_options(**options)
    fs = check_fs(fs)
    n = source_length(x, name=name)
    if threshold_track is None:
        thr = resolve_threshold(d.threshold_V, d.threshold_dBAE, gain_dB=gain_dB)
        edges, levels = np.array([0, n], dtype=_I64), np.array([thr])
    else:
        edges, levels = _check_track(threshold_track, n, name)
    n_hdt = seconds_to_samples("hdt_s", d.hdt_s, fs, minimum=1)
    n_pdt = seconds_to_samples("pdt_s", d.pdt_s, fs, minimum=1)
    n_hlt = seconds_to_samples("hlt_s", d.hlt_s, fs)
    n_max = seconds_to_samples("max_duration_s", d.max_duration_s, fs, minimum=1)
    n_pre = seconds_to_samples("pretrigger_s", d.pretrigger_s, fs)

    def windows(trigger: np.ndarray, end: np.ndarray) -> HitWindows:
        peak = find_peaks(x, trigger, end, n_pdt=n_pdt)
        return HitWindows(start=np.maximum(trigger - n_pre, 0), trigger=trigger, peak=peak,
                          end=end)

    grouper = _HitGrouper(n_hdt, n_hlt, n_max)
    bar = progress_bar(n, progress=progress, desc=f"threshold {name}")
    try:
        for _, lo, hi in chunk_bounds(n, chunk_samples=chunk_samples):
            block = read_block(x, lo, hi, name=name)
            grouper.feed(_crossings(block, lo, edges, levels), hi)
            bar.update(hi - lo)
            if hi < n:
                yield hi, windows(*grouper.take())
    finally:
        bar.close()
    grouper.finish()
    yield n, windows(*grouper.take())


def _check_track(track: tuple[Any, Any], n: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``(edges, thresholds)`` of a threshold track over ``n`` samples."""
    edges = np.asarray(track[0], dtype=_I64)
    levels = np.asarray(track[1], dtype=np.float64)
    if (edges.ndim != 1 or len(edges) < 2 or edges[0] != 0 or edges[-1] != n
            or (np.diff(edges) <= 0).any() or levels.shape != (len(edges) - 1,)):
        raise AeprocError(f"{name}: threshold_track must be increasing edges from 0 to {n} and "
                          f"one threshold per window, got {len(edges)} edges and "
                          f"{levels.shape} thresholds")
    if not (np.isfinite(levels).all() and (levels > 0).all()):
        raise AeprocError(f"{name}: every threshold of threshold_track must be finite and > 0, "
                          f"got {levels!r}")
    return edges, levels


def _crossings(block: np.ndarray, lo: int, edges: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """Crossing indices of ``block`` (record samples ``lo…``), each window at its threshold."""
    hi = lo + len(block)
    first = int(np.searchsorted(edges, lo, side="right")) - 1
    last = int(np.searchsorted(edges, hi, side="left"))
    if last - first <= 1:  # one window (always, for a constant threshold)
        return np.flatnonzero(crossing_mask(block, float(levels[first]))).astype(_I64) + lo
    parts = []
    for i in range(first, last):
        a, b = max(int(edges[i]), lo), min(int(edges[i + 1]), hi)
        parts.append(np.flatnonzero(crossing_mask(block[a - lo:b - lo],
                                                  float(levels[i]))).astype(_I64) + a)
    return np.concatenate(parts)


def find_peaks(
    x: Any, trigger: np.ndarray, end: np.ndarray, *, n_pdt: int | None = None
) -> np.ndarray:
    """Peak sample of each hit ``x[trigger:end + 1]`` (PDT in samples or ``None``)."""
    trigger = np.ascontiguousarray(trigger, dtype=_I64)
    end = np.ascontiguousarray(end, dtype=_I64)
    peak = np.empty(len(trigger), dtype=_I64)
    if not compilable(x) or (len(trigger) and ((end < trigger).any() or trigger.min() < 0
                                              or end.max() >= len(x))):
        # any other source (or windows the kernel cannot take): hit by hit
        for k, (s, e) in enumerate(zip(trigger.tolist(), end.tolist(), strict=True)):
            peak[k] = s + peak_index(np.abs(np.asarray(x[s : e + 1], dtype=np.float64)), n_pdt)
        return peak
    kernel = _kernels().peaks
    pdt = -1 if n_pdt is None else int(n_pdt)
    for k in range(0, len(trigger), 64):  # a memory map keeps no more than ~64 hits' pages
        kernel(x, trigger[k:k + 64], end[k:k + 64], pdt, peak[k:k + 64])  # resident (a
        release(x)  # touch maps a whole page-cache folio, up to ~0.4 MB)
    release(x)
    return peak


#: Sample types the compiled passes read as stored (native byte order; numba has no
#: float16 or long double: such records are read into float64 arrays first).
_COMPILED_DTYPES = frozenset(np.dtype(t) for t in (
    np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64,
    np.float32, np.float64))


def compilable(x: Any) -> bool:
    """True if the compiled passes can read ``x`` directly: an unmasked NumPy array (or
    memory map) of native-endian integers, float32 or float64; other sources (float16,
    long double, big-endian, h5py, ...) are read into arrays first."""
    return (isinstance(x, np.ndarray) and not isinstance(x, np.ma.MaskedArray)
            and x.dtype in _COMPILED_DTYPES)


_KERNELS: Any = None


def _kernels() -> Any:
    """The compiled hit finding (:mod:`aeproc.detection._feature_kernels`, on first use)."""
    global _KERNELS
    if _KERNELS is None:
        from aeproc.detection import _feature_kernels

        _KERNELS = _feature_kernels
    return _KERNELS
