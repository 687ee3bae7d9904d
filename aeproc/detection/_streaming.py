"""The catalog of a Stream measured and written in superblocks (:func:`detect_to_file`'s engine).

Each gap-free segment is processed a superblock (:data:`SUPERBLOCK_SAMPLES` samples) at a
time, end to end: the hit windows closed in it (threshold grouping or STA/LTA, their state
carried from block to block), their AIC onsets, tails, features, and the catalog rows,
which go to the :class:`~aeproc.detection._catalog_writer.CatalogWriter` as soon as no row
of another trace can come before them. Per hit only the current superblock's arrays are
held (and one byte, the returned ``trace_id`` code), so memory does not grow with the
record.

The rows are those of the whole-frame :func:`~aeproc.detection.detector.detect`, bit for
bit. What a hit's results depend on outside its superblock is carried:

- **AIC**: a pick depends on the previous hit's end: the previous hit is picked with the
  new ones (and its pick dropped).
- **Tails**: a hit's window starts after the previous hit's last crossing and its
  analysis runs up to the next hit's window; a joined group may take any number of later
  hits. The hits not yet final (the last group of the run: its limit, the next hit, is not
  known yet) wait for the next superblock; ``tail_energies(..., prev_end=)`` starts the run
  after the previous hit. Onsets re-picked after a join see the previous final hit.
- **Features**: a hit's features depend only on its own samples and the settings, not on
  the batch it is measured in (tested in ``tests/aeproc/detection/test_features_batches.py``),
  so each superblock's final hits are measured together, nothing carried.
- **Order**: each trace's rows come in time order; the traces' streams are merged by
  ``(onset_ns, trace_id)``, the key of the whole frame's stable sort; hit and event ids
  (:func:`aeproc.detection.catalog.group_events`' rule) are counted on the way. A trace's
  onsets cannot come out of order: its segments are in time order and do not overlap
  (:func:`aeproc.detection._segments._segments`), and within a segment a hit's onset lies
  in its AIC window, which starts after the previous hit's end
  (:func:`aeproc.detection.aic.aic_windows`), or is its trigger. A violation of this
  invariant is a bug, reported as an error naming the trace (never a wrong catalog).
- **Columns**: traces whose columns differ (default partial-power bands follow each
  trace's rate) give the whole frame's union of columns: every part is conformed to
  :func:`_template`, the union of every segment's columns in the whole frame's order, so
  each part has the union's columns, order and dtypes (the common dtype of a column over
  all segments; a trace without the column is NaN there, as in the whole frame's
  ``pd.concat``).
- **No pandas**: the parts are dicts of column arrays (``_SegHits.columns``), assembled and
  written as such (:class:`~aeproc.detection._catalog_writer.CatalogWriter` writes HDF5 from
  them; CSV and Parquet through the frame they stand for), so ``aeproc detect -o x.h5``
  does not import pandas (~0.3 s of start-up).
- **Noise track**: with ``noise_window_s`` and a sigma-based threshold, the threshold
  detector follows the track block by block (``iter_threshold_hits(threshold_track=)``)
  and each hit's counts use its own window's threshold, as in the whole frame.

No case falls back to assembling the catalog in memory.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError
from aeproc.detection._run import (
    LEAD,
    _attrs,
    _ids,
    _prepare,
    _Run,
    _warn_counts,
    _window_counts,
)
from aeproc.detection._seghits import _aic_kw, _merge, _repick, _SegPlan
from aeproc.detection.aic import aic_onsets
from aeproc.detection.hits import HitWindows, find_peaks, iter_threshold_hits, seconds_to_samples
from aeproc.detection.tails import TAIL_COLUMNS, tail_energies

if TYPE_CHECKING:
    import os

    import pandas as pd
    from obspy import Stream, Trace

    from aeproc.settings.detection import Detection

log = get_logger(__name__)

#: Samples of a segment processed end to end at once (16.8 s at 1 MHz); a superblock ends at
#: the first detection block edge (``chunk_samples``) at or after this many samples.
SUPERBLOCK_SAMPLES = 1 << 24

_NEVER = np.iinfo(np.int64).min


#: A catalog part: column name → array (numbers, or object arrays of str), all one length.
Cols = dict[str, np.ndarray]


def write_catalog(data: Stream | Trace, settings: Detection | None, *,
                  output: str | os.PathLike[str], roles: Sequence[str] | None,
                  rate: float | None, chunk_samples: int | None, progress: bool,
                  inputs: list[dict[str, Any]] | None, part_rows: int,
                  options: dict[str, Any], frame: bool = True) -> pd.DataFrame | Written:
    """:func:`aeproc.detection.detector.detect_to_file` (module docstring); ``frame=False``:
    the :class:`Written` summary instead of the ``trace_id`` frame (no pandas for HDF5)."""
    from aeproc.detection._catalog_writer import CatalogWriter

    s, by_id = _prepare(data, settings, roles, rate, options)
    run = _Run(s, chunk_samples=chunk_samples, progress=progress)
    plans = {tid: run.plan(tid, trs) for tid, trs in by_id.items()}
    record_start_ns = min(tr.stats.starttime.ns for trs in by_id.values() for tr in trs)
    attrs = _attrs(s, roles, record_start_ns, rate, run, inputs)
    if s.event_window_s is not None:
        attrs = {**attrs, "event_window_s": float(s.event_window_s)}
    template = _template([p for ps in plans.values() for p in ps], s)
    tids = sorted(plans)
    code_of = {t: i for i, t in enumerate(tids)}
    streams = [_trace_rows(run, tid, ps, template) for tid, ps in plans.items()]
    events = _Events(s.event_window_s)
    codes: list[np.ndarray] = []
    n_rows, step = 0, max(int(part_rows), 1)
    with CatalogWriter(output, n_rows=None, attrs=attrs) as wr:
        for frames in _merged(streams):
            cat = _assemble(frames, template, record_start_ns, rate)
            n = _len(cat)
            cat["hit_id"] = np.arange(n_rows, n_rows + n, dtype=np.int64)
            cat["event_id"] = events.ids(cat["onset_ns"])
            for r0 in range(0, n, step):
                wr.write(_rows(cat, r0, r0 + step))
            n_rows += n
            codes.append(np.fromiter((code_of[t] for t in cat["trace_id"]), dtype=np.int64,
                                     count=n))
        if not n_rows:  # no hit: one empty part, the whole frame's columns
            wr.write(_assemble([], template, record_start_ns, rate))
    code = np.concatenate(codes) if codes else np.empty(0, dtype=np.int64)
    if not frame:
        return Written(n_hits=len(code),
                       trace_ids=tuple(tids[i] for i in np.unique(code).tolist()), attrs=attrs)
    import pandas as pd

    return _ids(pd.Categorical.from_codes(code, categories=tids), attrs)


@dataclass(frozen=True)
class Written:
    """What a streamed catalog holds, without its rows (:func:`write_catalog` with
    ``frame=False``, what ``aeproc detect`` reports).

    Attributes
    ----------
    n_hits : int
        The catalog's rows (also ``len()``).
    trace_ids : tuple of str
        The traces with at least one hit, sorted.
    attrs : dict
        The catalog's attrs.
    """

    n_hits: int
    trace_ids: tuple[str, ...]
    attrs: dict[str, Any]

    def __len__(self) -> int:
        return self.n_hits


def _len(part: Cols) -> int:
    return len(part["onset_ns"])


def _rows(part: Cols, a: int, b: int | None = None) -> Cols:
    """Rows ``a:b`` of a part (views)."""
    return {c: v[a:b] for c, v in part.items()}


def _template(every: list[_SegPlan], s: Detection) -> dict[str, np.dtype]:
    """The whole frame's columns and dtypes: the union of every segment's columns in the
    whole frame's order (traces, then segments; each column where it first appears), each
    with the common dtype of the segments' (a segment without the column has NaNs there,
    float64), as pandas' concatenation of the segments' zero-row frames gives them (module
    docstring)."""
    cols = [_empty_columns(p, s) for p in every]
    out: dict[str, np.dtype] = {}
    for c in (c for part in cols for c in part):
        if c not in out:
            out[c] = np.result_type(*(part[c].dtype if c in part else np.float64
                                      for part in cols))
    return out


def _empty_columns(p: _SegPlan, s: Detection) -> Cols:
    """A segment's catalog rows without a hit (its columns and dtypes)."""
    e = np.empty(0, dtype=np.int64)
    cols = {c: e if c == "tail_end_sample" else np.empty(0) for c in TAIL_COLUMNS}
    return p.hits(HitWindows.empty(), e, cols, aic_onset=s.picking.onset == "aic").columns()


