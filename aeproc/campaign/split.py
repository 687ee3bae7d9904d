"""One long record split across Dask workers, the catalog equal to the serial one bit for bit.

:func:`detect_split` cuts a record into blocks of about ``block_s`` and runs
:func:`aeproc.detection.detector.detect` on each block (with margins) on a
``dask.distributed`` cluster; the blocks' hits are put together, renumbered and grouped
into events over the whole catalog. The result equals ``detect(trace, settings)`` on the
whole trace (every column, ``check_exact``; the ``attrs`` too), whatever the block length
and the number of workers. Why, by construction:

**Cut points are quiet points of the data.** Let ``G`` be the *quiet gap*
(:func:`quiet_gap_samples`): at least ``n_hdt + n_hlt`` samples (HDT + HLT) and at least the
tail analysis's reach, ``n_tail + 2·n_W + n_aic + 2`` (the longest tail
:data:`aeproc.detection.tails.TAIL_MAX_S`, the envelope window ``n_W`` and the AIC
pretrigger ``n_aic``). A sample ``q`` is *quiet* when no sample of ``[q − G, q)`` is at or
above the threshold (the record's start is quiet). At a quiet point:

- the hit grouping is idle whatever came before: every earlier hit's last crossing ``e`` is
  before ``q − G``, so its close ``C ≤ e + n_hdt + 1`` (the maximum-duration rule only
  closes earlier) and its lockout ends at ``C + n_hlt ≤ q`` (hits.py's definitions); the
  first crossing at or after ``q`` triggers a hit, as at a record's start;
- no hit triggered at or after ``q`` touches one triggered before it: the AIC window and
  the tail window start after ``trigger − n_aic − n_W > q − G``, past the previous hit's last
  crossing; the previous hit's tail ends within ``n_tail`` of its last crossing, so before
  ``q`` (the envelope end rule cannot join across ``q``) and before the next hit's window
  (the cap at the next hit never binds).

So the hits triggered in ``[q_k, q_{k+1})`` of two quiet points, with their features,
depend only on the samples from ``q_k − margin`` to ``q_{k+1} + margin``
(:func:`split_margin_samples`: pretrigger, AIC and envelope windows before; the tails and a
fixed-length spectrum after). The cut ``q_k`` is the first quiet point at or after the
nominal edge ``k·block``: a property of the data alone, found by scanning forward from the
edge (a few milliseconds of a typical record, never the whole). A block with no quiet point
(its cut is at or past the next edge) is merged with the block before it: that block's work
runs from its cut to the next cut that exists (:class:`SplitPlan` says how many merged).

**One threshold and one noise level for the whole record.** The threshold (and the
burst-free noise σ the tails and the envelope end rule use) is computed once, on the whole
trace, with :func:`aeproc.detection.noise.trace_threshold`, as ``detect`` does, and each
block's ``detect`` uses it (``detect(..., thresholds={trace_id: that result})``).

**STA/LTA detection** (``recursive_stalta``, frozen or not, and ``classic_stalta``): the
characteristic function and its triggers carry state over the whole record (the recursive
filters have infinite memory), so a block cannot start afresh, nor after a warm-up, and be
exact. Instead a **serial pre-pass** in the client runs the compiled kernels once over the
whole record (:func:`aeproc.detection.stalta.onsets_and_states`: no function stored, only
the triggers and the kernel's state — STA, LTA, the frozen LTA's trigger and hold count,
``trigger_onset``'s state, the classic method's running sums — at one sample per nominal
edge, ``edge − margin``); each block's task then runs ``detect`` on its samples from that
sample with the pass resumed from that state (:func:`aeproc.detection.stalta.resume`; the
classic method's last ``nlta`` samples are read by the task with its block), so every
block's function and triggers are the whole record's, bit for bit, the warm-up (the first
``nlta`` samples, where the function is 0) included. The kernel state is carried, so the
cuts need not wait for the trigger to be off in the kernel's sense; what the cuts still
need is the rest of a hit's definition — AIC window, tails, the envelope end rule — which
reads around each trigger window. So the **cuts are quiet points of the pre-pass's trigger
windows** (:func:`stalta_cuts`): ``q`` is quiet when every trigger that switched on before
``q`` ended (its off sample, clipped to the record) before ``q − G``, ``G`` the tail
analysis's reach above (no HDT/HLT: STA/LTA hits have no such grouping) — the same
argument as for threshold crossings, with a hit's off sample as its last crossing (the
trigger is off at ``q``, every hit window before it closed). The cut is the first quiet
point at or after each nominal edge; a block without one is merged as above. The pre-pass
costs a read of the record and the kernel's arithmetic (no features, no AIC, no tails):
one more kernel pass, 11–16 % of serial STA/LTA ``detect`` as measured so far (under load;
``docs/campaigns.md``), in the client before the blocks run.

**Not offered** (each a one-line :class:`~aeproc.core.errors.AeprocError`): a noise track
(``noise_window_s``: its windows run from the record's start), and records with gaps or
several traces (give one gap-free trace).

Sources: an ObsPy ``Trace`` (or a ``Stream`` of one trace) in memory, whose blocks are
sent to the workers, or a recording file any reader of :func:`aeproc.io.read` opens,
which every worker opens itself (the workers must see the same path). Of an aeproc HDF5
file a block's task reads, and checks finite, only its own window (memory-mapped); a
format whose reader decodes the whole file, such as MiniSEED or TDMS, is opened whole
once by every worker (and checked whole): convert long records to HDF5 first.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError
from aeproc.core.timing import onset_ns_from
from aeproc.settings.detection import Detection

if TYPE_CHECKING:
    from obspy import Trace


__all__ = ["DEFAULT_BLOCK_S", "SAMPLE_COLUMNS", "SplitPlan", "detect_split", "find_cut",
           "plan_split", "plan_stalta_split", "quiet_gap_samples", "split_margin_samples",
           "stalta_cuts", "stalta_state_samples"]

log = get_logger(__name__)

#: Nominal block length (s) of :func:`detect_split`: 10 s of a 1 MHz channel is 40 MB of
#: float32, long beside the margins (~10 ms) and the scheduler's per-task cost (~ms).
DEFAULT_BLOCK_S = 10.0

#: Catalog columns holding sample indices (shifted by a block's first sample).
SAMPLE_COLUMNS = ("start_sample", "onset_sample", "trigger_sample", "peak_sample",
                  "end_sample", "aic_onset_sample", "tail_end_sample")



def _samples(name: str, seconds: float | None, fs: float) -> int:
    from aeproc.detection.hits import seconds_to_samples

    return int(seconds_to_samples(name, seconds, fs, none=0) or 0)


def quiet_gap_samples(settings: Detection, *, fs: float) -> int:
    """The quiet gap ``G`` (samples) of the module docstring, for ``settings`` at ``fs``."""
    from aeproc.detection.tails import tail_windows

    h = settings.hits
    n_w, n_tail = tail_windows(fs)
    n_aic = _samples("aic_pretrigger_s", settings.picking.aic_pretrigger_s, fs)
    reach = n_tail + 2 * n_w + n_aic + 2
    if settings.method != "threshold":  # STA/LTA hits: no HDT/HLT grouping
        return int(reach)
    grouping = _samples("hdt_s", h.hdt_s, fs) + _samples("hlt_s", h.hlt_s, fs)
    return int(max(grouping, reach))


def split_margin_samples(settings: Detection, *, fs: float) -> int:
    """Samples read on each side of a block's cut points (what a hit reads around itself)."""
    from aeproc.detection.features import spectrum_convention
    from aeproc.detection.tails import tail_windows

    n_w, _ = tail_windows(fs)
    conv = spectrum_convention(settings.features)
    nfft = int(conv.nfft or 0) if conv.fixed_length else 0
    reach = (_samples("pretrigger_s", settings.hits.pretrigger_s, fs)
             + _samples("aic_pretrigger_s", settings.picking.aic_pretrigger_s, fs))
    return int(quiet_gap_samples(settings, fs=fs) + reach + nfft + 4 * n_w + 16)


