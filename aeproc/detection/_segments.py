"""A trace's gap-free segments: masked traces split at their gaps, overlaps used once.

Several traces of one id (files of one channel, records written twice) become segments in
time order; where two overlap with equal samples the later keeps only what is new, and
where they differ the error names both spans. Detection restarts after each gap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError
from aeproc.core.timing import ns_to_samples, onset_ns_from

if TYPE_CHECKING:
    from obspy import Trace

log = get_logger(__name__)


def _segments(traces: list[Trace], tid: str) -> list[Trace]:
    """Split masked traces at their gaps; return unmasked segments in time order."""
    from obspy import Trace as _Trace
    from obspy import UTCDateTime

    segs: list[Trace] = []
    for tr in traces:
        if not isinstance(tr.data, np.ma.MaskedArray):
            segs.append(tr)
            continue
        # contiguous unmasked runs, as views (Trace.split() would touch the input's stats)
        good = ~np.ma.getmaskarray(tr.data)
        edges = np.flatnonzero(np.diff(np.concatenate(([False], good, [False])).astype(np.int8)))
        fs, t0 = tr.stats.sampling_rate, tr.stats.starttime.ns
        for a, b in zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True):
            header = tr.stats.copy()
            header.npts = b - a  # Trace() keeps a header's npts: give the segment's own
            header.starttime = UTCDateTime(ns=int(onset_ns_from(t0, a, fs=fs)))
            segs.append(_Trace(data=tr.data.data[a:b], header=header))
    rates = {float(s.stats.sampling_rate) for s in segs}
    if len(rates) > 1:
        raise AeprocError(
            f"trace {tid}: segments have different sampling rates {sorted(rates)} Hz; "
            "resample them to one rate first"
        )
    segs.sort(key=lambda s: s.stats.starttime.ns)
    return _without_overlaps(segs, tid)


def _without_overlaps(segs: list[Trace], tid: str) -> list[Trace]:
    """Merge segments of one id that overlap with equal samples; refuse differing ones.

    The same file given twice, or a record written twice, must not count every hit
    twice: where two segments cover the same samples and those samples agree, the later
    one keeps only what is new; where they disagree the data are inconsistent and the
    error names both spans.
    """
    from obspy import Trace as _Trace

    out: list[Trace] = []
    for seg in segs:
        if not out:
            out.append(seg)
            continue
        prev = out[-1]
        fs = float(prev.stats.sampling_rate)
        n_prev, n_seg = len(prev.data), len(seg.data)
        end_ns = onset_ns_from(prev.stats.starttime.ns, n_prev, fs=fs)  # one past the end
        lag = ns_to_samples(seg.stats.starttime.ns - prev.stats.starttime.ns, fs)
        n_over = n_prev - lag
        if seg.stats.starttime.ns >= end_ns or n_over <= 0:
            out.append(seg)
            continue
        n_over = min(n_over, n_seg)
        if not np.array_equal(np.asarray(prev.data[lag:lag + n_over]),
                              np.asarray(seg.data[:n_over])):
            raise AeprocError(
                f"trace {tid}: two segments overlap with different samples "
                f"({prev.stats.starttime}–{prev.stats.endtime} and {seg.stats.starttime}–"
                f"{seg.stats.endtime}); give each recording once, or remove the overlap")
        if n_over == n_seg:
            log.info("%s: a segment repeats samples already read; used once", tid)
            continue
        # the new part continues the previous segment sample for sample: one segment
        log.info("%s: %d overlapping samples that agree are used once", tid, n_over)
        header = prev.stats.copy()
        header.npts = n_prev + n_seg - n_over
        out[-1] = _Trace(data=np.concatenate([np.asarray(prev.data),
                                              np.asarray(seg.data[n_over:])]), header=header)
    return out
