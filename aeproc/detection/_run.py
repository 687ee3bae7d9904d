"""The detection of one Stream, shared by :func:`~aeproc.detection.detector.detect` and
:func:`~aeproc.detection.detector.detect_to_file`: settings and traces checked, each trace's
segments planned (threshold, noise track) and detected, the catalog assembled in time order
with its ``attrs``, and the warnings about a segment's hits.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._util import get_logger
from aeproc.core._version import __version__
from aeproc.core.errors import AeprocError
from aeproc.core.timing import ns_to_samples
from aeproc.detection._seghits import _aic_kw, _merge, _repick, _SegHits, _SegPlan
from aeproc.detection._segments import _segments
from aeproc.detection.aic import aic_onsets
from aeproc.detection.buffers import check_buffers
from aeproc.detection.catalog import empty_catalog
from aeproc.detection.features import band_column
from aeproc.detection.hits import (
    HitWindows,
    check_fs,
    find_peaks,
    seconds_to_samples,
    threshold_hits,
)
from aeproc.detection.noise import TRACK_MAX_BLOCKS, TraceThreshold, noise_track, trace_threshold
from aeproc.detection.stalta import kernel_spec, onsets
from aeproc.detection.tails import tail_energies
from aeproc.settings.detection import DEFAULT_THRESHOLD_SIGMA, Detection

if TYPE_CHECKING:
    import pandas as pd
    from obspy import Stream, Trace

log = get_logger("aeproc.detection.detector")


#: Warn when the hits of a segment cover more than this fraction of its samples.
HIT_COVERAGE_WARN = 0.5


def _aeproc_meta(tr: Trace) -> dict[str, Any]:
    meta = tr.stats.get("aeproc", None)
    return dict(meta) if meta is not None else {}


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

    def __init__(self, s: Detection, *, chunk_samples: int | None, progress: bool,
                 thresholds: Mapping[str, TraceThreshold] | None = None) -> None:
        self.s, self.chunk_samples, self.progress = s, chunk_samples, progress
        self.thresholds = dict(thresholds or {})  # given per trace id: not measured here
        self.trace_info: dict[str, Any] = {}
        self.tracks: list[dict[str, list[Any]]] = []  # the noise track of each segment

    def trace(self, tid: str, trs: list[Trace]) -> list[_SegHits]:
        """The hits of every gap-free segment of one trace (:meth:`plan`, :meth:`segment`)."""
        return [self.segment(p) for p in self.plan(tid, trs)]

    def plan(self, tid: str, trs: list[Trace]) -> list[_SegPlan]:
        """One trace's segments with their threshold, noise track and feature settings (the
        trace's info recorded): everything a segment's hits need that is not per hit."""
        segs = _segments(trs, tid)
        meta = _aeproc_meta(segs[0])
        fs = check_fs(segs[0].stats.sampling_rate)
        gain_dB = float(meta.get("gain_dB", 0.0) or 0.0)
        tt = self.thresholds.get(tid) or trace_threshold(
            self.s.hits, segs, gain_dB=gain_dB, name=f"trace {tid}",
            automatic=self.s.method == "threshold")
        if len(segs) > 1:
            log.warning(
                "%s: %d gap(s) in the record; detection restarts after each gap, no hit spans one",
                tid,
                len(segs) - 1,
            )
        t0_ns = segs[0].stats.starttime.ns
        self.trace_info[tid] = {"sampling_rate_Hz": fs, "starttime_ns": t0_ns,
                                "gain_dB": gain_dB, "threshold_V": tt.threshold_V,
                                "noise_sigma_V": tt.sigma_V,
                                "threshold_source": tt.source, "n_segments": len(segs)}
        plans = []
        self.tracks = []
        role = str(meta.get("role", "") or "")
        for seg in segs:
            where = f" (segment at {seg.stats.starttime})" if len(segs) > 1 else ""
            name = f"trace {tid}{where}"
            feat, band = self.s.features, _aeproc_meta(seg).get("band_Hz")  # sensor band
            if feat.sensor_band_kHz is None and band is not None:
                feat = feat.with_options(sensor_band_kHz=(band[0] / 1e3, band[1] / 1e3))
            plans.append(_SegPlan(
                seg=seg, fs=fs, tt=tt, gain_dB=gain_dB, name=name, features=feat,
                track=self.noise_track(seg, fs=fs, tt=tt, name=name),
                # the segment's first sample on the trace's grid (exact integer arithmetic)
                offset=ns_to_samples(seg.stats.starttime.ns - t0_ns, fs), tid=tid, role=role))
        if self.tracks:
            self.trace_info[tid]["noise_track"] = self.tracks
        return plans

    def segment(self, p: _SegPlan) -> _SegHits:
        """A segment's hits, onsets and tail columns (arrays); features come later."""
        s, seg, fs, name = self.s, p.seg, p.fs, p.name
        w = _windows(seg.data, fs=fs, s=s, threshold_V=p.tt.threshold_V,
                     chunk_samples=self.chunk_samples, progress=self.progress, name=name,
                     threshold_track=p.levels)
        sigma = p.sigma(w.trigger)
        aic_kw = _aic_kw(s, fs)
        aic = aic_onsets(seg.data, w, **aic_kw, name=name)
        tails = tail_energies(seg.data, w, fs=fs, sigma=sigma, onset=aic, merge=_merge(s),
                              n_pdt=seconds_to_samples("pdt_s", s.hits.pdt_s, fs, minimum=1),
                              name=name)
        if len(tails.windows) != len(w):
            log.info("%s: %d decaying tail(s) joined to their hits (end_rule='envelope')", name,
                     len(w) - len(tails.windows))
            aic = _repick(seg.data, tails.windows, aic, w, tails.kept, aic_kw, name)
            w = tails.windows
        _warn_windows(w, s, fs=fs, n=len(seg.data), name=name, transient=p.transient)
        return p.hits(w, aic, tails.columns, aic_onset=s.picking.onset == "aic")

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