def find_cut(x: Any, edge: int, *, threshold_V: float, gap: int,
             chunk_samples: int = 1 << 16) -> int:
    """The first quiet point at or after ``edge``: no sample of ``[q − gap, q)`` is at or
    above ``threshold_V`` (``len(x)`` if none; ``0`` for ``edge ≤ 0``).

    The comparison is the hit detector's own (:func:`aeproc.detection.hits.crossing_mask`);
    ``x`` is read forward from ``edge − gap`` in blocks of ``chunk_samples`` until the point
    is found.

    Examples
    --------
    >>> x = np.zeros(100); x[[10, 30, 31, 60]] = 1.0
    >>> [find_cut(x, e, threshold_V=0.5, gap=5) for e in (0, 12, 33, 40, 95)]
    [0, 16, 37, 40, 95]
    """
    from aeproc.detection.hits import crossing_mask

    n = len(x)
    if edge <= 0:
        return 0
    if edge >= n:
        return n
    gap = int(gap)
    pos = max(0, edge - gap)
    cand = edge  # the candidate quiet point, given the crossings seen so far
    step = max(int(chunk_samples), 4 * gap)
    while pos < n:
        hi = min(n, pos + step)
        c = np.flatnonzero(crossing_mask(np.asarray(x[pos:hi]), threshold_V)) + pos
        if len(c):
            # the candidate after each crossing, given the one before it
            prev_cand = np.maximum(edge, np.r_[cand - gap - 1, c[:-1]] + gap + 1)
            prev_cand[0] = cand
            ok = np.flatnonzero(c >= prev_cand)
            if len(ok):
                return int(prev_cand[ok[0]])
            cand = max(edge, int(c[-1]) + gap + 1)
        if cand <= hi:
            return min(cand, n)
        pos = hi
    return min(cand, n)


