"""Hit detection on Streams: constant threshold (AE hit definition) or STA/LTA.

Two layers, as in ObsPy:

- arrays (count in samples, take ``fs``): :func:`threshold_hits` and
  :class:`HitWindows` (:mod:`aeproc.detection.hits`), :func:`characteristic` and
  :func:`onsets` (:mod:`aeproc.detection.stalta`), :func:`aeproc.detection.features.hit_features`;
- Streams: :func:`detect` converts seconds to samples, splits traces at gaps,
  keeps exact times and builds the catalog (:mod:`aeproc.detection.catalog`);
  :func:`detect_files` reads files or an experiment, detects and saves.

Onsets: ``onset="threshold"`` (default) reports the trigger — the first threshold
crossing (or STA/LTA on), as acquisition hardware does; ``onset="aic"`` refines it
with the Akaike Information Criterion picker on the waveform (:mod:`aeproc.detection.aic`),
the sample where the wave leaves the noise. Either way ``trigger_sample`` keeps the
trigger and the features are measured on the hardware's hit window (trigger to last
crossing), so only the arrival time (``onset_sample``, ``onset_ns``, ``onset_s``,
``displacement_m``) depends on the choice.

Times are exact: ``onset_ns = starttime.ns + round(onset_sample · 10⁹ / fs)``
computed in integer arithmetic by :mod:`aeproc.core.timing` (never through float
seconds), so a hit keeps its sample at MHz rates and over days of recording.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from aeproc.core._util import get_logger, sha256_file
from aeproc.core._version import __version__
from aeproc.core.errors import AeprocError
from aeproc.core.outputs import check_output
from aeproc.core.timing import ns_to_samples, onset_ns_from
from aeproc.detection.aic import aic_onsets
from aeproc.detection.blocks import DEFAULT_CHUNK_SAMPLES
from aeproc.detection.buffers import check_buffers
from aeproc.detection.catalog import empty_catalog, group_events
from aeproc.detection.features import band_column, feature_batches, hit_features
from aeproc.detection.hits import (
    HitWindows,
    check_fs,
    find_peaks,
    seconds_to_samples,
    threshold_from_dBAE,
    threshold_hits,
)
from aeproc.detection.noise import (
    TRACK_MAX_BLOCKS,
    TraceThreshold,
    noise_track,
    trace_threshold,
)
from aeproc.detection.stalta import characteristic, onsets
from aeproc.detection.tails import tail_energies
from aeproc.settings.detection import DEFAULT_THRESHOLD_SIGMA, Detection

if TYPE_CHECKING:
    from obspy import Stream, Trace

__all__ = [
    "HitWindows",
    "characteristic",
    "detect",
    "detect_files",
    "detect_to_file",
    "onsets",
    "threshold_from_dBAE",
    "threshold_hits",
]

log = get_logger(__name__)

#: Warn when the hits of a segment cover more than this fraction of its samples.
HIT_COVERAGE_WARN = 0.5


def _aeproc_meta(tr: Trace) -> dict[str, Any]:
    meta = tr.stats.get("aeproc", None)
    return dict(meta) if meta is not None else {}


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


def detect(
    data: Stream | Trace,
    settings: Detection | None = None,
    *,
    roles: Sequence[str] | None = ("hf",),
    displacement_rate_m_per_s: float | None = None,
    chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
    progress: bool = False,
    inputs: list[dict[str, Any]] | None = None,
    **options: Any,
) -> pd.DataFrame:
    """Detect hits on every (AE) trace of a Stream and measure them: the catalog.

    Parameters
    ----------
    data : obspy.Stream or obspy.Trace
        Samples in volts. Traces carrying ``stats.aeproc.role`` are used if the
        role is in ``roles``; traces without a role are always used. Masked
        traces and several traces of one id are split at their gaps: detection
        restarts after each gap (no hit spans a gap) and the gaps are logged.
    settings : aeproc.settings.Detection, optional
        Method, hit definition, STA/LTA, onset picking, features and event grouping
        (:mod:`aeproc.settings.detection`; default ``Detection()``). The threshold
        method needs a threshold: ``threshold_V`` (volts as recorded),
        ``threshold_dBAE`` (at the sensor, with each trace's ``stats.aeproc.gain_dB``)
        or ``threshold_sigma`` (burst-free noise sigmas of each trace,
        :func:`aeproc.detection.noise.burst_free_sigma`; none given: 6). With
        ``noise_window_s`` a sigma-based threshold follows the noise window by window
        (piecewise constant; ``df.attrs["traces"][id]["noise_track"]``). For STA/LTA a
        threshold is optional (it sets the level of the counts).
    roles : sequence of str or None
        Roles to process (``None``: all traces).
    displacement_rate_m_per_s : float or None
        Shear rate for ``displacement_m`` (NaN when ``None``).
    chunk_samples : int or None
        Block length for long records (results do not depend on it; ``None``: one block).
    progress : bool
        tqdm progress bars.
    inputs : list of dict or None
        Input files (``{"path", "sha256"}``) recorded in ``df.attrs``.
    **options
        Flat settings over ``settings`` (``threshold_V=6e-3, hdt_s=2e-4, onset="aic"``;
        every name in ``Detection.option_names()``).

    Onsets: ``onset="threshold"`` (default) reports the trigger, the hardware's hit
    time, so that catalogs compare with Vallen/MISTRAS ones; ``onset="aic"`` the AIC
    pick, closer to the physical arrival (see :mod:`aeproc.detection.aic` and
    ``docs/features.md``). ``trigger_sample`` always holds the trigger; the features do
    not depend on the choice.

    Returns
    -------
    pandas.DataFrame
        The catalog (columns in :data:`aeproc.detection.catalog.COLUMNS`), one row per hit
        in time order; ``df.attrs`` holds the settings (``"detection_settings"``: the
        TOML tables of the :class:`~aeproc.settings.Detection`; ``"detector"``: the
        same as flat options), inputs and version, and ``df.attrs["onset_method"]``
        says what ``onset_sample`` is.

    Examples
    --------
    >>> from obspy import Trace, UTCDateTime
    >>> x = np.zeros(5000, dtype=np.float32); x[1000:1100] = np.sin(np.arange(100))
    >>> tr = Trace(x, header={"sampling_rate": 1e6, "starttime": UTCDateTime(2024, 1, 1)})
    >>> cat = detect(tr, threshold_V=0.5, hdt_s=50e-6)
    >>> cat[["onset_sample", "onset_ns", "counts"]].values.tolist()
    [[1001, 1704067200001001000, 16]]

    The AIC picker finds where a slowly rising wave leaves the noise (here at 1000,
    where its first sample is 0 and its second a noise's size), before the trigger:

    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(0, 0.01, 5000).astype(np.float32)
    >>> t = np.arange(400); x[1000:1400] += np.sin(0.3 * t) * (1 - np.exp(-t / 20)) * 0.9**(t / 10)
    >>> tr = Trace(x, header={"sampling_rate": 1e6, "starttime": UTCDateTime(2024, 1, 1)})
    >>> cat = detect(tr, threshold_V=0.2, hdt_s=50e-6, onset="aic")
    >>> cat[["onset_sample", "trigger_sample"]].values.tolist(), cat.attrs["onset_method"]
    ([[1002, 1005]], 'aic')
    """
    s, by_id = _prepare(data, settings, roles, displacement_rate_m_per_s, options)
    run = _Run(s, chunk_samples=chunk_samples, progress=progress)
    parts = [p for tid, trs in by_id.items() for p in run.trace(tid, trs)]
    frames = [p.frame() for p in parts]
    record_start_ns = min(tr.stats.starttime.ns for trs in by_id.values() for tr in trs)
    cat = _assemble(frames, s, record_start_ns, displacement_rate_m_per_s)
    cat.attrs = _attrs(s, roles, record_start_ns, displacement_rate_m_per_s, run, inputs)
    if s.event_window_s is not None:
        cat = group_events(cat, window_s=s.event_window_s)
    return cat


def _prepare(data: Stream | Trace, settings: Detection | None, roles: Sequence[str] | None,
             rate: float | None, options: dict[str, Any]
             ) -> tuple[Detection, dict[str, list[Trace]]]:
    """Checked settings and the traces by id; the buffers the settings size are checked
    against the memory budget here, before any sample is read."""
    s = (Detection() if settings is None else settings).with_options(**options)
    if not isinstance(s, Detection):
        raise AeprocError(f"settings must be an aeproc.settings.Detection, got "
                          f"{type(settings).__name__}")
    if rate is not None and not np.isfinite(rate):
        raise AeprocError(f"displacement_rate_m_per_s must be finite, got {rate!r}")
    by_id = _select(data, roles)
    for trs in by_id.values():
        check_buffers(s, fs=check_fs(trs[0].stats.sampling_rate))
    return s, by_id


def _attrs(s: Detection, roles: Sequence[str] | None, record_start_ns: int, rate: float | None,
           run: _Run, inputs: list[dict[str, Any]] | None) -> dict[str, Any]:
    """The catalog's ``attrs`` (before event grouping)."""
    return {
        "aeproc_version": __version__,
        "detector": {**s.options(), "roles": list(roles) if roles is not None else None},
        "detection_settings": s.to_dict(),
        "onset_method": s.picking.onset,
        "record_start_ns": int(record_start_ns),
        "displacement_rate_m_per_s": rate,
        "traces": run.trace_info,
        "inputs": list(inputs or []),
    }


def _select(data: Stream | Trace, roles: Sequence[str] | None) -> dict[str, list[Trace]]:
    """The traces to process, by id (a role not in ``roles`` is left out)."""
    from obspy import Stream, Trace

    if isinstance(data, Trace):
        data = Stream([data])
    if not isinstance(data, Stream):
        raise AeprocError(f"data must be an obspy Stream or Trace, got {type(data).__name__}")
    by_id: dict[str, list[Trace]] = {}
    for tr in data:
        role = _aeproc_meta(tr).get("role")
        if roles is not None and role is not None and role not in roles:
            continue
        by_id.setdefault(tr.id, []).append(tr)
    if not by_id:
        raise AeprocError(
            f"no trace to process: roles={list(roles) if roles else roles} matched none of "
            f"{[tr.id for tr in data]}"
        )
    return by_id


class _Run:
    """Detection of one Stream: per trace, per gap-free segment; collects the trace info."""

    def __init__(self, s: Detection, *, chunk_samples: int | None, progress: bool) -> None:
        self.s, self.chunk_samples, self.progress = s, chunk_samples, progress
        self.trace_info: dict[str, Any] = {}
        self.tracks: list[dict[str, list[Any]]] = []  # the noise track of each segment

    def trace(self, tid: str, trs: list[Trace]) -> list[_SegHits]:
        segs = _segments(trs, tid)
        meta = _aeproc_meta(segs[0])
        fs = check_fs(segs[0].stats.sampling_rate)
        gain_dB = float(meta.get("gain_dB", 0.0) or 0.0)
        tt = trace_threshold(self.s.hits, segs, gain_dB=gain_dB, name=f"trace {tid}",
                             automatic=self.s.method == "threshold")
        thr = tt.threshold_V
        if len(segs) > 1:
            log.warning(
                "%s: %d gap(s) in the record; detection restarts after each gap, no hit spans one",
                tid,
                len(segs) - 1,
            )
        t0_ns = segs[0].stats.starttime.ns
        self.trace_info[tid] = {"sampling_rate_Hz": fs, "starttime_ns": t0_ns,
                                "gain_dB": gain_dB, "threshold_V": thr,
                                "noise_sigma_V": tt.sigma_V,
                                "threshold_source": tt.source, "n_segments": len(segs)}
        parts = []
        self.tracks = []
        role = str(meta.get("role", "") or "")
        for seg in segs:
            where = f" (segment at {seg.stats.starttime})" if len(segs) > 1 else ""
            p = self.segment(seg, fs=fs, tt=tt, gain_dB=gain_dB, name=f"trace {tid}{where}")
            # the segment's first sample on the trace's grid (exact integer arithmetic)
            p.offset = ns_to_samples(seg.stats.starttime.ns - t0_ns, fs)
            p.tid, p.role = tid, role
            parts.append(p)
        if self.tracks:
            self.trace_info[tid]["noise_track"] = self.tracks
        return parts

    def segment(self, seg: Trace, *, fs: float, tt: TraceThreshold, gain_dB: float,
                name: str) -> _SegHits:
        """A segment's hits, onsets and tail columns (arrays); features come later."""
        s = self.s
        thr = tt.threshold_V
        track = self.noise_track(seg, fs=fs, tt=tt, name=name)
        w = _windows(seg.data, fs=fs, s=s, threshold_V=thr, chunk_samples=self.chunk_samples,
                     progress=self.progress, name=name,
                     threshold_track=None if track is None or track[2] is None
                     else (track[0], track[2]))
        sigma = tt.sigma_V if track is None else track[1][_window_of(track[0], w.trigger)]
        pick = s.picking
        aic_kw = {"pretrigger_samples": seconds_to_samples("aic_pretrigger_s",
                                                           pick.aic_pretrigger_s, fs),
                  "post_samples": seconds_to_samples("aic_post_s", pick.aic_post_s, fs)}
        aic = aic_onsets(seg.data, w, **aic_kw, name=name)
        merge = s.method == "threshold" and s.hits.end_rule == "envelope"
        tails = tail_energies(seg.data, w, fs=fs, sigma=sigma, onset=aic, merge=merge,
                              n_pdt=seconds_to_samples("pdt_s", s.hits.pdt_s, fs, minimum=1),
                              name=name)
        if len(tails.windows) != len(w):
            log.info("%s: %d decaying tail(s) joined to their hits (end_rule='envelope')", name,
                     len(w) - len(tails.windows))
            aic = _repick(seg.data, tails.windows, aic, w, tails.kept, aic_kw, name)
            w = tails.windows
        # a hardware's hit-triggered waveform (Vallen tradb, MISTRAS .DTA) is one hit by design
        transient = "vallen" in seg.stats or "mistras" in seg.stats
        _warn_windows(w, s, fs=fs, n=len(seg.data), name=name, transient=transient)
        feat, band = s.features, _aeproc_meta(seg).get("band_Hz")  # the channel's sensor band
        if feat.sensor_band_kHz is None and band is not None:
            feat = feat.with_options(sensor_band_kHz=(band[0] / 1e3, band[1] / 1e3))
        levels = None if track is None or track[2] is None else (track[0], track[2])
        return _SegHits(seg=seg, fs=fs, threshold_V=thr, gain_dB=gain_dB, name=name, w=w,
                        aic=aic, tails=tails.columns, levels=levels, features=feat,
                        aic_onset=pick.onset == "aic")

    def noise_track(self, seg: Trace, *, fs: float, tt: TraceThreshold,
                    name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
        """``noise_window_s``: window edges, each window's sigma and (for a sigma-based
        threshold of the threshold detector) its threshold; None without a window."""
        h = self.s.hits
        if h.noise_window_s is None:
            return None
        n_win = seconds_to_samples("noise_window_s", h.noise_window_s, fs, minimum=1)
        edges, sig = noise_track(seg.data, window_samples=n_win, max_blocks=TRACK_MAX_BLOCKS,
                                 name=name)
        levels = None
        if self.s.method == "threshold" and tt.source in ("threshold_sigma", "default"):
            if not (sig > 0).all():
                raise AeprocError(f"{name}: a noise window is constant (noise sigma 0); give "
                                  "threshold_V, or a longer noise_window_s")
            k = h.threshold_sigma if h.threshold_sigma is not None else DEFAULT_THRESHOLD_SIGMA
            levels = float(k) * sig
            log.info("%s: threshold follows the noise in %d window(s) of %g s: %.4g–%.4g V",
                     name, len(sig), h.noise_window_s, levels.min(), levels.max())
        self.tracks.append({"edges": edges.tolist(), "sigma_V": sig.tolist(),
                            "threshold_V": None if levels is None else levels.tolist()})
        return edges, sig, levels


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

    def frame(self, rows: np.ndarray | None = None, *, one_batch: bool = False) -> pd.DataFrame:
        """The catalog rows (before :func:`_assemble`) of all hits or of ``rows``
        (``one_batch``: measured as one feature batch, :func:`feature_batches`)."""
        def take(v: np.ndarray) -> np.ndarray:
            return v if rows is None else v[rows]

        w = self.w if rows is None else HitWindows(
            start=self.w.start[rows], trigger=self.w.trigger[rows], peak=self.w.peak[rows],
            end=self.w.end[rows])
        x, kw = self.seg.data, {"fs": self.fs, "gain_dB": self.gain_dB,
                                "features": self.features, "name": self.name}
        if one_batch:
            kw["batch_samples"] = len(x) + 1
        if self.levels is None:
            f = hit_features(x, w, threshold_V=self.threshold_V, **kw)
        else:  # counts at each hit's own window's threshold
            f = _features_by_window(x, w, self.levels[0], self.levels[1], **kw)
        f["aic_onset_sample"] = take(self.aic)
        for c, v in self.tails.items():
            f[c] = take(v)
        if self.aic_onset:
            f["onset_sample"] = take(self.aic)
        f["onset_ns"] = onset_ns_from(self.seg.stats.starttime.ns, f["onset_sample"].to_numpy(),
                                      fs=self.fs)
        for c in _SAMPLE_COLUMNS:
            f[c] = f[c] + self.offset
        f.insert(0, "trace_id", self.tid)
        f.insert(1, "role", self.role)
        return f

    def batches(self) -> list[tuple[int, int]]:
        """The feature batches of the whole segment (:func:`feature_batches`)."""
        return feature_batches(self.w, n_x=len(self.seg.data), features=self.features)


class _Cursor:
    """The rows of one segment, measured a whole feature batch at a time and handed out in
    order: the rows are those of the whole frame, bit for bit."""

    def __init__(self, part: _SegHits) -> None:
        self.part, self.todo = part, part.batches()
        self.done = 0  # rows handed out
        self.buf: pd.DataFrame | None = None  # measured rows done… not yet handed out
        self.measured = 0

    def take(self, upto: int) -> pd.DataFrame:
        """Rows ``done:upto`` (measuring the batches they need)."""
        frames = [] if self.buf is None else [self.buf]
        while self.measured < upto:
            k0, k1 = self.todo.pop(0)
            frames.append(self.part.frame(np.arange(k0, k1), one_batch=True))
            self.measured = k1
        if not frames:  # nothing measured yet, nothing needed
            return self.part.frame(np.empty(0, dtype=np.int64))
        buf = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
        n = upto - self.done
        out, self.buf = buf.iloc[:n].reset_index(drop=True), buf.iloc[n:].reset_index(drop=True)
        self.done = upto
        return out


def _window_of(edges: np.ndarray, i: np.ndarray) -> np.ndarray:
    """Index of the window ``edges[k] ≤ i < edges[k + 1]`` of each sample ``i``."""
    return np.clip(np.searchsorted(edges, i, side="right") - 1, 0, len(edges) - 2)


def _features_by_window(x: Any, w: HitWindows, edges: np.ndarray, levels: np.ndarray, *,
                        fs: float, gain_dB: float, features: Any, name: str) -> pd.DataFrame:
    """:func:`hit_features` with each hit's counts at its own window's threshold."""
    win = _window_of(edges, w.trigger)
    parts = []
    for k in np.unique(win).tolist() or [0]:
        rows = np.flatnonzero(win == k)
        sub = HitWindows(start=w.start[rows], trigger=w.trigger[rows], peak=w.peak[rows],
                         end=w.end[rows])
        parts.append(hit_features(x, sub, fs=fs, threshold_V=float(levels[k]), gain_dB=gain_dB,
                                  features=features, name=name))
    return pd.concat(parts, ignore_index=True)  # windows in time order: hits stay in order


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


def _assemble(frames: list[pd.DataFrame], s: Detection, record_start_ns: int,
              rate: float | None) -> pd.DataFrame:
    """One catalog in time order with ids, record times and displacements."""
    # default bands follow each trace's rate: traces of different rates give different
    # columns, and the catalog holds their union (NaN where a trace has no such band)
    bands_cols = [band_column(lo, hi) for lo, hi in s.features.bands_kHz or ()]
    cat = pd.concat(frames, ignore_index=True) if frames else empty_catalog(bands_cols)
    cat = cat.sort_values(["onset_ns", "trace_id"], kind="stable", ignore_index=True)
    cat["trace_id"] = cat["trace_id"].astype("str")
    cat["role"] = cat["role"].astype("str")
    cat["hit_id"] = np.arange(len(cat), dtype=np.int64)
    cat["event_id"] = np.full(len(cat), -1, dtype=np.int64)
    cat["onset_ns"] = cat["onset_ns"].astype(np.int64)
    cat["onset_s"] = (cat["onset_ns"].to_numpy() - record_start_ns) / 1e9
    cat["displacement_m"] = cat["onset_s"] * rate if rate is not None else np.nan
    lead = ["trace_id", "role", "hit_id", "event_id", "onset_sample", "onset_ns", "onset_s",
            "displacement_m"]  # fmt: skip
    return cat[lead + [c for c in cat.columns if c not in lead]]


def _warn_windows(w: HitWindows, s: Detection, *, fs: float, n: int, name: str,
                  transient: bool = False) -> None:
    """Warn about hits cut at the maximum duration and hits that cover most of the record.

    ``transient``: the record is a hardware's hit-triggered waveform, which a hit fills by
    design: no coverage warning.
    """
    if not len(w) or not n:
        return
    if s.method == "threshold":
        n_max = seconds_to_samples("max_duration_s", s.hits.max_duration_s, fs, minimum=1)
        n_hdt = seconds_to_samples("hdt_s", s.hits.hdt_s, fs, minimum=1)
        capped = (w.end + n_hdt + 1 > w.trigger + n_max) if n_max is not None else None
    else:
        n_max = seconds_to_samples("max_len_s", s.stalta.max_len_s, fs, minimum=1)
        capped = (w.end - w.trigger >= n_max) if n_max is not None else None
    msgs = []
    if capped is not None and capped.any():
        msgs.append(f"{name}: {int(capped.sum())} of {len(w)} hit(s) ran to the maximum "
                    f"duration ({n_max / fs:g} s) and were cut; the threshold may sit in the "
                    "noise, or the duration is too short for these bursts")
    cover = float((w.end - w.trigger + 1).sum()) / n
    if cover > HIT_COVERAGE_WARN and not transient:
        msgs.append(f"{name}: {len(w)} hit(s) cover {cover:.0%} of the record; a threshold "
                    "in the noise joins everything into few long hits (raise it, or leave "
                    "it to the default 6 burst-free noise sigmas)")
    for m in msgs:
        warnings.warn(m, stacklevel=2)
        log.warning(m)


def _windows(x: np.ndarray, *, fs: float, s: Detection, threshold_V: float | None,
             chunk_samples: int | None, progress: bool, name: str,
             threshold_track: tuple[np.ndarray, np.ndarray] | None = None) -> HitWindows:
    if s.method == "threshold":
        return threshold_hits(x, s.hits.with_options(threshold_V=threshold_V), fs=fs,
                              chunk_samples=chunk_samples, progress=progress, name=name,
                              threshold_track=threshold_track)
    st = s.stalta
    nsta = seconds_to_samples("sta_s", st.resolved("sta_s"), fs, minimum=1)
    nlta = seconds_to_samples("lta_s", st.resolved("lta_s"), fs, minimum=1)
    n_pre = seconds_to_samples("pretrigger_s", s.hits.pretrigger_s, fs)
    max_len = seconds_to_samples("max_len_s", st.max_len_s, fs, minimum=1)
    on, off = onsets(
        x,
        nsta=nsta,
        nlta=nlta,
        levels=(st.resolved("thr_on"), st.resolved("thr_off")),
        method=("classic" if s.method == "classic_stalta" else
                "frozen" if st.freeze_lta else "recursive"),
        max_len=max_len,
        chunk_samples=chunk_samples,
        warmup_lta=st.warmup_lta,
        progress=progress,
        name=name,
    )
    off = np.minimum(off, len(x) - 1)
    peak = find_peaks(x, on, off)
    return HitWindows(start=np.maximum(on - n_pre, 0), trigger=on, peak=peak, end=off)


def _read_any(path: Path, sampling_rate_Hz: float | None = None) -> Stream:
    from aeproc.core.errors import FormatError

    try:
        from aeproc.io import read
    except ImportError:  # readers not installed yet: ObsPy's formats only
        from obspy import read
    rateless = path.suffix.lower() in (".csv", ".txt", ".dat", ".npy")
    try:
        st = read(str(path), **({"sampling_rate_Hz": sampling_rate_Hz} if rateless else {}))
    except TypeError as exc:  # ObsPy's "Unknown format" and friends
        raise FormatError(f"cannot read {str(path)!r}: {exc}") from None
    for tr in st:
        if sampling_rate_Hz is not None and tr.stats.sampling_rate != sampling_rate_Hz:
            raise AeprocError(f"{path}: sampling_rate_Hz = {sampling_rate_Hz!r} given but the "
                              f"recording says {tr.stats.sampling_rate!r} Hz")
    return st


def detect_files(
    paths: Sequence[str | os.PathLike[str]],
    settings: Detection | None = None,
    *,
    output: str | os.PathLike[str] | None = None,
    sampling_rate_Hz: float | None = None,
    **options: Any,
) -> pd.DataFrame:
    """Read recordings (files, or one experiment ``.toml``), detect, optionally save.

    Parameters
    ----------
    paths : sequence of path
        Recording files (any format :func:`aeproc.io.read` opens), or a single
        experiment description (``.toml``, :class:`aeproc.io.experiment.Experiment`),
        whose displacement rate fills ``displacement_m``.
    settings : aeproc.settings.Detection, optional
        See :func:`detect`.
    output : path or None
        Catalog file (``.h5``, ``.parquet`` or ``.csv``), written atomically — nothing is
        written if anything fails.
    sampling_rate_Hz : float or None
        Rate of recording files that store none (CSV, ``.npy``); for other files a check.
    **options
        Keyword options of :func:`detect` (flat settings included).

    Returns
    -------
    pandas.DataFrame
        The catalog, with ``attrs["inputs"]`` listing each input file and its SHA-256.
        With ``output`` the catalog is written in parts as detection proceeds
        (:func:`detect_to_file`) and only its ``trace_id`` column is returned.
    """
    from obspy import Stream

    from aeproc.detection.catalog import _kind

    paths = [Path(p) for p in paths]
    if not paths:
        raise AeprocError("no input files given")
    # every option is checked before any data is read
    names = Detection.option_names()
    settings = (Detection() if settings is None else settings).with_options(
        **{k: v for k, v in options.items() if k in names})
    options = {k: v for k, v in options.items() if k not in names}
    if output is not None:
        _kind(Path(output), None)  # fail on a bad extension before any work
    for p in paths:
        if not p.is_file():
            raise FileNotFoundError(f"input file not found: {str(p)!r}")
    exp = None
    files = paths
    if len(paths) == 1 and paths[0].suffix.lower() == ".toml":
        from aeproc.io.experiment import Experiment

        exp = Experiment.load(paths[0])
        files = [paths[0], *_experiment_files(exp, paths[0])]
        if options.get("displacement_rate_m_per_s") is None:
            options["displacement_rate_m_per_s"] = getattr(exp, "displacement_rate_m_per_s", None)
    if output is not None:
        check_output(output, inputs=files, what="catalog")
    if exp is not None:
        stream = exp.read_stream()
    else:
        stream = Stream()
        for p in paths:
            stream += _read_any(p, sampling_rate_Hz)
    for trs in _select(stream, options.get("roles", ("hf",))).values():
        check_buffers(settings, fs=check_fs(trs[0].stats.sampling_rate))  # before hashing
    inputs = [{"path": str(p), "sha256": sha256_file(p)} for p in files]
    if output is not None:  # the catalog is written in parts as detection proceeds
        return detect_to_file(stream, settings, output=output, inputs=inputs, **options)
    return detect(stream, settings, inputs=inputs, **options)


#: Catalog rows measured and written at once by :func:`detect_to_file`.
PART_ROWS = 1 << 16


def detect_to_file(
    data: Stream | Trace,
    settings: Detection | None = None,
    *,
    output: str | os.PathLike[str],
    roles: Sequence[str] | None = ("hf",),
    displacement_rate_m_per_s: float | None = None,
    chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
    progress: bool = False,
    inputs: list[dict[str, Any]] | None = None,
    part_rows: int = PART_ROWS,
    **options: Any,
) -> pd.DataFrame:
    """:func:`detect` and :func:`aeproc.detection.catalog.save`, in memory that does not
    grow with the catalog: the features are measured and written ``part_rows`` hits at a
    time (:class:`aeproc.detection._catalog_writer.CatalogWriter`, atomic).

    The file loads to the frame ``save(detect(data, ...), output)`` writes (same rows,
    order, columns, dtypes and attrs). Per hit only the windows, onsets and tail columns
    (~100 bytes) are held until the end. Parameters as :func:`detect`; ``output`` the
    catalog file (``.h5``, ``.parquet`` or ``.csv``).

    Returns
    -------
    pandas.DataFrame
        One row per hit of the file, in its order, with only the ``trace_id`` column (as a
        categorical: a byte per hit) and the file's ``attrs``; load the file for the rest.
    """
    from aeproc.detection._catalog_writer import CatalogWriter

    s, by_id = _prepare(data, settings, roles, displacement_rate_m_per_s, options)
    run = _Run(s, chunk_samples=chunk_samples, progress=progress)
    parts = [p for tid, trs in by_id.items() for p in run.trace(tid, trs)]
    record_start_ns = min(tr.stats.starttime.ns for trs in by_id.values() for tr in trs)
    rate = displacement_rate_m_per_s
    attrs = _attrs(s, roles, record_start_ns, rate, run, inputs)
    empty = [p.frame(np.empty(0, dtype=np.int64)) for p in parts]
    if (len({tuple(f.columns) for f in empty}) > 1 or len({tuple(f.dtypes) for f in empty}) > 1
            or any(p.levels is not None or (np.diff(p.onset_ns()) < 0).any() for p in parts)):
        # traces of different rates (different default bands: the whole frame's union),
        # counts at a noise track's levels, or onsets out of order within a segment
        from aeproc.detection.catalog import save

        log.info("the catalog is assembled whole (columns differ between traces, a noise "
                 "track's thresholds, or onsets out of order)")
        cat = _assemble([p.frame() for p in parts], s, record_start_ns, rate)
        cat.attrs = attrs
        if s.event_window_s is not None:
            cat = group_events(cat, window_s=s.event_window_s)
        save(cat, output)
        return _ids(cat["trace_id"].to_numpy(dtype=object), cat.attrs)
    order, events, tids, code = _order(parts, s)
    if s.event_window_s is not None:
        attrs = {**attrs, "event_window_s": float(s.event_window_s)}
    first = np.cumsum([0] + [len(p) for p in parts])
    n = int(first[-1])
    cursors = [_Cursor(p) for p in parts]
    with CatalogWriter(output, n_rows=n, attrs=attrs) as wr:
        for r0 in range(0, max(n, 1), int(part_rows)):
            r1 = min(n, r0 + int(part_rows))
            which = np.searchsorted(first, order[r0:r1], side="right") - 1  # each row's part
            # onsets in order within each part: its rows in r0:r1 are the next ones
            upto = [c.done + int((which == i).sum()) for i, c in enumerate(cursors)]
            frames = [c.take(u) for c, u in zip(cursors, upto, strict=True)]
            cat = _assemble(frames, s, record_start_ns, rate)
            cat["hit_id"] = np.arange(r0, r0 + len(cat), dtype=np.int64)
            cat["event_id"] = (np.full(len(cat), -1, dtype=np.int64) if events is None
                               else events[r0:r0 + len(cat)])
            wr.write(cat)
    return _ids(pd.Categorical.from_codes(code[order], categories=tids), attrs)


def _ids(trace_id: Any, attrs: dict[str, Any]) -> pd.DataFrame:
    """The ``trace_id`` column of a written catalog, as a categorical frame with its attrs."""
    out = pd.DataFrame({"trace_id": pd.Categorical(trace_id)})
    out.attrs = attrs
    return out


def _order(parts: list[_SegHits], s: Detection
           ) -> tuple[np.ndarray, np.ndarray | None, list[str], np.ndarray]:
    """The catalog order of all hits (indices into the parts' hits, concatenated), as
    :func:`_assemble` sorts them, each row's ``event_id`` (None without grouping: all -1),
    the sorted trace ids and each hit's index among them."""
    onset = (np.concatenate([p.onset_ns() for p in parts]) if parts
             else np.empty(0, dtype=np.int64))
    tids = sorted({p.tid for p in parts})
    code = (np.concatenate([np.full(len(p), tids.index(p.tid), dtype=np.int32) for p in parts])
            if parts else np.empty(0, dtype=np.int32))
    order = np.lexsort((code, onset))  # stable: as sort_values(kind="stable")
    if s.event_window_s is None:
        return order, None, tids, code
    ev = group_events(pd.DataFrame({"onset_ns": onset[order]}), window_s=s.event_window_s)
    return order, ev["event_id"].to_numpy(dtype=np.int64), tids, code


def _experiment_files(exp: Any, toml_path: Path) -> list[Path]:
    out = []
    for ch in getattr(exp, "channels", []) or []:
        f = ch.get("file") if isinstance(ch, dict) else getattr(ch, "file", None)
        if f:
            p = Path(f)
            p = p if p.is_absolute() else toml_path.parent / p
            if p.is_file() and p not in out:
                out.append(p)
    return out