def _empty(p: _SegPlan, s: Detection) -> pd.DataFrame:
    """:func:`_empty_columns` as the frame they stand for (what the template's rule is
    checked on: the dtypes of rows with hits)."""
    from aeproc.detection.catalog import _frame_of

    return _frame_of(_empty_columns(p, s))


def _conform(part: Cols, template: dict[str, np.dtype]) -> Cols:
    """``part`` with the template's columns, order and dtypes (NaN where it has none)."""
    n = _len(part)
    return {c: part[c].astype(dt, copy=False) if c in part else np.full(n, np.nan, dtype=dt)
            for c, dt in template.items()}


def _assemble(parts: list[Cols], template: dict[str, np.dtype], record_start_ns: int,
              rate: float | None) -> Cols:
    """:func:`aeproc.detection._run._assemble` of parts conformed to the template: the rows
    in ``(onset_ns, trace_id)`` order (stable), record times and displacements, the
    :data:`~aeproc.detection._run.LEAD` columns first (ids to be set by the caller)."""
    cat = {c: (np.concatenate([p[c] for p in parts]) if parts else np.empty(0, dtype=dt))
           for c, dt in template.items()}
    n = len(cat["onset_ns"])
    if n:
        _, tcode = np.unique(cat["trace_id"], return_inverse=True)
        order = np.lexsort((tcode.reshape(-1), cat["onset_ns"]))  # stable, onset first
        cat = {c: v[order] for c, v in cat.items()}
    cat["hit_id"] = np.arange(n, dtype=np.int64)
    cat["event_id"] = np.full(n, -1, dtype=np.int64)
    cat["onset_ns"] = cat["onset_ns"].astype(np.int64)
    cat["onset_s"] = (cat["onset_ns"] - record_start_ns) / 1e9
    cat["displacement_m"] = (cat["onset_s"] * rate if rate is not None
                             else np.full(n, np.nan))
    return {c: cat[c] for c in (*LEAD, *(c for c in cat if c not in LEAD))}


