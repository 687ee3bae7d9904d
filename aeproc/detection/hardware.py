"""Recompute a hardware's hit features from its own waveforms, beside the hardware's values.

An acquisition system (MISTRAS AEwin, Vallen) stores per hit both its feature values and,
for some hits, the transient waveform. Comparing the two is how a lab checks that aeproc's
catalog can stand in for the hardware's: :func:`hardware_comparison` takes the Stream of a
hit-triggered file (one Trace per waveform, with ``stats.mistras``) and its hardware hit
table (:func:`aeproc.io.mistras.read_dta_hits`), recomputes every hit with the hardware's
own settings stored in the file (threshold, HDT, PDT, HLT; the samples are already volts at
the sensor), and returns one row per hit with the hardware's value and aeproc's side by side.

Two origins of the hit window
-----------------------------
``origin="crossing"`` (aeproc's definition): the hit starts at the first threshold
crossing of the stored samples. ``origin="hardware"`` (AEwin's): the hit starts at the
hardware's own hit time, which is the waveform's pretrigger sample. On the Micro-SHM-4
the hardware triggers 3–4 samples (0.6–0.8 µs at 5 MHz) after the first crossing of the
samples it stores; rise time, duration, energy and signal strength agree with AEwin to
1 µs / 1 % only when measured from the hardware's hit time (``docs/mistras.md``). The peak
and the end are found by aeproc's hit definition in both cases.

Only hits that end inside their waveform window can be compared (the hardware measured
the rest on samples it did not store): rows of hits the hardware says outlast the window
are dropped and counted in ``df.attrs["outlasting_window"]``.

Why by hand: no library recomputes hardware features from stored waveforms with the
hardware's definitions; the features themselves are :func:`aeproc.detection.features.
hit_features`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
import pandas as pd

from aeproc.core.errors import AeprocError
from aeproc.detection.features import hit_features
from aeproc.detection.hits import HitWindows, threshold_hits
from aeproc.settings import Features, HitDefinition

if TYPE_CHECKING:
    from obspy import Stream

__all__ = ["COMPARED", "hardware_comparison"]

#: Features compared: column of the hardware table ↔ aeproc's (same units). The last four
#: are derived from aeproc's features by AEwin's own relations (:func:`_derived`).
COMPARED: dict[str, str] = {
    "amplitude_dBAE": "amplitude_dBAE",
    "rise_time_s": "rise_time_s",
    "duration_s": "duration_s",
    "counts": "counts",
    "energy_V2s": "energy_V2s",
    "signal_strength_Vs": "signal_strength_Vs",
    "peak_frequency_Hz": "peak_frequency_Hz",
    "centroid_frequency_Hz": "centroid_frequency_Hz",
    "average_frequency_Hz": "average_frequency_Hz",
    "reverberation_frequency_Hz": "reverberation_frequency_Hz",
    "initiation_frequency_Hz": "initiation_frequency_Hz",
    "mistras_energy_counts": "mistras_energy_counts",
}

#: One MISTRAS energy count in V·s of signal strength (AEwin's relation, exact on the files:
#: ``ENER = floor(SS / (2048 × 3.05 pV·s))``, 16-bit saturating; docs/mistras.md).
MISTRAS_ENERGY_COUNT_VS = 2048 * 3.05e-12

_ORIGINS = ("hardware", "crossing")


def _settings_of(stats: object, name: str) -> HitDefinition:
    m = getattr(stats, "mistras", None)
    if m is None:
        raise AeprocError(f"trace {name}: no stats.mistras (hardware settings); "
                          "hardware_comparison needs a MISTRAS .DTA stream (aeproc.io.mistras)")
    return HitDefinition(threshold_V=float(m.threshold_V), hdt_s=float(m.hdt_s),
                         pdt_s=float(m.pdt_s), hlt_s=float(m.hlt_s))


def _window(x: np.ndarray, d: HitDefinition, fs: float, pretrigger: int,
            origin: str) -> HitWindows | None:
    """The hit of the waveform that the hardware's hit time belongs to, in ``origin``."""
    w = threshold_hits(x, d, fs=fs, chunk_samples=None)
    if len(w) == 0:
        return None
    k = int(np.argmin(np.abs(w.trigger - pretrigger)))
    if origin == "crossing":
        return HitWindows(*(np.array([v[k]]) for v in (w.start, w.trigger, w.peak, w.end)))
    p = pretrigger
    return HitWindows(np.array([p]), np.array([p]), np.array([max(int(w.peak[k]), p)]),
                      np.array([max(int(w.end[k]), p)]))


