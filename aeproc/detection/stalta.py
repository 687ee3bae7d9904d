"""STA/LTA characteristic functions and trigger onsets, compiled, in blocks.

The characteristic functions are ObsPy's (:func:`obspy.signal.trigger.recursive_sta_lta`,
:func:`~obspy.signal.trigger.classic_sta_lta`) and the on/off logic is
:func:`obspy.signal.trigger.trigger_onset`, reimplemented as numba kernels
(:mod:`aeproc.detection._stalta_kernels`) that do all three in one pass over each block:

- the samples are read as stored (float32 stays float32 in memory; each sample is
  widened to float64 in a register, as ObsPy's float64 copy would hold it), so the
  functions equal ObsPy's **bit for bit** on the same samples (same operations in the
  same order; tested on ObsPy's own test records);
- the filters' state (recursive: STA and LTA; classic: the running sums and the last
  ``nlta`` samples) is carried from block to block, so **any block length gives exactly
  the whole-record function** — no warm-up, no overlap (``warmup_lta`` is accepted and
  unused);
- the triggers are ObsPy's ``trigger_onset`` applied to the whole function, evaluated
  sample by sample in the same pass (a trigger opens at the first sample of a run of
  ``cf ≥ thr_on`` and closes at the last sample of its run of ``cf ≥ thr_off``, or
  ``max_len`` samples after it opened), with its state carried across blocks: onsets
  need no copy of the function at all.

``obspy.signal`` is not imported here (it pulls in scipy.signal and matplotlib, seconds
of start-up); ObsPy remains the reference in the tests.

Like ObsPy, the function is 0 on the first ``nlta`` (recursive) or ``nlta - 1``
(classic) samples of a record, so no trigger can happen there.

**Frozen LTA** (``freeze=True``, recursive only; the detector's default): ObsPy's
recursions ``sta ← c_s·x² + (1 − c_s)·sta``, ``lta ← c_l·x² + (1 − c_l)·lta``
(``c = 1/n``), except that the LTA holds its value from the sample after a trigger
switches on (``cf ≥ thr_on``) to the sample at which it switches off (``cf < thr_off``):
a strong burst no longer inflates the LTA for the next few LTA lengths, and the trigger
ends when the STA has decayed back to the noise's level, tail included. A trigger that
lasts :data:`FREEZE_LIMIT_LTA` LTA lengths releases the LTA (a lasting change of the
noise level must not freeze it for ever). Its on/off samples are those of
``trigger_onset`` applied to that function.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any, Literal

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
from aeproc.settings.detection import DEFAULT_WARMUP_LTA, check_on_off

StaLtaMethod = Literal["recursive", "classic", "frozen"]
_METHODS = ("recursive", "classic")
#: A frozen LTA is released after a trigger of this many LTA lengths.
FREEZE_LIMIT_LTA = 10.0
_NO_MAX_LEN = 1 << 62  # "no maximum trigger length" in the kernels' int64 arithmetic
#: dtypes the kernels read directly (anything else is converted block by block)
_DIRECT = {np.dtype(t) for t in (np.float32, np.float64, np.int8, np.int16, np.int32,
                                 np.int64, np.uint8, np.uint16, np.uint32)}  # fmt: skip


def check_stalta(nsta: Any, nlta: Any, method: str) -> tuple[int, int]:
    """Validate STA/LTA window lengths (samples) and method; return ``(nsta, nlta)``."""
    if method not in _METHODS:
        allowed = ", ".join(_METHODS)
        raise AeprocError(f"Unknown STA/LTA method {method!r}, must be one of: {allowed}")
    out = []
    for nm, v in (("nsta", nsta), ("nlta", nlta)):
        if isinstance(v, bool) or not float(v).is_integer() or v < 1:
            raise AeprocError(f"{nm} must be an integer ≥ 1 sample, got {v!r}")
        out.append(int(v))
    if out[0] >= out[1]:
        raise AeprocError(f"nsta must be < nlta, got nsta={out[0]} ≥ nlta={out[1]} samples")
    return out[0], out[1]


def _read(x: Any, lo: int, hi: int, name: str) -> np.ndarray:
    """``x[lo:hi]`` as the kernels read it: no copy for the usual dtypes.

    Like :func:`~aeproc.detection.blocks.read_block` (pages of a memory map released,
    masked gaps refused) except the finiteness check, which the kernels do in their pass.
    """
    release(x)
    block = x[lo:hi]
    if isinstance(block, np.ma.MaskedArray):
        block = read_block(x, lo, hi, name=name)
    block = np.asarray(block)
    if block.dtype not in _DIRECT:  # byte-swapped, float16, bool, ...: converted
        block = block.astype(np.float64)
    return block


class _Pass:
    """One pass of a compiled STA/LTA kernel over a record, block by block."""

    def __init__(self, method: str, nsta: int, nlta: int, levels: tuple[float, float],
                 max_len: int | None, n: int, name: str) -> None:
        from aeproc.detection import _stalta_kernels as k

        self.k, self.method, self.nsta, self.nlta = k, method, nsta, nlta
        self.n, self.name = n, name
        self.thr_on, self.thr_off = levels
        self.max_len = _NO_MAX_LEN if max_len is None else int(max_len)
        self.st = k.new_state(1e-300 if method == "frozen" else 0.0)
        self.prev = np.zeros(nlta if method == "classic" else 1)
        self.limit = float(math.ceil(FREEZE_LIMIT_LTA * nlta))

    def run(self, block: np.ndarray, lo: int, *, store: bool) -> tuple[np.ndarray, np.ndarray]:
        """Return the block's function (empty unless ``store``) and the triggers it closed."""
        saved = (self.st.copy(), self.prev.copy())
        cf, picks = self._kernel(block, self.st, self.prev, store=store)
        self._check(block, lo, saved, cf)
        return cf, picks

    def _kernel(self, block: np.ndarray, st: np.ndarray, prev: np.ndarray, *,
                store: bool) -> tuple[np.ndarray, np.ndarray]:
        k = self.k
        cf = np.empty(len(block) if store else 0)
        picks = np.empty((len(block) // 2 + 2, 2), dtype=np.int64)
        args = (self.nsta, self.nlta, self.thr_on, self.thr_off, self.max_len)
        if self.method == "recursive":
            k.recursive(block, cf, st, picks, *args)
        elif self.method == "classic":
            k.classic(block, cf, st, picks, prev, *args)
        else:
            k.frozen(block, cf, st, picks, *args, self.limit)
        return cf, picks[: int(st[k.S_NPICK])]

    def _check(self, block: np.ndarray, lo: int, saved: tuple[np.ndarray, np.ndarray],
               cf: np.ndarray) -> None:
        """Raise for non-finite samples, zero variance or an LTA of zero (the rare paths)."""
        k, st, name, n = self.k, self.st, self.name, self.n
        suspect = not all(math.isfinite(st[j]) for j in (k.S_ACC, k.S_STA, k.S_LTA))
        if suspect or (lo == 0 and len(block) and not math.isfinite(block[0])):
            bad = ~np.isfinite(block)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise AeprocError(f"{name} holds a non-finite sample at index {lo + i}: "
                                  f"{float(block[i])}; samples must be finite (remove or "
                                  "mask them)")
        hi = int(st[k.S_I])
        if hi == n and n and st[k.S_SAME]:
            raise AeprocError(f"{name} has zero variance (all {n} samples equal "
                              f"{float(st[k.S_X0])!r}); STA/LTA is undefined — use the "
                              "threshold detector")
        if suspect:  # a NaN or inf function: find where (the block again, from its start)
            if not len(cf):
                cf, _ = self._kernel(block, saved[0].copy(), saved[1].copy(), store=True)
            start = max(self.nlta - 1 - lo, 0)
            bad = ~np.isfinite(cf[start:])
            if bad.any():
                raise AeprocError(
                    f"STA/LTA of {name} is undefined from sample "
                    f"{lo + start + int(np.flatnonzero(bad)[0])}: the LTA is zero there "
                    "(flat, zero-variance samples); remove the flat part or use the threshold "
                    "detector")
        if self.method == "frozen" and hi >= self.nlta and st[k.S_LTA] <= 2e-300:
            raise AeprocError(f"STA/LTA of {name} is undefined: the LTA is zero (flat, "
                              "zero-variance samples); use the threshold detector")

    def open_trigger(self) -> np.ndarray:
        """The trigger still on at the end of the record, closed at its last sample."""
        k, st = self.k, self.st
        if st[k.S_TRIG]:
            return np.array([[int(st[k.S_ON]), self.n - 1]], dtype=np.int64)
        return np.empty((0, 2), dtype=np.int64)


def _blocks(x: Any, method: str, *, nsta: int, nlta: int, levels: tuple[float, float],
            max_len: int | None, chunk_samples: int | None, progress: bool, name: str,
            store: bool) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Yield ``(start, cf, picks)`` per block of one kernel pass, then the open trigger."""
    n = source_length(x, name=name)
    run = _Pass(method, nsta, nlta, levels, max_len, n, name)
    bar = progress_bar(n, progress=progress, desc=f"{method} STA/LTA {name}")
    try:
        for _, lo, hi in chunk_bounds(n, chunk_samples=chunk_samples):
            cf, picks = run.run(_read(x, lo, hi, name), lo, store=store)
            bar.update(hi - lo)
            yield lo, cf, picks
        yield n, np.empty(0), run.open_trigger()
    finally:
        bar.close()


_NO_LEVELS = (math.inf, math.inf)  # a function only: no trigger ever opens


def iter_frozen_characteristic(
    x: Any, *, nsta: int, nlta: int, levels: tuple[float, float],
    chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES, progress: bool = False, name: str = "x",
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(start, cf)`` blocks of the recursive STA/LTA with the LTA frozen in triggers.

    See the module docstring. Exact in blocks (the recursion's state is carried).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(size=30_000); x[10_000:10_400] *= 30; x[10_800:10_900] *= 4
    >>> cf = np.concatenate([c for _, c in iter_frozen_characteristic(
    ...     x, nsta=20, nlta=2000, levels=(4.0, 1.5), chunk_samples=7000)])
    >>> bool(cf[10_850] > 4.0)  # the weak burst after the strong one still triggers
    True
    """
    nsta, nlta = check_stalta(nsta, nlta, "recursive")
    levels = check_on_off(*levels)
    for lo, cf, _ in _blocks(x, "frozen", nsta=nsta, nlta=nlta, levels=levels, max_len=None,
                             chunk_samples=chunk_samples, progress=progress, name=name,
                             store=True):  # fmt: skip
        if len(cf):
            yield lo, cf


def iter_characteristic(
    x: Any,
    *,
    nsta: int,
    nlta: int,
    method: StaLtaMethod = "recursive",
    chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
    warmup_lta: float = DEFAULT_WARMUP_LTA,
    progress: bool = False,
    name: str = "x",
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(start, cf)`` blocks of the STA/LTA characteristic function of ``x``.

    Parameters are those of :func:`characteristic`; the blocks tile ``[0, len(x))``.
    Raises :class:`~aeproc.core.errors.AeprocError` if ``x`` holds NaN/inf or if the
    function is undefined (LTA of zero: flat, zero-variance samples).
    """
    nsta, nlta = check_stalta(nsta, nlta, method)
    if not (math.isfinite(warmup_lta) and warmup_lta >= 0):
        raise AeprocError(f"warmup_lta must be finite and ≥ 0, got {warmup_lta!r}")
    for lo, cf, _ in _blocks(x, method, nsta=nsta, nlta=nlta, levels=_NO_LEVELS,
                             max_len=None, chunk_samples=chunk_samples, progress=progress,
                             name=name, store=True):  # fmt: skip
        if len(cf):
            yield lo, cf


def characteristic(
    x: Any,
    *,
    nsta: int,
    nlta: int,
    method: StaLtaMethod = "recursive",
    chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
    warmup_lta: float = DEFAULT_WARMUP_LTA,
    progress: bool = False,
    name: str = "x",
) -> np.ndarray:
    """STA/LTA characteristic function of a record (float64, same length as ``x``).

    Parameters
    ----------
    x : array-like, 1-D
        Samples (any sliceable source; read in blocks, float32 read as float32). Must be
        finite.
    nsta, nlta : int
        Short- and long-term window lengths in samples, ``1 ≤ nsta < nlta``.
    method : {"recursive", "classic"}
        ObsPy's ``recursive_sta_lta`` or ``classic_sta_lta`` (bit for bit).
    chunk_samples : int or None
        Block length in samples; ``None`` is one block. The result does not depend on it.
    warmup_lta : float
        Unused (the filters' state is carried from block to block); kept for the
        settings that still name it. Must be finite and ≥ 0.
    progress : bool
        tqdm progress bar.
    name : str
        Record name for error messages.

    Examples
    --------
    >>> x = np.random.default_rng(0).normal(size=5000)
    >>> from obspy.signal.trigger import recursive_sta_lta
    >>> bool(np.array_equal(characteristic(x, nsta=10, nlta=100, chunk_samples=1000),
    ...                     recursive_sta_lta(x, 10, 100)))
    True
    """
    n = source_length(x, name=name)
    out = np.empty(n, dtype=np.float64)
    for lo, cf in iter_characteristic(x, nsta=nsta, nlta=nlta, method=method,
                                      chunk_samples=chunk_samples, warmup_lta=warmup_lta,
                                      progress=progress, name=name):  # fmt: skip
        out[lo : lo + len(cf)] = cf
    return out


def onsets(
    x: Any,
    *,
    nsta: int,
    nlta: int,
    levels: tuple[float, float],
    method: StaLtaMethod = "recursive",
    max_len: int | None = None,
    chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
    warmup_lta: float = DEFAULT_WARMUP_LTA,
    progress: bool = False,
    name: str = "x",
) -> tuple[np.ndarray, np.ndarray]:
    """STA/LTA trigger on and off samples of a record, in one pass and bounded memory.

    Equal to ``trigger_onset(characteristic(x, ...), *levels, max_len=max_len)`` (ObsPy's
    ``trigger_onset``), without ever holding the function: the kernels apply the trigger
    logic sample by sample as they compute it.

    Parameters
    ----------
    x, nsta, nlta, chunk_samples, warmup_lta, progress, name
        As for :func:`characteristic`.
    method : {"recursive", "classic", "frozen"}
        As for :func:`characteristic`, or ``"frozen"``: the recursive function with the
        LTA frozen during triggers (:func:`iter_frozen_characteristic`).
    levels : (thr_on, thr_off)
        Trigger levels: the function switches a trigger on at ``cf >= thr_on`` and off
        after the last sample with ``cf >= thr_off`` (``0 < thr_off ≤ thr_on``).
    max_len : int or None
        Maximum trigger length in samples (ObsPy's ``max_len``).

    Returns
    -------
    on, off : ndarray of int64
        Sample indices; ``off`` is the last sample with ``cf >= thr_off``.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> x = rng.normal(size=20000); x[12000:12300] *= 20
    >>> on, off = onsets(x, nsta=20, nlta=1000, levels=(4, 1.5))
    >>> on.tolist()
    [12000]
    """
    levels = check_on_off(*levels)
    if max_len is not None and (
        isinstance(max_len, bool) or int(max_len) != max_len or max_len < 1
    ):
        raise AeprocError(f"max_len must be an integer ≥ 1 sample or None, got {max_len!r}")
    nsta, nlta = check_stalta(nsta, nlta, "recursive" if method == "frozen" else method)
    if not (math.isfinite(warmup_lta) and warmup_lta >= 0):
        raise AeprocError(f"warmup_lta must be finite and ≥ 0, got {warmup_lta!r}")
    picks = [p for _, _, p in _blocks(x, method, nsta=nsta, nlta=nlta, levels=levels,
                                      max_len=max_len, chunk_samples=chunk_samples,
                                      progress=progress, name=name, store=False) if len(p)]
    p = np.concatenate(picks) if picks else np.empty((0, 2), dtype=np.int64)
    return p[:, 0].copy(), p[:, 1].copy()