class _Events:
    """Event ids counted over rows in time order
    (:func:`aeproc.detection.catalog.group_events`' rule: an event opens at the first hit
    not yet in one and takes every hit within the window of it)."""

    def __init__(self, window_s: float | None) -> None:
        self.window_ns = None if window_s is None else round(float(window_s) * 1e9)
        self.first: int | None = None  # onset of the open event's first hit
        self.current = -1

    def ids(self, t: np.ndarray) -> np.ndarray:
        """The event id of each of the next rows (onsets ``t``, ns, non-decreasing)."""
        out = np.full(len(t), -1, dtype=np.int64)
        if self.window_ns is None:
            return out
        i = 0
        if self.first is not None:
            i = int(np.searchsorted(t, self.first + self.window_ns, side="right"))
            out[:i] = self.current
        while i < len(t):
            self.current += 1
            self.first = int(t[i])
            j = int(np.searchsorted(t, self.first + self.window_ns, side="right"))
            out[i:j] = self.current
            i = j
        return out


def _trace_rows(run: _Run, tid: str, plans: list[_SegPlan],
                template: dict[str, np.dtype]) -> Iterator[list[Cols]]:
    """One trace's catalog rows (before :func:`_assemble`, conformed to the template),
    segment after segment, a superblock at a time, in time order (the invariant of the
    module docstring, checked: its violation is an :class:`~aeproc.core.errors.AeprocError`
    naming the trace)."""
    last = _NEVER
    for p in plans:
        for frames in _segment_rows(run, p):
            frames = [_conform(f, template) for f in frames]
            for f in frames:
                t = f["onset_ns"]
                if len(t) and (t[0] < last or (np.diff(t) < 0).any()):
                    k = int(np.flatnonzero(np.diff(np.r_[last, t]) < 0)[0])
                    raise AeprocError(
                        f"trace {tid}: hit onsets out of time order in the streamed "
                        f"catalog (onset_ns {int(np.r_[last, t][k + 1])} after "
                        f"{int(np.r_[last, t][k])}); this is a bug in aeproc, please report "
                        "it (the in-memory detect() orders such rows)")
                last = int(t[-1]) if len(t) else last
            yield frames