def _derived(f: pd.Series) -> dict[str, float]:
    """AEwin's features that follow from aeproc's by AEwin's definitions (whole kHz, floor).

    A-FRQ = counts / duration, R-FRQ = (counts − counts to peak) / (duration − rise time),
    I-FRQ = counts to peak / rise time, ENER = floor(SS / one energy count).
    """
    def khz(n: float, t: float) -> float:
        return float(np.floor(n / t / 1e3) * 1e3) if t > 0 else 0.0

    c, cp = float(f["counts"]), float(f["counts_to_peak"])
    d, r = float(f["duration_s"]), float(f["rise_time_s"])
    ss = float(f.get("signal_strength_Vs", np.nan))
    return {"average_frequency_Hz": khz(c, d), "reverberation_frequency_Hz": khz(c - cp, d - r),
            "initiation_frequency_Hz": khz(cp, r),
            "mistras_energy_counts": float(min(np.floor(ss / MISTRAS_ENERGY_COUNT_VS + 1e-9),
                                               65535))}


def hardware_comparison(stream: Stream, hardware_hits: pd.DataFrame, *,
                        origin: Literal["hardware", "crossing"] = "hardware",
                        features: Features | None = None) -> pd.DataFrame:
    """Hardware features beside aeproc's, recomputed from the stored waveforms.

    Parameters
    ----------
    stream : obspy.Stream
        The waveforms of a hit-triggered file (``aeproc.io.mistras.read_dta``), samples in
        volts at the sensor.
    hardware_hits : pandas.DataFrame
        The hardware's hit table of the same file (``read_dta_hits``); its
        ``waveform_index`` column points into ``stream`` (−1: no waveform).
    origin : {"hardware", "crossing"}
        Where the hit window starts: the hardware's hit time (the pretrigger sample) or the
        first threshold crossing of the stored samples (see the module docstring).
    features : aeproc.settings.Features, optional
        Spectrum convention for the frequency features (default ``Features()``).

    Returns
    -------
    pandas.DataFrame
        One row per hardware hit with a waveform that ends inside it: ``hit_id``,
        ``channel``, ``waveform_index``, ``samples`` (the hit's length), and for each
        feature of :data:`COMPARED` present in the hardware table the pair
        ``<feature>_hardware`` / ``<feature>_aeproc``. ``attrs["outlasting_window"]``:
        how many hits were dropped because they outlast their window; ``attrs["origin"]``.

    Raises
    ------
    AeprocError
        An unknown ``origin``, a ``waveform_index`` outside the stream, or a trace without
        hardware settings.
    """
    if origin not in _ORIGINS:
        raise AeprocError(f"origin={origin!r}: must be one of {', '.join(_ORIGINS)}")
    if "waveform_index" not in hardware_hits:
        raise AeprocError("hardware_hits: no 'waveform_index' column (use read_dta_hits)")
    with_wave = hardware_hits[hardware_hits["waveform_index"] >= 0]
    bad = with_wave["waveform_index"][with_wave["waveform_index"] >= len(stream)]
    if len(bad):
        raise AeprocError(f"hardware_hits: waveform_index {int(bad.iloc[0])} outside the "
                          f"stream of {len(stream)} traces")
    cols = [c for c in COMPARED if c in hardware_hits]
    rows, outlasting = [], 0
    for _, h in with_wave.iterrows():
        tr = stream[int(h.waveform_index)]
        d = _settings_of(tr.stats, tr.id)
        fs, p = float(tr.stats.sampling_rate), int(tr.stats.mistras.pretrigger_samples)
        if h.duration_s + 1.0 / fs >= (tr.stats.npts - p) / fs:
            outlasting += 1  # the hardware measured it on samples it did not store
            continue
        x = np.asarray(tr.data)
        w = _window(x, d, fs, p, origin)
        if w is None:
            continue
        f = hit_features(x, w, fs=fs, threshold_V=d.threshold_V, features=features).iloc[0]
        f = f.copy()
        for k, v in _derived(f).items():  # AEwin's quantisation of these (whole kHz)
            f[k] = v
        row = {"hit_id": h.get("hit_id", -1), "channel": h.get("channel", -1),
               "waveform_index": int(h.waveform_index),
               "samples": int(w.end[0] - w.trigger[0] + 1)}
        for c in cols:
            row[f"{c}_hardware"] = h[c]
            row[f"{c}_aeproc"] = f[COMPARED[c]]
        rows.append(row)
    out = pd.DataFrame(rows)
    out.attrs.update(outlasting_window=outlasting, origin=origin)
    return out
