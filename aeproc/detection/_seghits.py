"""One segment's hits before and after their features: :class:`_SegPlan` (what the hits
of a gap-free segment need that is not per hit) and :class:`_SegHits` (windows, onsets and
tail columns, measured into catalog rows all at once or a run at a time), with the AIC
re-pick after tails joined their hits.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core.timing import onset_ns_from
from aeproc.detection.aic import aic_onsets
from aeproc.detection.features import hit_feature_columns
from aeproc.detection.hits import HitWindows, seconds_to_samples
from aeproc.detection.noise import TraceThreshold
from aeproc.settings.detection import Detection

if TYPE_CHECKING:
    import pandas as pd
    from obspy import Trace


def _aic_kw(s: Detection, fs: float) -> dict[str, Any]:
    """The AIC picker's window options in samples."""
    pick = s.picking
    return {"pretrigger_samples": seconds_to_samples("aic_pretrigger_s", pick.aic_pretrigger_s,
                                                     fs),
            "post_samples": seconds_to_samples("aic_post_s", pick.aic_post_s, fs)}


def _merge(s: Detection) -> bool:
    """Whether tails join their hits (the envelope end rule of the threshold detector)."""
    return s.method == "threshold" and s.hits.end_rule == "envelope"


class _SegPlan:
    """One gap-free segment before its hits: samples, threshold, noise track, features."""

    def __init__(self, *, seg: Trace, fs: float, tt: TraceThreshold, gain_dB: float,
                 name: str, features: Any,
                 track: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None, offset: int,
                 tid: str, role: str) -> None:
        self.seg, self.fs, self.tt, self.gain_dB, self.name = seg, fs, tt, gain_dB, name
        self.features, self.track, self.offset, self.tid, self.role = (
            features, track, offset, tid, role)
        # a hardware's hit-triggered waveform (Vallen tradb, MISTRAS .DTA) is one hit by design
        self.transient = "vallen" in seg.stats or "mistras" in seg.stats

    @property
    def levels(self) -> tuple[np.ndarray, np.ndarray] | None:
        """A noise track's thresholds (edges, volts), or None for one threshold."""
        t = self.track
        return None if t is None or t[2] is None else (t[0], t[2])

    def sigma(self, trigger: np.ndarray) -> Any:
        """The noise sigma of hits triggering at ``trigger`` (the track's window's)."""
        t = self.track
        return self.tt.sigma_V if t is None else t[1][_window_of(t[0], trigger)]

    def hits(self, w: HitWindows, aic: np.ndarray, tails: dict[str, np.ndarray], *,
             aic_onset: bool) -> _SegHits:
        """Hits of this segment (all, or a run of them) ready for their features."""
        out = _SegHits(seg=self.seg, fs=self.fs, threshold_V=self.tt.threshold_V,
                       gain_dB=self.gain_dB, name=self.name, w=w, aic=aic, tails=tails,
                       levels=self.levels, features=self.features, aic_onset=aic_onset)
        out.offset, out.tid, out.role = self.offset, self.tid, self.role
        return out


_SAMPLE_COLUMNS = ("start_sample", "onset_sample", "trigger_sample", "peak_sample",
                   "end_sample", "aic_onset_sample", "tail_end_sample")