def _merged(streams: list[Iterator[list[Cols]]]) -> Iterator[list[Cols]]:
    """The rows of every trace, in parts whose union is in catalog order once sorted by
    ``(onset_ns, trace_id)``: a row goes out when every unfinished trace has a row after it
    (the trace furthest behind is advanced first)."""
    k = len(streams)
    bufs: list[list[Cols]] = [[] for _ in range(k)]
    last: list[int | None] = [None] * k  # the last onset each trace gave
    done = [False] * k
    while not all(done):
        i = min((j for j in range(k) if not done[j]),
                key=lambda j: (last[j] is not None, last[j] or 0))
        try:
            frames = next(streams[i])
        except StopIteration:
            done[i] = True
        else:
            frames = [f for f in frames if _len(f)]
            bufs[i].extend(frames)
            if frames:
                last[i] = int(frames[-1]["onset_ns"][-1])
        active = [last[j] for j in range(k) if not done[j]]
        if any(v is None for v in active):
            continue
        cut = min(active, default=None)  # rows before this onset: no other row precedes them
        out = []
        for j in range(k):
            if not bufs[j]:
                continue
            df = bufs[j][0] if len(bufs[j]) == 1 else {
                c: np.concatenate([b[c] for b in bufs[j]]) for c in bufs[j][0]}
            m = _len(df)
            n = m if cut is None else int(np.searchsorted(df["onset_ns"], cut))
            if n:
                out.append(_rows(df, 0, n))
            bufs[j] = [_rows(df, n)] if n < m else []
        if out:
            yield out


def _superblocks(run: _Run, p: _SegPlan) -> Iterator[tuple[bool, HitWindows]]:
    """``(last, windows)``: the hits closed in each superblock of the segment, in order."""
    s, x, fs = run.s, p.seg.data, p.fs
    steps: Iterator[tuple[int, HitWindows]]
    if s.method == "threshold":
        steps = iter_threshold_hits(
            x, s.hits.with_options(threshold_V=p.tt.threshold_V), fs=fs,
            chunk_samples=run.chunk_samples, progress=run.progress, name=p.name,
            threshold_track=p.levels)
    else:
        steps = _stalta_steps(run, p)
    mark, got = 0, []
    cur = next(steps, None)
    while cur is not None:  # one step ahead: the last step is known as the last
        nxt = next(steps, None)
        hi, w = cur
        got.append(w)
        if nxt is None or hi - mark >= SUPERBLOCK_SAMPLES:
            yield nxt is None, HitWindows.concat(got)
            mark, got = hi, []
        cur = nxt


def _stalta_steps(run: _Run, p: _SegPlan) -> Iterator[tuple[int, HitWindows]]:
    """The STA/LTA triggers closed in each block (``detector._windows``, block by block)."""
    from aeproc.detection.stalta import kernel_blocks, kernel_spec

    s, x, fs = run.s, p.seg.data, p.fs
    spec = kernel_spec(s, fs=fs)
    n_pre = seconds_to_samples("pretrigger_s", s.hits.pretrigger_s, fs)
    n = len(x)
    for lo, _, picks in kernel_blocks(x, spec, chunk_samples=run.chunk_samples,
                                      progress=run.progress, name=p.name, store=False):
        on = picks[:, 0].copy()
        off = np.minimum(picks[:, 1], n - 1)
        w = HitWindows(start=np.maximum(on - n_pre, 0), trigger=on, peak=find_peaks(x, on, off),
                       end=off)
        yield (n if lo >= n else min(n, lo + _block_len(run, n))), w


def _block_len(run: _Run, n: int) -> int:
    return n if run.chunk_samples is None else int(run.chunk_samples)


def _take(w: HitWindows, a: int, b: int | None = None) -> HitWindows:
    """Hits ``a:b`` of ``w``."""
    sl = slice(a, b)
    return HitWindows(start=w.start[sl], trigger=w.trigger[sl], peak=w.peak[sl], end=w.end[sl])


def _segment_rows(run: _Run, p: _SegPlan) -> Iterator[list[Cols]]:
    """One segment's catalog rows, a superblock at a time (module docstring)."""
    st = _SegState(run, p)
    for last, w in _superblocks(run, p):
        st.add(w)
        st.tails(last)
        yield st.features(last)
    st.finish()


