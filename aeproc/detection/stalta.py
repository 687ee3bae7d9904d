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
``trigger_onset`` applied to that function. Its LTA starts at ``1e-300`` (not 0), so a
flat (all-zero) start gives ``cf = 0`` rather than 0/0; a flat start that lets the LTA
decay below the smallest normal float64 (about 17.6 LTA lengths) makes the function
undefined and is refused — a property of the samples, so the same for every block length.

**Resuming a pass** (:class:`StaLtaState`): everything a pass carries from one sample to
the next (the filters, the frozen LTA's trigger, ``trigger_onset``'s state, the classic
method's last ``nlta`` samples) is its state; :func:`onsets_and_states` gives it at chosen
samples in one pass, and :func:`onsets` started from the state at sample ``i`` on the
samples from ``i`` returns exactly the whole record's triggers after ``i`` (those that
switched on before ``i`` belong to the samples before and are not returned). This is how
:func:`aeproc.campaign.split.detect_split` splits STA/LTA detection across workers;
:func:`resume` hands a state to the ``onsets`` call inside ``detect``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Literal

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

if TYPE_CHECKING:
    from aeproc.settings.detection import Detection

__all__ = ["FREEZE_LIMIT_LTA", "StaLtaSpec", "StaLtaState", "characteristic", "check_stalta",
           "iter_characteristic", "iter_frozen_characteristic", "kernel_blocks", "kernel_spec",
           "onsets", "onsets_and_states", "resume"]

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


def _check_max_len(max_len: Any) -> int | None:
    if max_len is not None and (
        isinstance(max_len, bool) or int(max_len) != max_len or max_len < 1
    ):
        raise AeprocError(f"max_len must be an integer ≥ 1 sample or None, got {max_len!r}")
    return None if max_len is None else int(max_len)


@dataclass(frozen=True)
class StaLtaSpec:
    """What one compiled pass computes: method, windows (samples), trigger levels, max_len.

    Attributes
    ----------
    method : {"recursive", "classic", "frozen"}
        As for :func:`onsets`.
    nsta, nlta : int
        Window lengths in samples, ``1 ≤ nsta < nlta``.
    levels : (float, float)
        ``(thr_on, thr_off)``.
    max_len : int or None
        Maximum trigger length in samples.
    """

    method: str
    nsta: int
    nlta: int
    levels: tuple[float, float]
    max_len: int | None = None

    @classmethod
    def checked(cls, method: str, nsta: Any, nlta: Any, levels: tuple[float, float],
                max_len: Any = None) -> StaLtaSpec:
        """The spec, each value validated (one-line :class:`AeprocError` naming it)."""
        if method not in (*_METHODS, "frozen"):
            raise AeprocError(f"Unknown STA/LTA method {method!r}, must be one of: "
                              "recursive, classic, frozen")
        lv = check_on_off(*levels)
        n_s, n_l = check_stalta(nsta, nlta, "recursive" if method == "frozen" else method)
        return cls(method, n_s, n_l, (float(lv[0]), float(lv[1])), _check_max_len(max_len))


def kernel_spec(settings: Detection, *, fs: float) -> StaLtaSpec:
    """The pass :func:`aeproc.detection.detector.detect` runs for STA/LTA ``settings`` at
    ``fs`` (``sta_s``, ``lta_s``, ``max_len_s`` in samples; ``freeze_lta``: ``"frozen"``).

    Examples
    --------
    >>> from aeproc.settings.detection import Detection
    >>> kernel_spec(Detection().with_options(method="recursive_stalta"), fs=1e6).method
    'frozen'
    """
    from aeproc.detection.hits import seconds_to_samples

    if settings.method == "threshold":
        raise AeprocError("kernel_spec: method = 'threshold' has no STA/LTA pass; use "
                          "'recursive_stalta' or 'classic_stalta'")
    st = settings.stalta
    nsta = seconds_to_samples("sta_s", st.resolved("sta_s"), fs, minimum=1)
    nlta = seconds_to_samples("lta_s", st.resolved("lta_s"), fs, minimum=1)
    max_len = seconds_to_samples("max_len_s", st.max_len_s, fs, minimum=1)
    method = ("classic" if settings.method == "classic_stalta" else
              "frozen" if st.freeze_lta else "recursive")
    return StaLtaSpec.checked(method, nsta, nlta, (st.resolved("thr_on"), st.resolved("thr_off")),
                              max_len)