class _SegHits:
    """One gap-free segment's hits before their features: windows and per-hit arrays.

    :meth:`frame` measures the features of all hits, or of some (``rows``, ascending), so a
    catalog can be built and written a part at a time; a hit's row does not depend on the
    others measured with it.
    """

    def __init__(self, *, seg: Trace, fs: float, threshold_V: float | None, gain_dB: float,
                 name: str, w: HitWindows, aic: np.ndarray, tails: dict[str, np.ndarray],
                 levels: tuple[np.ndarray, np.ndarray] | None, features: Any,
                 aic_onset: bool) -> None:
        self.seg, self.fs, self.threshold_V, self.gain_dB, self.name = (
            seg, fs, threshold_V, gain_dB, name)
        self.w, self.aic, self.tails, self.levels, self.features = w, aic, tails, levels, features
        self.aic_onset = aic_onset
        self.offset, self.tid, self.role = 0, "", ""

    def __len__(self) -> int:
        return len(self.w)

    def onset_ns(self) -> np.ndarray:
        """Each hit's onset in integer ns (what :meth:`frame` puts in ``onset_ns``)."""
        onset = self.aic if self.aic_onset else self.w.trigger
        return np.asarray(onset_ns_from(self.seg.stats.starttime.ns, onset, fs=self.fs),
                          dtype=np.int64).reshape(-1)

    def frame(self, rows: np.ndarray | None = None) -> pd.DataFrame:
        """The catalog rows (before :func:`_assemble`) of all hits or of ``rows``."""
        from aeproc.detection.catalog import _frame_of

        return _frame_of(self.columns(rows))

    def columns(self, rows: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """:meth:`frame` as column arrays (``trace_id`` and ``role``: object arrays of str)."""
        def take(v: np.ndarray) -> np.ndarray:
            return v if rows is None else v[rows]

        w = self.w if rows is None else HitWindows(
            start=self.w.start[rows], trigger=self.w.trigger[rows], peak=self.w.peak[rows],
            end=self.w.end[rows])
        x, kw = self.seg.data, {"fs": self.fs, "gain_dB": self.gain_dB,
                                "features": self.features, "name": self.name}
        if self.levels is None:
            f = hit_feature_columns(x, w, threshold_V=self.threshold_V, **kw)
        else:  # counts at each hit's own window's threshold
            f = _features_by_window(x, w, self.levels[0], self.levels[1], **kw)
        f["aic_onset_sample"] = take(self.aic)
        for c, v in self.tails.items():
            f[c] = take(v)
        if self.aic_onset:
            f["onset_sample"] = take(self.aic)
        f["onset_ns"] = np.asarray(onset_ns_from(self.seg.stats.starttime.ns, f["onset_sample"],
                                                 fs=self.fs), dtype=np.int64).reshape(-1)
        for c in _SAMPLE_COLUMNS:
            f[c] = f[c] + self.offset
        n = len(w)
        return {"trace_id": np.full(n, self.tid, dtype=object),
                "role": np.full(n, self.role, dtype=object), **f}


def _window_of(edges: np.ndarray, i: np.ndarray) -> np.ndarray:
    """Index of the window ``edges[k] ≤ i < edges[k + 1]`` of each sample ``i``."""
    return np.clip(np.searchsorted(edges, i, side="right") - 1, 0, len(edges) - 2)


def _features_by_window(x: Any, w: HitWindows, edges: np.ndarray, levels: np.ndarray, *,
                        fs: float, gain_dB: float, features: Any, name: str
                        ) -> dict[str, np.ndarray]:
    """:func:`~aeproc.detection.features.hit_feature_columns` with each hit's counts at its
    own window's threshold."""
    win = _window_of(edges, w.trigger)
    parts = []
    for k in np.unique(win).tolist() or [0]:
        rows = np.flatnonzero(win == k)
        sub = HitWindows(start=w.start[rows], trigger=w.trigger[rows], peak=w.peak[rows],
                         end=w.end[rows])
        parts.append(hit_feature_columns(x, sub, fs=fs, threshold_V=float(levels[k]),
                                         gain_dB=gain_dB, features=features, name=name))
    # windows in time order: hits stay in order
    return {c: np.concatenate([q[c] for q in parts]) for c in parts[0]}


def _repick(x: Any, w: HitWindows, aic: np.ndarray, before: HitWindows, kept: np.ndarray,
            aic_kw: dict[str, Any], name: str) -> np.ndarray:
    """AIC onsets of the windows after tails joined their hits: only joined hits change.

    A pick depends on the hit's own window and on the previous hit's end; the hit after a
    joined group keeps its previous end (the group now ends where its last tail did), so
    only the hits that took a tail are picked again, each after its predecessor.
    """
    out = aic[kept]
    changed = np.flatnonzero((w.end != before.end[kept]) | (w.peak != before.peak[kept]))
    if not len(changed):
        return out
    rows = np.unique(np.r_[changed, changed[changed > 0] - 1])
    sub = HitWindows(start=w.start[rows], trigger=w.trigger[rows], peak=w.peak[rows],
                     end=w.end[rows])
    picks = aic_onsets(x, sub, **aic_kw, name=name)
    at = np.searchsorted(rows, changed)
    out[changed] = picks[at]
    return out