@dataclass(frozen=True)
class SplitPlan:
    """Where a record is cut.

    Attributes
    ----------
    cuts : ndarray of int64
        Increasing cut samples, ``cuts[0] = 0``, ``cuts[-1] = n``; block ``k`` keeps the hits
        triggered in ``[cuts[k], cuts[k + 1])``.
    gap_samples, margin_samples, block_samples : int
        The quiet gap, the margin read on each side and the nominal block length.
    merged : int
        Nominal blocks without a quiet point, merged with the block before them.
    starts : ndarray of int64 or None
        STA/LTA: the sample each block's task starts at (``≤ cuts[k] − margin``; the
        pre-pass's state is there): ``nominal edge − margin`` of the block's edge.
    """

    cuts: np.ndarray
    gap_samples: int
    margin_samples: int
    block_samples: int
    merged: int
    starts: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.cuts) - 1

    def block(self, k: int, n: int) -> tuple[int, int]:
        """Samples ``[lo, hi)`` block ``k`` reads (its cuts with the margins; for STA/LTA
        from :attr:`starts`, where the pre-pass's state is)."""
        lo = (max(0, int(self.cuts[k]) - self.margin_samples) if self.starts is None
              else int(self.starts[k]))
        return lo, min(n, int(self.cuts[k + 1]) + self.margin_samples)


def plan_split(x: Any, settings: Detection, *, fs: float, threshold_V: float,
               block_samples: int) -> SplitPlan:
    """The cut points of ``x`` (see the module docstring) for nominal blocks of
    ``block_samples``."""
    n = len(x)
    gap = quiet_gap_samples(settings, fs=fs)
    edges = range(int(block_samples), n, int(block_samples))
    found = [find_cut(x, e, threshold_V=threshold_V, gap=gap) for e in edges]
    cuts = np.unique(np.asarray([0, *found, n], dtype=np.int64))
    return SplitPlan(cuts=cuts, gap_samples=gap,
                     margin_samples=split_margin_samples(settings, fs=fs),
                     block_samples=int(block_samples), merged=len(edges) + 2 - len(cuts))


def stalta_cuts(on: np.ndarray, end: np.ndarray, edges: Sequence[int], *, gap: int,
                n: int) -> np.ndarray:
    """The first quiet point at or after each of ``edges`` for the trigger windows
    ``[on, end]`` (sorted, not overlapping): ``q`` is quiet when every window with
    ``on < q`` has ``end < q − gap`` (``n`` if none before ``n``).

    Examples
    --------
    >>> stalta_cuts(np.array([10, 40]), np.array([20, 45]), [5, 15, 26, 27, 60], gap=5,
    ...             n=100).tolist()
    [5, 26, 26, 27, 60]
    """
    lo = np.asarray(on, dtype=np.int64) + 1  # q in [on + 1, end + gap] is not quiet:
    hi = np.asarray(end, dtype=np.int64) + int(gap) + 1  # intervals [lo, hi)
    e = np.asarray(list(edges), dtype=np.int64)
    q = e
    if len(lo):  # their union: a run starts where an interval begins past all before it
        first = np.flatnonzero(np.r_[True, lo[1:] > np.maximum.accumulate(hi)[:-1]])
        starts, stops = lo[first], np.maximum.reduceat(hi, first)
        k = np.searchsorted(starts, e, side="right") - 1
        kk = np.maximum(k, 0)
        q = np.where((k >= 0) & (e < stops[kk]), stops[kk], e)
    return np.minimum(q, n)