#: The catalog's first columns, in this order (then the rows' own, in theirs).
LEAD = ("trace_id", "role", "hit_id", "event_id", "onset_sample", "onset_ns", "onset_s",
        "displacement_m")


def _assemble(frames: list[pd.DataFrame], s: Detection, record_start_ns: int,
              rate: float | None) -> pd.DataFrame:
    """One catalog in time order with ids, record times and displacements."""
    import pandas as pd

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
    return cat[list(LEAD) + [c for c in cat.columns if c not in LEAD]]


def _warn_windows(w: HitWindows, s: Detection, *, fs: float, n: int, name: str,
                  transient: bool = False) -> None:
    """Warn about hits cut at the maximum duration and hits that cover most of the record.

    ``transient``: the record is a hardware's hit-triggered waveform, which a hit fills by
    design: no coverage warning.
    """
    _warn_counts(len(w), *_window_counts(w, s, fs=fs), s, fs=fs, n=n, name=name,
                 transient=transient)


def _max_samples(s: Detection, fs: float) -> int | None:
    """The maximum hit duration (threshold) or trigger length (STA/LTA) in samples."""
    if s.method == "threshold":
        return seconds_to_samples("max_duration_s", s.hits.max_duration_s, fs, minimum=1)
    return seconds_to_samples("max_len_s", s.stalta.max_len_s, fs, minimum=1)


def _window_counts(w: HitWindows, s: Detection, *, fs: float) -> tuple[int, int]:
    """Of the hits ``w``: how many ran to the maximum duration, and the samples they cover
    (summed over the runs of a segment's hits, these give :func:`_warn_windows`' warnings)."""
    n_max = _max_samples(s, fs)
    if not len(w):
        return 0, 0
    if n_max is None:
        n_capped = 0
    elif s.method == "threshold":
        n_hdt = seconds_to_samples("hdt_s", s.hits.hdt_s, fs, minimum=1)
        n_capped = int((w.end + n_hdt + 1 > w.trigger + n_max).sum())
    else:
        n_capped = int((w.end - w.trigger >= n_max).sum())
    return n_capped, int((w.end - w.trigger + 1).sum())


def _warn_counts(n_hits: int, n_capped: int, covered: int, s: Detection, *, fs: float,
                 n: int, name: str, transient: bool) -> None:
    """The warnings of :func:`_warn_windows` from a segment's counts."""
    if not n_hits or not n:
        return
    msgs = []
    if n_capped:
        msgs.append(f"{name}: {n_capped} of {n_hits} hit(s) ran to the maximum "
                    f"duration ({_max_samples(s, fs) / fs:g} s) and were cut; the threshold "
                    "may sit in the noise, or the duration is too short for these bursts")
    cover = float(covered) / n
    if cover > HIT_COVERAGE_WARN and not transient:
        msgs.append(f"{name}: {n_hits} hit(s) cover {cover:.0%} of the record; a threshold "
                    "in the noise joins everything into few long hits (raise it, or leave "
                    "it to the default 6 burst-free noise sigmas)")
    for m in msgs:
        warnings.warn(m, stacklevel=3)
        log.warning(m)


def _windows(x: np.ndarray, *, fs: float, s: Detection, threshold_V: float | None,
             chunk_samples: int | None, progress: bool, name: str,
             threshold_track: tuple[np.ndarray, np.ndarray] | None = None) -> HitWindows:
    if s.method == "threshold":
        return threshold_hits(x, s.hits.with_options(threshold_V=threshold_V), fs=fs,
                              chunk_samples=chunk_samples, progress=progress, name=name,
                              threshold_track=threshold_track)
    spec = kernel_spec(s, fs=fs)  # the pass detect_split's pre-pass runs too
    n_pre = seconds_to_samples("pretrigger_s", s.hits.pretrigger_s, fs)
    on, off = onsets(x, nsta=spec.nsta, nlta=spec.nlta, levels=spec.levels,
                     method=spec.method, max_len=spec.max_len, chunk_samples=chunk_samples,
                     warmup_lta=s.stalta.warmup_lta, progress=progress, name=name)
    off = np.minimum(off, len(x) - 1)
    peak = find_peaks(x, on, off)
    return HitWindows(start=np.maximum(on - n_pre, 0), trigger=on, peak=peak, end=off)


def _ids(trace_id: Any, attrs: dict[str, Any]) -> pd.DataFrame:
    """The ``trace_id`` column of a written catalog, as a categorical frame with its attrs."""
    import pandas as pd

    out = pd.DataFrame({"trace_id": pd.Categorical(trace_id)})
    out.attrs = attrs
    return out
