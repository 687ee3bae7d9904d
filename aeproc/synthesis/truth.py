"""The truth catalog of :func:`aeproc.synthesis.synth.synth`: one row per source event and AE
sensor.

Each row holds the event's onset (sample and ns), source and received energy, class,
structure and excitation, the clean waveform's peak and SNR, the features of the clean
waveform over its own hit window (the project's threshold detector and feature code,
run once over all clean waveforms laid end to end) and whether the event is isolated
from every other event that rises above the noise. Import the public names from
:mod:`aeproc.synthesis.synth`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from aeproc.core._version import __version__
from aeproc.synthesis.scene import Scene, SensorSpec

__all__ = ["NETWORK", "STATION", "TRUTH_COLUMNS"]

#: SEED network and station codes of every synthetic trace.
NETWORK, STATION = "SY", "SHEAR"

TRUTH_COLUMNS = (
    "trace_id", "role", "sensor", "hit_id", "event_id", "onset_sample", "onset_ns", "onset_s",
    "displacement_m", "trigger_sample", "source_energy", "received_energy", "spreading_factor",
    "in_view", "fiber_class", "structure", "excitation", "variant", "amplitude_V", "snr",
    "signal_strength_Vs", "energy_V2s", "duration_s", "isolated", "precursor", "x_m", "y_m",
)


# --------------------------------------------------------------------------- truth


def _clean_hits(waves: list[np.ndarray], *, fs: float, threshold_V: float,
                hdt_s: float) -> dict[str, np.ndarray]:
    """Features of each clean waveform's first hit (NaN where it never crosses).

    The waveforms are laid end to end with zero gaps longer than the hit definition
    time, and the project's threshold detector and feature code run once over them.
    """
    from aeproc.detection import features, hits

    m = len(waves)
    out = {k: np.full(m, np.nan) for k in ("signal_strength_Vs", "energy_V2s", "duration_s")}
    out["trigger"] = np.full(m, -1, dtype=np.int64)
    gap = round(hdt_s * fs) + 2
    lengths = np.array([w.size for w in waves], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths + gap)])
    cat = np.zeros(int(offsets[-1]) + gap)
    for o, w in zip(offsets[:-1], waves, strict=True):
        cat[o:o + w.size] = w
    win = hits.threshold_hits(cat, fs=fs, threshold_V=threshold_V, hdt_s=hdt_s,
                              chunk_samples=None)
    if win.trigger.size == 0:
        return out
    seg = np.searchsorted(offsets, win.trigger, side="right") - 1
    first = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])
    feats = features.hit_features(cat, win, fs=fs, threshold_V=threshold_V)
    idx = seg[first]
    for k in ("signal_strength_Vs", "energy_V2s", "duration_s"):
        out[k][idx] = feats[k].to_numpy()[first]
    out["trigger"][idx] = win.trigger[first] - offsets[idx]
    return out


def _isolated(onset: np.ndarray, span: np.ndarray, guard: int) -> np.ndarray:
    """No other *active* event (span > 0) overlaps ``[onset − guard, onset + span + guard)``.

    ``span`` is how long an event's clean waveform stays above the noise level; events
    whose waveform never reaches it (span 0) disturb nobody, but are themselves isolated
    only if no active event overlaps them.
    """
    start = onset - guard
    end = onset + np.maximum(span, 1) + guard
    active = np.flatnonzero(span > 0)
    iso = np.ones(onset.size, dtype=bool)
    if active.size == 0:
        return iso
    order = active[np.argsort(start[active], kind="stable")]
    a_start, a_end = start[order], end[order]
    # active events: compare with their sorted neighbours
    prev_end = np.maximum.accumulate(np.r_[-np.inf, a_end[:-1]])
    next_start = np.r_[a_start[1:], np.inf]
    iso[order] = (prev_end <= a_start) & (next_start >= a_end)
    # inactive events: any active interval starting before our end and ending after our start
    quiet = np.flatnonzero(span <= 0)
    if quiet.size:
        k = np.searchsorted(a_start, end[quiet], side="left")
        run_max = np.maximum.accumulate(a_end)
        latest = np.where(k > 0, run_max[np.maximum(k - 1, 0)], -np.inf)
        iso[quiet] = latest <= start[quiet]
    return iso


def _truth_rows(scene: Scene, src: pd.DataFrame, sensor: SensorSpec, waves: list[np.ndarray],
                onset: np.ndarray, received: np.ndarray, g: np.ndarray,
                view: np.ndarray) -> pd.DataFrame:
    from aeproc.core import timing

    fs = sensor.fs_Hz
    clean = _clean_hits(waves, fs=fs, threshold_V=sensor.threshold_V, hdt_s=sensor.hdt_s)
    level = sensor.noise_rms_V if sensor.noise_rms_V > 0 else sensor.threshold_V
    peak, span = _peak_and_span(waves, level)
    iso = _isolated(onset, span, guard=round(sensor.hdt_s * fs) + 1)
    snr = peak / sensor.noise_rms_V if sensor.noise_rms_V > 0 else np.full(peak.size, np.inf)
    trigger = np.where(clean["trigger"] >= 0, onset + clean["trigger"], -1)
    trace_id = f"{NETWORK}.{STATION}..{sensor.name}"
    return pd.DataFrame({
        "trace_id": trace_id,
        "role": sensor.role,
        "sensor": sensor.name,
        "event_id": src["event_id"].to_numpy(),
        "onset_sample": onset,
        "onset_ns": timing.onset_ns_from(scene.start_ns, onset, fs=fs),
        "onset_s": onset / fs,
        "displacement_m": scene.start_displacement_m
        + onset / fs * scene.load.displacement_rate_m_per_s,
        "trigger_sample": trigger.astype(np.int64),
        "source_energy": src["source_energy"].to_numpy(float),
        "received_energy": received,
        "spreading_factor": g,
        "in_view": view,
        "fiber_class": src["fiber_class"].to_numpy(str),
        "structure": src["structure"].to_numpy(str),
        "excitation": src["excitation"].to_numpy(str),
        "variant": src["variant"].to_numpy(np.int64),
        "amplitude_V": peak,
        "snr": snr,
        "signal_strength_Vs": clean["signal_strength_Vs"],
        "energy_V2s": clean["energy_V2s"],
        "duration_s": clean["duration_s"],
        "isolated": iso,
        "precursor": src["precursor"].to_numpy(bool),
        "x_m": src["x_m"].to_numpy(float),
        "y_m": src["y_m"].to_numpy(float),
    })


def _peak_and_span(waves: list[np.ndarray], level: float) -> tuple[np.ndarray, np.ndarray]:
    """Each waveform's peak ``max |w|`` (0 when empty) and span: 1 + the index of its last
    sample with ``|w| ≥ level`` (0 when none) — computed on all waveforms at once."""
    m = len(waves)
    peak = np.zeros(m)
    span = np.zeros(m, dtype=np.int64)
    lengths = np.array([w.size for w in waves], dtype=np.int64)
    full = np.flatnonzero(lengths > 0)
    if full.size == 0:
        return peak, span
    a = np.abs(np.concatenate([waves[i] for i in full.tolist()]))
    starts = np.concatenate([[0], np.cumsum(lengths[full])[:-1]])
    peak[full] = np.maximum.reduceat(a, starts)
    idx = np.flatnonzero(a >= level)
    if idx.size:
        seg = np.searchsorted(starts, idx, side="right") - 1
        last = np.r_[seg[1:] != seg[:-1], True]  # the last qualifying sample of each waveform
        span[full[seg[last]]] = idx[last] - starts[seg[last]] + 1
    return peak, span


def _truth_frame(scene: Scene, parts: list[pd.DataFrame]) -> pd.DataFrame:
    if parts:
        df = pd.concat(parts, ignore_index=True)
        df = df.sort_values(["onset_ns", "trace_id"], kind="stable").reset_index(drop=True)
    else:
        df = pd.DataFrame({c: [] for c in TRUTH_COLUMNS if c != "hit_id"})
    df.insert(3, "hit_id", np.arange(len(df), dtype=np.int64))
    df.attrs.update({
        "kind": "aeproc synthetic truth",
        "scene": scene.name,
        "seed": scene.seed,
        "aeproc_version": __version__,
        "source_energy_unit": "bundle energy E t²/2 (E = 1, thresholds in units of lam)",
        "reference_energy": scene.reference_energy,
    })
    return df