def plan_stalta_split(on: np.ndarray, off: np.ndarray, settings: Detection, *, fs: float,
                      n: int, block_samples: int) -> SplitPlan:
    """The cut points of a record of ``n`` samples from its STA/LTA triggers ``on, off``
    (the pre-pass's; the off samples clipped to the record as ``detect`` does), and each
    block's start ``nominal edge − margin`` (module docstring)."""
    gap = quiet_gap_samples(settings, fs=fs)
    margin = split_margin_samples(settings, fs=fs)
    b = int(block_samples)
    edges = list(range(b, n, b))
    found = stalta_cuts(on, np.minimum(off, n - 1), edges, gap=gap, n=n)
    cuts = np.unique(np.r_[np.int64(0), found, np.int64(n)].astype(np.int64))
    # the nominal edge each cut came from (the last edge at or before it: that edge's
    # first quiet point is the cut too), where the pre-pass's state was taken
    starts = np.maximum((cuts[:-1] // b) * b - margin, 0)
    starts[0] = 0
    return SplitPlan(cuts=cuts, gap_samples=gap, margin_samples=margin, block_samples=b,
                     merged=len(edges) + 2 - len(cuts), starts=starts.astype(np.int64))


def stalta_state_samples(n: int, settings: Detection, *, fs: float,
                         block_samples: int) -> list[int]:
    """The samples where the pre-pass takes its state: ``edge − margin`` of every nominal
    edge (clipped at 0), those :func:`plan_stalta_split` starts blocks at."""
    margin = split_margin_samples(settings, fs=fs)
    b = int(block_samples)
    return sorted({max(0, e - margin) for e in range(b, n, b)})


def _check(settings: Detection | None, block_s: Any) -> tuple[Detection, float]:
    s = Detection() if settings is None else settings
    if not isinstance(s, Detection):
        raise AeprocError(f"settings must be an aeproc.settings.Detection, got "
                          f"{type(settings).__name__}")
    if s.hits.noise_window_s is not None:
        raise AeprocError(f"detect_split: noise_window_s = {s.hits.noise_window_s!r} is not "
                          "offered (the noise track's windows run from the record's start); "
                          "leave it unset or use detect")
    if (isinstance(block_s, bool) or not isinstance(block_s, int | float)
            or not np.isfinite(block_s) or block_s <= 0):
        raise AeprocError(f"detect_split: block_s = {block_s!r} must be a finite number of "
                          "seconds > 0")
    return s, float(block_s)


def _one_trace(source: Any, roles: Sequence[str] | None) -> Trace:
    """The one gap-free trace of ``source`` (a Trace, a Stream or a recording file)."""
    from obspy import Stream, Trace

    where = ""
    if isinstance(source, str | os.PathLike):
        from aeproc.io import read

        where = f"{str(source)!r}: "
        source = read(Path(source))
    traces = [source] if isinstance(source, Trace) else list(source) \
        if isinstance(source, Stream) else None
    if traces is None:
        raise AeprocError(f"detect_split: source must be an obspy Trace or Stream or a "
                          f"recording file, got {type(source).__name__}")
    picked = [t for t in traces if roles is None
              or (t.stats.get("aeproc") or {}).get("role") in (None, *roles)]
    if len(picked) != 1:
        raise AeprocError(f"detect_split: {where}{len(picked)} traces of roles {roles!r}; give "
                          "one trace (split a Stream by trace and call detect_split on each)")
    tr = picked[0]
    if isinstance(tr.data, np.ma.MaskedArray):
        raise AeprocError(f"detect_split: {where}trace {tr.id} has gaps (masked samples); "
                          "give a gap-free trace, or use detect")
    return tr


@dataclass(frozen=True)
class _Block:
    """What one block's task needs (plain data: it travels to the worker)."""

    lo: int
    hi: int
    keep: tuple[int, int]
    state: Any  # STA/LTA: the pre-pass's StaLtaState at ``lo`` (None: a fresh pass)
    pre: int  # the first sample read: ``lo`` less the classic STA/LTA's previous samples
    path: str | None
    trace_id: str
    header: dict[str, Any]
    settings: Detection
    threshold: Any
    roles: tuple[str, ...] | None
    rate: float | None
    inputs: list[dict[str, Any]] | None


@functools.lru_cache(maxsize=4)
def _opened(path: str, roles: tuple[str, ...] | None, mtime_ns: int, size: int) -> Trace:
    """The trace of ``path`` as a worker opened it, kept for the worker's next blocks.

    Opening checks every sample (the readers' finite-sample scan), so opening the file per
    block made each block's task scan the whole record: the work of a split grew as the
    record's length times its number of blocks. A worker opens the file once (a memory map;
    a changed file — another modification time or size — is opened again).
    """
    return _one_trace(path, roles)


def _block_samples(b: _Block) -> np.ndarray:
    """Samples ``[b.pre, b.hi)`` of the block's file, as the worker reads them.

    An aeproc HDF5 file: that window alone (:func:`aeproc.io.hdf5.read_stream` with
    ``starttime``/``endtime``: mapped, or read, and checked finite, only there), so a worker
    reads its blocks and nothing else — opened whole, every worker read and checked the
    whole record once (on a cluster of ``W`` workers, ``W`` reads of every record). Any
    other format, or a window that does not come back as exactly those samples: the file
    opened whole once per worker (:func:`_opened`).
    """
    from obspy import UTCDateTime

    from aeproc.io.hdf5 import is_hdf5, read_stream

    path = str(b.path)
    fs, t0_ns = float(b.header["sampling_rate"]), int(b.header["starttime_ns"])
    if b.hi > b.pre and is_hdf5(path):
        first_ns = int(onset_ns_from(t0_ns, b.pre, fs=fs))
        st = read_stream(path, ids=[b.trace_id], starttime=UTCDateTime(ns=first_ns),
                         endtime=UTCDateTime(ns=int(onset_ns_from(t0_ns, b.hi - 1, fs=fs))))
        tr = _one_trace(st, b.roles)
        if len(tr.data) == b.hi - b.pre and int(tr.stats.starttime.ns) == first_ns:
            return np.asarray(tr.data)
    s = os.stat(path)
    return np.asarray(_opened(path, b.roles, s.st_mtime_ns, s.st_size).data[b.pre:b.hi])


def _block_task(block: _Block, data: np.ndarray | None) -> tuple[pd.DataFrame, dict[str, Any]]:
    """One block's kept rows (samples and onsets on the whole record's grid) and attrs."""
    from obspy import Trace, UTCDateTime

    from aeproc.detection.detector import detect
    from aeproc.detection.stalta import resume

    b = block
    if data is None:  # the worker reads its own block of the file
        data = _block_samples(b)
    head, data = data[:b.lo - b.pre], data[b.lo - b.pre:]
    state = None if b.state is None else b.state.with_previous(head)
    hdr = dict(b.header)
    fs, t0_ns = float(hdr["sampling_rate"]), int(hdr.pop("starttime_ns"))
    hdr["starttime"] = UTCDateTime(ns=int(onset_ns_from(t0_ns, b.lo, fs=fs)))
    hdr["npts"] = len(data)
    tr = Trace(data=data, header=hdr)
    with resume(state):  # STA/LTA: detect's pass continues the whole record's
        cat = detect(tr, b.settings, roles=b.roles, displacement_rate_m_per_s=b.rate,
                     inputs=b.inputs, thresholds={tr.id: b.threshold})
    # the attrs apart: pandas deep-copies a frame's attrs into every frame an operation
    # makes (a dozen below: a third of a small block's task, profiled)
    attrs, cat.attrs = cat.attrs, {}
    trig = cat["trigger_sample"].to_numpy() + b.lo
    out = cat[(trig >= b.keep[0]) & (trig < b.keep[1])].reset_index(drop=True)
    for c in SAMPLE_COLUMNS:
        if c in out:
            out[c] = out[c].to_numpy() + b.lo
    out["onset_ns"] = np.asarray(onset_ns_from(t0_ns, out["onset_sample"].to_numpy(), fs=fs),
                                 dtype=np.int64).reshape(-1)
    return out, attrs


def detect_split(source: Any, settings: Detection | None = None, *, scheduler: Any = None,
                 workers: int | None = None, block_s: float = DEFAULT_BLOCK_S,
                 roles: Sequence[str] | None = ("hf",),
                 displacement_rate_m_per_s: float | None = None,
                 inputs: list[dict[str, Any]] | None = None) -> pd.DataFrame:
    """:func:`aeproc.detection.detector.detect` of one long trace, in blocks on Dask workers.

    Parameters
    ----------
    source : obspy.Trace, obspy.Stream or path
        One gap-free trace (a Stream of one trace of ``roles``), or a recording file that
        each worker reads its block of (see the module docstring).
    settings : aeproc.settings.Detection, optional
        The detector's settings, threshold or STA/LTA (no ``noise_window_s``).
    scheduler : None, str or distributed.Client
        As :func:`aeproc.campaign.engine.run_campaign`: None, an embedded local cluster.
    workers : int, optional
        Worker processes of the embedded cluster (default: the number of cores).
    block_s : float
        Nominal block length in seconds; each cut is the first quiet point after it.
    roles, displacement_rate_m_per_s, inputs
        As for ``detect``.

    Returns
    -------
    pandas.DataFrame
        The catalog ``detect(source, settings, ...)`` gives, bit for bit, with its ``attrs``;
        ``attrs["split"]`` is not added (the frame is the serial one).
    """
    from aeproc.campaign._cluster import check_cluster_options, client_of
    from aeproc.detection.catalog import group_events
    from aeproc.detection.hits import check_fs
    from aeproc.detection.noise import trace_threshold

    s, block_s = _check(settings, block_s)
    check_cluster_options(scheduler, workers)
    path = str(source) if isinstance(source, str | os.PathLike) else None
    tr = _one_trace(source, roles)
    fs = check_fs(tr.stats.sampling_rate)
    meta = tr.stats.get("aeproc") or {}
    gain_dB = float(meta.get("gain_dB", 0.0) or 0.0)
    name = f"trace {tr.id}"
    tt = trace_threshold(s.hits, [tr], gain_dB=gain_dB, name=name,
                         automatic=s.method == "threshold")
    n = len(tr.data)
    n_block = max(1, round(block_s * fs))
    states: dict[int, Any] = {}
    if s.method == "threshold":
        plan = plan_split(tr.data, s, fs=fs, threshold_V=float(tt.threshold_V),
                          block_samples=n_block)
    else:  # the serial pre-pass: the triggers and the kernel's state at each block start
        from aeproc.detection.stalta import kernel_spec, onsets_and_states

        on, off, states = onsets_and_states(
            tr.data, kernel_spec(s, fs=fs),
            stalta_state_samples(n, s, fs=fs, block_samples=n_block), name=name)
        plan = plan_stalta_split(on, off, s, fs=fs, n=n, block_samples=n_block)
    if plan.merged:
        log.info("trace %s: %d block(s) without a quiet point merged with the one before",
                 tr.id, plan.merged)
    header = {k: v for k, v in tr.stats.items() if k not in ("starttime", "endtime", "npts",
                                                              "delta")}
    header["starttime_ns"] = int(tr.stats.starttime.ns)
    blocks = []
    for k in range(len(plan)):
        lo, hi = plan.block(k, n)
        state = states[lo] if lo and states else None  # block 0: a fresh pass
        blocks.append(_Block(lo=lo, hi=hi, keep=(int(plan.cuts[k]), int(plan.cuts[k + 1])),
                             state=state, pre=lo if state is None else state.previous[0],
                             path=path, trace_id=tr.id, header=header, settings=s,
                             threshold=tt, roles=tuple(roles) if roles is not None else None,
                             rate=displacement_rate_m_per_s, inputs=inputs))
    with client_of(scheduler, workers) as client:
        futures = []
        for b in blocks:
            data = None if path else client.scatter(np.asarray(tr.data[b.pre:b.hi]))
            futures.append(client.submit(_block_task, b, data, pure=False))
        results = client.gather(futures)
    return _assemble(results, s, record_start_ns=int(tr.stats.starttime.ns),
                     rate=displacement_rate_m_per_s, group=group_events)


def _assemble(results: list[tuple[pd.DataFrame, dict[str, Any]]], s: Detection, *,
              record_start_ns: int, rate: float | None, group: Any) -> pd.DataFrame:
    """The blocks' rows as one catalog, numbered and grouped as ``detect`` does."""
    frames = [f for f, _ in results]
    nonempty = [f for f in frames if len(f)] or frames[:1]
    cat = pd.concat(nonempty, ignore_index=True)
    cat = cat.sort_values(["onset_ns", "trace_id"], kind="stable", ignore_index=True)
    cat["hit_id"] = np.arange(len(cat), dtype=np.int64)
    cat["event_id"] = np.full(len(cat), -1, dtype=np.int64)
    cat["onset_s"] = (cat["onset_ns"].to_numpy() - record_start_ns) / 1e9
    cat["displacement_m"] = cat["onset_s"] * rate if rate is not None else np.nan
    attrs = dict(results[0][1])  # block 0 starts at the record's start: the serial attrs
    attrs.pop("event_window_s", None)
    cat.attrs = attrs
    if s.event_window_s is not None:
        cat = group(cat, window_s=s.event_window_s)
    return cat