@dataclass(frozen=True)
class StaLtaState:
    """The state of a compiled pass before sample :attr:`sample` of a record.

    A pass started from it (:func:`onsets` inside :func:`resume`, or :func:`kernel_blocks`
    ``start=``) on the samples from :attr:`sample` continues the whole record's pass
    exactly. The classic method also needs the ``nlta``
    samples before :attr:`sample` (:attr:`previous`): they are samples of the record, not
    held by :func:`onsets_and_states` (hundreds of kB each); give them with
    :meth:`with_previous`.

    Attributes
    ----------
    spec : StaLtaSpec
        The pass it belongs to.
    sample : int
        The record's sample the state is before (0: a fresh pass).
    record_samples : int
        The whole record's length (its zero-variance check is the whole record's).
    values : ndarray of float64
        The kernel's state slots (:mod:`aeproc.detection._stalta_kernels`).
    prev : ndarray of float64 or None
        Classic: the ``nlta`` samples before :attr:`sample` (zeros before the record).
    """

    spec: StaLtaSpec
    sample: int
    record_samples: int
    values: np.ndarray
    prev: np.ndarray | None = None

    @property
    def previous(self) -> tuple[int, int]:
        """``(lo, hi)``: the record's samples :meth:`with_previous` needs (empty unless
        classic)."""
        if self.spec.method != "classic":
            return self.sample, self.sample
        return max(0, self.sample - self.spec.nlta), self.sample

    def with_previous(self, samples: Any) -> StaLtaState:
        """This state with the samples ``record[previous[0]:previous[1]]`` (classic)."""
        lo, hi = self.previous
        x = np.asarray(samples)
        if x.ndim != 1 or len(x) != hi - lo:
            raise AeprocError(f"StaLtaState.with_previous: {hi - lo} samples (record[{lo}:{hi}]) "
                              f"are needed, got an array of shape {x.shape}")
        if self.spec.method != "classic":
            return self
        prev = np.zeros(self.spec.nlta)
        prev[self.spec.nlta - len(x):] = x  # as the kernel holds them: widened to float64
        return replace(self, prev=prev)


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
    """One pass of a compiled STA/LTA kernel over a record, block by block.

    ``start``: continue the pass of a longer record from its state (the block indices given
    to :meth:`run` and the picks are then the longer record's).
    """

    def __init__(self, method: str, nsta: int, nlta: int, levels: tuple[float, float],
                 max_len: int | None, n: int, name: str, start: StaLtaState | None = None
                 ) -> None:
        from aeproc.detection import _stalta_kernels as k

        self.k, self.method, self.nsta, self.nlta = k, method, nsta, nlta
        self.name = name
        self.thr_on, self.thr_off = levels
        self.max_len = _NO_MAX_LEN if max_len is None else int(max_len)
        self.limit = float(math.ceil(FREEZE_LIMIT_LTA * nlta))
        self.spec = StaLtaSpec(method, nsta, nlta, (self.thr_on, self.thr_off), max_len)
        if start is None:
            self.offset, self.record = 0, n
            self.st = k.new_state(1e-300 if method == "frozen" else 0.0)
            self.prev = np.zeros(nlta if method == "classic" else 1)
        else:
            _check_start(start, self.spec, n)
            self.offset, self.record = int(start.sample), int(start.record_samples)
            self.st = np.array(start.values, dtype=np.float64)
            self.prev = (np.array(start.prev, dtype=np.float64) if method == "classic"
                         else np.zeros(1))
        self.n = self.offset + n  # where this pass ends, on the record's grid

    def state(self) -> StaLtaState:
        """The state before the next sample (without the classic ``prev``: samples)."""
        return StaLtaState(self.spec, int(self.st[self.k.S_I]), self.record, self.st.copy())

    def run(self, block: np.ndarray, lo: int, *, store: bool) -> tuple[np.ndarray, np.ndarray]:
        """Return the block's function (empty unless ``store``) and the triggers it closed;
        ``lo`` is the block's first sample on the record's grid."""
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
        k, st, name, n = self.k, self.st, self.name, self.record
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
        if self.method == "frozen" and st[k.S_TINY] >= 0:
            raise AeprocError(f"STA/LTA of {name} is undefined: the LTA is zero (flat, "
                              "zero-variance samples); use the threshold detector")

    def open_trigger(self) -> np.ndarray:
        """The trigger still on at the end of the pass, closed at its last sample."""
        k, st = self.k, self.st
        if st[k.S_TRIG]:
            return np.array([[int(st[k.S_ON]), self.n - 1]], dtype=np.int64)
        return np.empty((0, 2), dtype=np.int64)