class _SegState:
    """What one segment carries from superblock to superblock: the hits waiting for their
    tails (pre-merge windows and onsets), the final hits waiting for their feature batch,
    and the context of the next hits (previous hits' windows, the batches' running end)."""

    def __init__(self, run: _Run, p: _SegPlan) -> None:
        s = run.s
        self.s, self.p, self.x = s, p, p.seg.data
        self.aic_kw = _aic_kw(s, p.fs)
        self.n_pdt = seconds_to_samples("pdt_s", s.hits.pdt_s, p.fs, minimum=1)
        self.merge = _merge(s)
        self.pend, self.pend_aic = HitWindows.empty(), np.empty(0, dtype=np.int64)
        self.prev_pre: HitWindows | None = None  # the last pre-merge hit seen
        self.prev_end = -1  # the last crossing of the hit before self.pend
        self.prev_post: HitWindows | None = None  # the last final hit
        self.ready: list[tuple[HitWindows, np.ndarray, dict[str, np.ndarray]]] = []
        self.n_hits = self.n_capped = self.covered = self.joined = 0

    def add(self, w: HitWindows) -> None:
        """New hits: their AIC onsets (after the previous hit), then to the tails' queue."""
        if not len(w):
            return
        ctx = self.prev_pre is not None
        ww = HitWindows.concat([self.prev_pre, w]) if ctx else w
        aic = aic_onsets(self.x, ww, **self.aic_kw, name=self.p.name)[int(ctx):]
        self.prev_pre = _take(w, len(w) - 1)
        self.pend = HitWindows.concat([self.pend, w])
        self.pend_aic = np.r_[self.pend_aic, aic]

    def tails(self, last: bool) -> None:
        """Tails of the waiting hits; all groups but the last (all, at the end) are final."""
        w, aic, p = self.pend, self.pend_aic, self.p
        if not len(w):
            return
        t = tail_energies(self.x, w, fs=p.fs, sigma=p.sigma(w.trigger), onset=aic,
                          merge=self.merge, n_pdt=self.n_pdt, name=p.name,
                          prev_end=self.prev_end)
        n_final = len(t.kept) if last else len(t.kept) - 1
        used = len(w) if last else int(t.kept[-1])  # the waiting hits consumed
        if n_final:
            kept = t.kept[:n_final]
            wf = _take(t.windows, 0, n_final)
            cols = {c: v[:n_final] for c, v in t.columns.items()}
            af = self._repick(wf, aic, w, kept)
            self.ready.append((wf, af, cols))
            self.prev_post = _take(wf, n_final - 1)
            self.joined += used - n_final
            c, v = _window_counts(wf, self.s, fs=p.fs)
            self.n_hits, self.n_capped, self.covered = (
                self.n_hits + n_final, self.n_capped + c, self.covered + v)
        if used:
            self.prev_end = int(w.end[used - 1])
            self.pend, self.pend_aic = _take(w, used), aic[used:]

    def _repick(self, wf: HitWindows, aic: np.ndarray, before: HitWindows,
                kept: np.ndarray) -> np.ndarray:
        """``detector._repick`` with the previous final hit as the first one's predecessor."""
        if self.prev_post is None:
            return _repick(self.x, wf, aic, before, kept, self.aic_kw, self.p.name)
        # the predecessor as row 0, unchanged (it is final): only rows ≥ 1 are picked again
        w1 = HitWindows.concat([self.prev_post, wf])
        b1 = HitWindows.concat([self.prev_post, before])
        aic1 = np.r_[np.int64(0), aic]
        kept1 = np.r_[np.int64(0), kept + 1]
        return _repick(self.x, w1, aic1, b1, kept1, self.aic_kw, self.p.name)[1:]

    def features(self, last: bool) -> list[Cols]:
        """The rows of the final hits waiting (``last`` is kept for the caller's symmetry:
        every final hit is measured now, in the features' own bounded batches, since a hit's
        features do not depend on the batch it is measured in)."""
        if not self.ready:
            return []
        w = HitWindows.concat([r[0] for r in self.ready])
        aic = np.concatenate([r[1] for r in self.ready])
        cols = {c: np.concatenate([r[2][c] for r in self.ready]) for c in self.ready[0][2]}
        self.ready = []
        aic_onset = self.s.picking.onset == "aic"
        return [self.p.hits(w, aic, cols, aic_onset=aic_onset).columns()]

    def finish(self) -> None:
        """The segment's log line and warnings (as the whole segment's)."""
        p = self.p
        if self.joined:
            log.info("%s: %d decaying tail(s) joined to their hits (end_rule='envelope')",
                     p.name, self.joined)
        _warn_counts(self.n_hits, self.n_capped, self.covered, self.s, fs=p.fs,
                     n=len(self.x), name=p.name, transient=p.transient)