def _check_start(start: Any, spec: StaLtaSpec, n: int) -> None:
    """A start state that fits the pass ``spec`` over ``n`` samples (one-line errors)."""
    if not isinstance(start, StaLtaState):
        raise AeprocError(f"start must be an aeproc.detection.stalta.StaLtaState, got "
                          f"{type(start).__name__}")
    if start.spec != spec:
        raise AeprocError(f"start: the state is of the pass {start.spec}, not of this one "
                          f"({spec}); use the state of the same settings")
    if start.sample + n > start.record_samples:
        raise AeprocError(f"start: the state at sample {start.sample} of a record of "
                          f"{start.record_samples} samples cannot continue over {n} more")
    if spec.method == "classic" and (start.prev is None or len(start.prev) != spec.nlta):
        raise AeprocError(f"start: the classic state at sample {start.sample} needs the "
                          f"{spec.nlta} samples before it; add them with "
                          "StaLtaState.with_previous(record[lo:hi]), (lo, hi) = .previous")


def kernel_blocks(x: Any, spec: StaLtaSpec, *, chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
                  progress: bool = False, name: str = "x", store: bool = False,
                  start: StaLtaState | None = None
                  ) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Yield ``(lo, cf, picks)`` per block of one compiled pass over ``x``, then
    ``(len(x), empty, the trigger still open at the end)``.

    ``cf`` is the block's function (empty unless ``store``); ``picks`` the ``(on, off)``
    rows of the triggers the block closed, indices into ``x``. With ``start`` (the state of
    a longer record's pass at its sample ``start.sample``, where ``x`` begins) the pass
    continues that record's: triggers that switched on before ``x`` are left out.
    """
    n = source_length(x, name=name)
    run = _Pass(spec.method, spec.nsta, spec.nlta, spec.levels, spec.max_len, n, name,
                start=start)
    off = run.offset
    bar = progress_bar(n, progress=progress, desc=f"{spec.method} STA/LTA {name}")
    try:
        for _, lo, hi in chunk_bounds(n, chunk_samples=chunk_samples):
            cf, picks = run.run(_read(x, lo, hi, name), off + lo, store=store)
            bar.update(hi - lo)
            yield lo, cf, _local(picks, off)
        yield n, np.empty(0), _local(run.open_trigger(), off)
    finally:
        bar.close()


def _local(picks: np.ndarray, offset: int) -> np.ndarray:
    """Picks on the grid of a pass starting at ``offset``; those on before it left out."""
    if not offset:
        return picks
    p = picks - offset
    return p[p[:, 0] >= 0]


def onsets_and_states(x: Any, spec: StaLtaSpec, at: Sequence[int], *,
                      chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
                      progress: bool = False, name: str = "x"
                      ) -> tuple[np.ndarray, np.ndarray, dict[int, StaLtaState]]:
    """One pass over ``x``: its trigger ``on, off`` samples (as :func:`onsets`) and the
    pass's state before each sample of ``at`` (``0 ≤ a ≤ len(x)``).

    The states let a pass start at any of those samples (:class:`StaLtaState`); the blocks
    are cut at them too, which changes nothing (the pass is exact in blocks).

    Examples
    --------
    >>> x = np.random.default_rng(1).normal(size=20000); x[12000:12300] *= 20
    >>> spec = StaLtaSpec.checked("frozen", 20, 1000, (4.0, 1.5))
    >>> on, off, states = onsets_and_states(x, spec, [11900])
    >>> with resume(states[11900]):
    ...     on2, off2 = onsets(x[11900:], nsta=20, nlta=1000, levels=(4.0, 1.5),
    ...                        method="frozen")
    >>> on.tolist(), (on2 + 11900).tolist(), bool(off[0] == off2[0] + 11900)
    ([12000], [12000], True)
    """
    n = source_length(x, name=name)
    marks = sorted({int(a) for a in at})
    if marks and (marks[0] < 0 or marks[-1] > n):
        raise AeprocError(f"onsets_and_states: at must lie in [0, {n}] (the samples of "
                          f"{name}), got {marks[0] if marks[0] < 0 else marks[-1]}")
    run = _Pass(spec.method, spec.nsta, spec.nlta, spec.levels, spec.max_len, n, name)
    edges = sorted({lo for _, lo, _ in chunk_bounds(n, chunk_samples=chunk_samples)}
                   | set(marks) | {n})
    want, states, picks = set(marks), {}, []
    bar = progress_bar(n, progress=progress, desc=f"{spec.method} STA/LTA {name}")
    try:
        for lo, hi in itertools.pairwise(edges):
            if lo in want:
                states[lo] = run.state()
            _, p = run.run(_read(x, lo, hi, name), lo, store=False)
            if len(p):
                picks.append(p)
            bar.update(hi - lo)
    finally:
        bar.close()
    if n in want:
        states[n] = run.state()
    picks.append(run.open_trigger())
    p = np.concatenate(picks)
    return p[:, 0].copy(), p[:, 1].copy(), states


#: The state the next :func:`onsets` call starts from (:func:`resume`).
_RESUME: ContextVar[list[StaLtaState] | None] = ContextVar("aeproc_stalta_resume",
                                                           default=None)


@contextmanager
def resume(state: StaLtaState | None) -> Iterator[None]:
    """Inside, the next :func:`onsets` call (one) starts from ``state``.

    For a caller that runs :func:`aeproc.detection.detector.detect` on a piece of a record
    (its samples from ``state.sample``), which calls ``onsets`` itself:
    :func:`aeproc.campaign.split.detect_split`. A second ``onsets`` call inside raises (one
    state continues one pass); ``None`` changes nothing. The state applies to this thread
    (or task) only.
    """
    if state is None:
        yield
        return
    token = _RESUME.set([state])
    try:
        yield
    finally:
        _RESUME.reset(token)


def _resumed() -> StaLtaState | None:
    """The state handed in by :func:`resume`, taken (None outside it)."""
    pending = _RESUME.get()
    if pending is None:
        return None
    if not pending:
        raise AeprocError("resume: the STA/LTA state was used by an earlier onsets call; a "
                          "state continues one pass (one gap-free trace per resume)")
    return pending.pop()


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
    for lo, cf, _ in kernel_blocks(x, StaLtaSpec("frozen", nsta, nlta, levels),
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
    for lo, cf, _ in kernel_blocks(x, StaLtaSpec(method, nsta, nlta, _NO_LEVELS),
                                   chunk_samples=chunk_samples, progress=progress, name=name,
                                   store=True):  # fmt: skip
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

    Inside :func:`resume` (``with resume(state): onsets(x[state.sample:], ...)``), ``x`` is
    a longer record's samples from ``state.sample``: the pass continues that record's pass
    from its state there (:func:`onsets_and_states`), and the result is the whole record's
    triggers that switch on in ``x``, indices into ``x``. The lower-level
    :func:`kernel_blocks` takes the state as ``start=``.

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
    max_len = _check_max_len(max_len)
    nsta, nlta = check_stalta(nsta, nlta, "recursive" if method == "frozen" else method)
    if not (math.isfinite(warmup_lta) and warmup_lta >= 0):
        raise AeprocError(f"warmup_lta must be finite and ≥ 0, got {warmup_lta!r}")
    start = _resumed()
    spec = StaLtaSpec(method, nsta, nlta, levels, max_len)
    picks = [p for _, _, p in kernel_blocks(x, spec, chunk_samples=chunk_samples,
                                            progress=progress, name=name, store=False,
                                            start=start) if len(p)]
    p = np.concatenate(picks) if picks else np.empty((0, 2), dtype=np.int64)
    return p[:, 0].copy(), p[:, 1].copy()
