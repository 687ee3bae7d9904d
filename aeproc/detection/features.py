"""Per-hit AE features on arrays (vectorised across hits).

Definitions — chosen to agree with the features a Vallen AMSY-6 stores in its
pridb (checked against the hardware values in ``tests/aeproc/detection/test_vallen_features.py``
and explained in ``docs/features.md``). A hit is the samples ``x[trigger:end + 1]``
from its first to its last threshold crossing (see :mod:`aeproc.detection.hits`):

- ``amplitude_V = |x[peak]|``; ``amplitude_dBAE = 20·log10(amplitude_V / 1 µV) - gain_dB``.
- ``rise_time_s = (peak - trigger) / fs``; ``duration_s = (end - trigger) / fs``.
- ``counts``: positive threshold crossings, i.e. samples ``i`` in the hit with
  ``x[i-1] < thr ≤ x[i]``, the pair ``(trigger - 1, trigger)`` included (so a
  hit that starts on a positive crossing counts it); ``counts_to_peak`` the same
  up to and including the peak sample. ``-1`` when no threshold is given (STA/LTA).
- ``signal_strength_Vs = Σ|x| / fs`` and ``energy_V2s = Σ x² / fs`` over the hit
  (rectangle rule; Vallen: SS in nV·s, energy in eu = 1e-14 V²·s).
- ``rms_V``: RMS of the hit; ``noise_rms_V``: RMS of the pretrigger window
  ``x[start:trigger]`` (NaN if it is empty).
- ``average_frequency_Hz = counts / duration_s``; ``ra_s_per_V = rise_time_s / amplitude_V``.
- Spectral features from the spectrum ``X = rfft(w·x_s, nfft)`` of the samples ``x_s``
  of a convention (:data:`SPECTRUM_CONVENTIONS`; default ``"aeproc"``: the hit, Hamming
  ``w``, ``nfft`` the next power of two ≥ the hit length unless given, then the first
  ``nfft`` samples): ``peak_frequency_Hz`` (bin of the maximum of ``|X|``),
  ``centroid_frequency_Hz`` (``Σ f·W / Σ W`` with ``W = |X|²`` or ``|X|``, or the bin
  where the cumulated ``W`` reaches half its total) and, per band ``[lo, hi)`` in kHz
  (the band ending at Nyquist includes it), ``partial_power_<lo>_<hi>kHz = Σ_band P / Σ P``
  of ``P = |X|²`` (a fraction, 0–1). Default bands: :func:`default_bands`.
- With ``openae=True`` the 19 OpenAE standard hit features (:data:`OPENAE_COLUMNS`,
  openae.io), on the hit's samples and on the same spectrum.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd

from aeproc.core.errors import AeprocError
from aeproc.detection.blocks import read_block
from aeproc.detection.hits import HitWindows, amplitude_dBAE, check_fs
from aeproc.settings.detection import DEFAULT_BAND_FRACTIONS, Features

__all__ = ["OPENAE_COLUMNS", "SPECTRUM_CONVENTIONS", "SpectrumConvention", "band_column",
           "default_bands", "feature_batches", "hit_features", "spectrum_convention",
           "trace_bands"]


@dataclass(frozen=True)
class SpectrumConvention:
    """Which samples, window, FFT length and weighting the spectral features use.

    Attributes
    ----------
    origin : {"trigger", "start"}
        First sample: the trigger, or the feature window's start (trigger − pretrigger;
        a hardware record's first sample when ``pretrigger_s`` is the record's).
    fixed_length : bool
        ``True``: always ``nfft`` samples from the origin (beyond the hit's end, up to
        the record's); ``False``: the hit's samples, at most ``nfft``.
    window : {"hamming", "hann", "boxcar"}
    nfft : int or None
        FFT length; ``None``: the next power of two ≥ the number of samples.
    weighting : {"power", "magnitude"}
        ``W = |X|²`` or ``|X|`` in the centroid.
    centroid : {"mean", "median"}
        ``Σ f·W / Σ W``, or the first bin where the cumulated ``W`` reaches half its sum.
    """

    origin: Literal["trigger", "start"]
    fixed_length: bool
    window: str
    nfft: int | None
    weighting: Literal["power", "magnitude"]
    centroid: Literal["mean", "median"]


#: The named conventions of the spectral features (``Features.spectrum_preset``); see
#: ``docs/features.md`` for where each comes from and how it was checked.
SPECTRUM_CONVENTIONS: dict[str, SpectrumConvention] = {
    "aeproc": SpectrumConvention("trigger", False, "hamming", None, "power", "mean"),
    "vallen": SpectrumConvention("start", True, "hamming", 4096, "magnitude", "median"),
    "mistras": SpectrumConvention("trigger", False, "boxcar", None, "magnitude", "mean"),
    "openae": SpectrumConvention("trigger", False, "boxcar", None, "power", "mean"),
}

#: OpenAE standard hit features (openae.io/standards/features): catalog column → (unit,
#: description). Partial powers add ``openae_partial_power_<lo>_<hi>kHz`` per band.
OPENAE_COLUMNS: dict[str, tuple[str, str]] = {
    "openae_peak_amplitude_V": ("V", "peak-amplitude: max |x| over the hit"),
    "openae_energy_V2s": ("V² s", "energy: Σ x² / fs"),
    "openae_rms_V": ("V", "rms: sqrt(mean x²)"),
    "openae_crest_factor": ("", "crest-factor: peak amplitude / rms"),
    "openae_impulse_factor": ("", "impulse-factor: peak amplitude / mean |x|"),
    "openae_clearance_factor": ("", "clearance-factor: peak amplitude / (mean sqrt|x|)²"),
    "openae_shape_factor": ("", "shape-factor: rms / mean |x|"),
    "openae_skewness": ("", "skewness: third standardised moment (NaN under 3 samples)"),
    "openae_kurtosis": ("", "kurtosis: fourth standardised moment, not excess (NaN under 4)"),
    "openae_zero_crossing_rate_Hz": ("Hz", "zero-crossing-rate: sign changes (x ≥ 0) · fs / N"),
    "openae_spectral_centroid_Hz": ("Hz", "spectral-centroid: Σ f P / Σ P"),
    "openae_spectral_variance_Hz2": ("Hz²", "spectral-variance: Σ (f - c)² P / Σ P"),
    "openae_spectral_skewness": ("", "spectral-skewness: third standardised moment of P"),
    "openae_spectral_kurtosis": ("", "spectral-kurtosis: fourth standardised moment of P"),
    "openae_spectral_entropy": ("", "spectral-entropy: -Σ p log p / log(bins), p = P / Σ P"),
    "openae_spectral_flatness": ("", "spectral-flatness: geometric / arithmetic mean of P"),
    "openae_spectral_rolloff_Hz": ("Hz", "spectral-rolloff: first bin where cumulated P "
                                   "exceeds rolloff_fraction · Σ P"),
    "openae_spectral_peak_frequency_Hz": ("Hz", "spectral-peak-frequency: argmax P"),
}


def band_column(lo_kHz: float, hi_kHz: float, prefix: str = "") -> str:
    """Catalog column name of a partial-power band, e.g. ``partial_power_100_200kHz``."""
    return f"{prefix}partial_power_{lo_kHz:g}_{hi_kHz:g}kHz"


def default_bands(fs: float, sensor_band_kHz: tuple[float, float] | None = None
                  ) -> tuple[tuple[float, float], ...]:
    """Default partial-power bands (kHz) of a trace: an octave split of ``0 … fs/2``.

    Edges at 0, 1/8, 1/4, 1/2 and 1 × Nyquist (kHz), so every band lies inside the data
    and the low bands, where AE energy sits, are the narrow ones. With the sensor's band
    ``(lo, hi)`` (kHz): four equal bands of ``lo … min(hi, fs/2)`` (the sensor's response
    is flat-ish inside its band, so no band is favoured).

    Raises
    ------
    AeprocError
        If the sensor band starts at or above Nyquist.

    Examples
    --------
    >>> default_bands(1e6)
    ((0.0, 62.5), (62.5, 125.0), (125.0, 250.0), (250.0, 500.0))
    >>> default_bands(1e6, (30, 80))
    ((30.0, 42.5), (42.5, 55.0), (55.0, 67.5), (67.5, 80.0))
    """
    nyq_kHz = check_fs(fs) / 2e3
    if sensor_band_kHz is None:
        e = [q * nyq_kHz for q in DEFAULT_BAND_FRACTIONS]
        return tuple(itertools.pairwise(e))
    lo, hi = float(sensor_band_kHz[0]), min(float(sensor_band_kHz[1]), nyq_kHz)
    if not 0 <= lo < hi:
        raise AeprocError(f"sensor band ({sensor_band_kHz[0]:g}, {sensor_band_kHz[1]:g}) kHz "
                          f"lies above the Nyquist frequency {nyq_kHz:g} kHz (fs = {fs:g} Hz)")
    return tuple(itertools.pairwise(lo + (hi - lo) * k / 4 for k in range(5)))


def trace_bands(features: Features, fs: float, *, name: str = "x"
                    ) -> tuple[tuple[float, float], ...]:
    """The partial-power bands (kHz) of one trace: ``features.bands_kHz``, or the default.

    Raises
    ------
    AeprocError
        If a given band reaches above the trace's Nyquist frequency.
    """
    if features.bands_kHz is None:
        return default_bands(fs, features.sensor_band_kHz)
    nyq_kHz = check_fs(fs) / 2e3
    for lo, hi in features.bands_kHz:
        if hi > nyq_kHz * (1 + 1e-12):  # 1e-12: a band given as exactly fs/2 in kHz
            raise AeprocError(
                f"bands_kHz: band ({lo:g}, {hi:g}) kHz of {name} lies above its Nyquist "
                f"frequency {nyq_kHz:g} kHz (fs = {fs:g} Hz); bands must lie within "
                f"0–{nyq_kHz:g} kHz")
    return features.bands_kHz


def spectrum_convention(features: Features) -> SpectrumConvention:
    """The preset of ``features`` with its explicit ``spectrum_window`` and ``nfft``."""
    base = SPECTRUM_CONVENTIONS[features.spectrum_preset]
    return SpectrumConvention(
        base.origin, base.fixed_length, features.spectrum_window or base.window,
        features.nfft or base.nfft, base.weighting, base.centroid)


def _batches(windows: HitWindows, batch_samples: int, need_end: np.ndarray
             ) -> Iterator[tuple[int, int, int, int]]:
    """Yield ``(k0, k1, lo, hi)``: hits ``k0:k1`` lie in samples ``[lo, hi)`` of at most
    ``batch_samples`` (or one hit, if longer); ``need_end`` is each hit's last sample + 1.

    The samples the batch's hits copy (pretrigger, hit and spectrum windows, concatenated)
    are held to ``batch_samples`` too, so a long pretrigger over many hits does not
    multiply the batch's memory.
    """
    # one sample before the trigger is read too: counts look at the pair (trigger - 1, trigger)
    lo_all = np.maximum(np.minimum(windows.start, windows.trigger - 1), 0)
    hi_all = np.maximum.accumulate(need_end) if len(windows) else need_end
    copied = np.cumsum(2 * (need_end - windows.start)) if len(windows) else need_end
    k0 = 0
    n = len(windows)
    while k0 < n:
        lo = int(lo_all[k0])
        k1 = int(np.searchsorted(hi_all, lo + batch_samples, side="right"))
        base = int(copied[k0 - 1]) if k0 else 0
        k1 = min(k1, int(np.searchsorted(copied, base + batch_samples, side="right")))
        k1 = max(k1, k0 + 1)
        yield k0, k1, lo, int(hi_all[k1 - 1])
        k0 = k1


def _need_end(windows: HitWindows, conv: SpectrumConvention, n_x: int) -> np.ndarray:
    """One past the last sample each hit's features read (hit, or fixed-length spectrum)."""
    spec_start = windows.start if conv.origin == "start" else windows.trigger
    need_end = windows.end + 1
    if conv.fixed_length:
        need_end = np.maximum(need_end, np.minimum(spec_start + conv.nfft, n_x))
    return need_end


def feature_batches(windows: HitWindows, *, n_x: int, features: Features | None = None,
                    batch_samples: int = 1 << 22) -> list[tuple[int, int]]:
    """The hits ``k0:k1`` that :func:`hit_features` measures together, batch by batch.

    A hit's features can differ in the last bit with the batch it is measured in (the
    batched FFTs and products round by the batch's shape), so a catalog measured a part at
    a time takes whole batches: ``hit_features(x, windows[k0:k1], batch_samples=n_x + 1)``
    for each batch gives the rows of the whole call exactly.

    Parameters
    ----------
    windows : HitWindows
        The hits.
    n_x : int
        Samples of the record.
    features : aeproc.settings.Features, optional
        As for :func:`hit_features`.
    batch_samples : int
        As for :func:`hit_features`.

    Returns
    -------
    list of (int, int)
    """
    conv = spectrum_convention(Features() if features is None else features)
    need_end = _need_end(windows, conv, int(n_x))
    return [(k0, k1) for k0, k1, _, _ in _batches(windows, int(batch_samples), need_end)]


def _segment_sums(values: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Sums of ``values`` over segments ``[offsets[k], offsets[k+1])`` (0 for empty ones).

    Each segment is summed on its own (``np.add.reduceat``), so a small hit next to a
    large one keeps full relative precision (a difference of cumulative sums would not).
    """
    out = np.zeros(len(offsets) - 1)
    nonempty = offsets[1:] > offsets[:-1]
    if nonempty.any():
        # empty segments have no length, so consecutive non-empty starts bound each sum
        v = values.astype(np.float64, copy=False)
        out[nonempty] = np.add.reduceat(v, offsets[:-1][nonempty])
    return out


def _check(windows: HitWindows, threshold_V: float | None, name: str) -> None:
    if threshold_V is not None and not (np.isfinite(threshold_V) and threshold_V > 0):
        raise AeprocError(f"threshold_V must be finite and > 0, got {threshold_V!r}")
    if np.any(windows.end < windows.trigger) or np.any(windows.peak < windows.trigger) or np.any(
        windows.peak > windows.end
    ):
        raise AeprocError(f"hit windows of {name} must satisfy trigger ≤ peak ≤ end")


def hit_features(
    x: Any,
    windows: HitWindows,
    *,
    fs: float,
    threshold_V: float | None,
    gain_dB: float = 0.0,
    features: Features | None = None,
    batch_samples: int = 1 << 22,
    name: str = "x",
    **options: Any,
) -> pd.DataFrame:
    """Measure every hit of a record.

    Parameters
    ----------
    x : array-like, 1-D
        Samples in volts as recorded (any sliceable source with a length; read per batch).
    windows : HitWindows
        Hits from :func:`aeproc.detection.hits.threshold_hits` or STA/LTA onsets.
    fs : float
        Sampling rate in Hz.
    threshold_V : float or None
        Threshold for counts (V, as recorded); ``None``: counts are ``-1``.
    gain_dB : float
        Preamplifier gain in dB, removed from ``amplitude_dBAE``.
    features : aeproc.settings.Features, optional
        Spectrum convention (``spectrum_preset``, ``spectrum_window``, ``nfft``),
        partial-power bands (``None``: :func:`default_bands` of ``fs``) and the
        OpenAE set (``openae``, ``rolloff_fraction``). Default ``Features()``.
    batch_samples : int
        Samples read and processed at once (bounds memory).
    name : str
        Record name for error messages.
    **options
        Fields of :class:`~aeproc.settings.Features` over ``features``
        (``bands_kHz=((0, 100),)``, ``spectrum_preset="vallen"``, ``openae=True``, …).

    Returns
    -------
    pandas.DataFrame
        One row per hit, columns as in :data:`aeproc.detection.catalog.COLUMNS`
        (``start_sample``, ``onset_sample``, ``trigger_sample``, ``peak_sample``,
        ``end_sample``, ``amplitude_V``, …, ``partial_power_<lo>_<hi>kHz``), then the
        :data:`OPENAE_COLUMNS` with ``openae=True``; ``onset_sample`` is the trigger here
        (:func:`aeproc.detection.detector.detect` may refine it with ``onset="aic"``; the
        features keep the trigger).

    Examples
    --------
    >>> from aeproc.detection.hits import threshold_hits
    >>> fs = 1e6
    >>> t = np.arange(2000) / fs
    >>> x = np.where((t > 5e-4) & (t < 1.5e-3), np.sin(2e5 * np.pi * t), 0.0)
    >>> w = threshold_hits(x, fs=fs, threshold_V=0.5, hdt_s=1e-4)
    >>> df = hit_features(x, w, fs=fs, threshold_V=0.5)
    >>> int(df.counts[0]), round(float(df.average_frequency_Hz[0]) / 1e3)
    (100, 100)
    """
    fs = check_fs(fs)
    feat = (Features() if features is None else features).with_options(**options)
    if not isinstance(feat, Features):
        raise AeprocError(f"features must be an aeproc.settings.Features, got "
                          f"{type(features).__name__}")
    bands = trace_bands(feat, fs, name=name)
    conv = spectrum_convention(feat)
    _check(windows, threshold_V, name)
    spec = _Spectral(fs=fs, bands=bands, conv=conv, openae=feat.openae,
                     rolloff=feat.rolloff_fraction)
    n_x = len(x)
    spec_start = windows.start if conv.origin == "start" else windows.trigger
    need_end = _need_end(windows, conv, n_x)
    parts: list[dict[str, np.ndarray]] = []
    for k0, k1, lo, hi in _batches(windows, int(batch_samples), need_end):
        block = read_block(x, lo, hi, name=name)  # as stored; only hit samples go to float64
        s = windows.trigger[k0:k1] - lo
        e = windows.end[k0:k1] - lo
        # hit samples of all hits in the batch, concatenated (a loop over hits, not samples)
        seg, off = _concat(block, s, e + 1)
        out = _time_features(block, seg, off, s, windows.peak[k0:k1] - lo,
                             windows.start[k0:k1] - lo, fs=fs, threshold_V=threshold_V)
        if conv.origin == "trigger" and not conv.fixed_length:
            sseg, soff = seg, off
        else:
            a = spec_start[k0:k1] - lo
            b = np.minimum(a + conv.nfft, hi - lo) if conv.fixed_length else e + 1
            sseg, soff = _concat(block, a, b)
        out.update(spec(sseg, soff))
        if feat.openae:
            out.update(_openae_time(seg, off, fs=fs))
        parts.append(out)
    return _frame(windows, parts, fs=fs, gain_dB=gain_dB, spec=spec)


def _concat(block: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``block[a[k]:b[k]]`` of every hit, concatenated in float64, and their offsets."""
    bounds = zip(a.tolist(), b.tolist(), strict=True)
    seg = np.concatenate([block[i:j] for i, j in bounds]).astype(np.float64)
    return seg, np.concatenate(([0], np.cumsum(b - a)))


def _time_features(block: np.ndarray, seg: np.ndarray, off: np.ndarray, s: np.ndarray,
                   p: np.ndarray, st: np.ndarray, *, fs: float, threshold_V: float | None
                   ) -> dict[str, np.ndarray]:
    """Amplitude, V·s, energy, noise RMS and counts of the hits of one batch."""
    k = len(s)
    out = {"amplitude_V": np.abs(block[p].astype(np.float64)),
           "signal_strength_Vs": _segment_sums(np.abs(seg), off) / fs,
           "energy_V2s": _segment_sums(seg * seg, off) / fs}
    pre, pre_off = _concat(block, st, s) if k else (np.empty(0), np.zeros(1, np.int64))
    pre_len = s - st
    pre_sq = _segment_sums(pre**2, pre_off)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["noise_rms_V"] = np.where(pre_len > 0, np.sqrt(pre_sq / np.maximum(pre_len, 1)),
                                      np.nan)
    out["counts"] = np.full(k, -1, dtype=np.int64)
    out["counts_to_peak"] = np.full(k, -1, dtype=np.int64)
    if threshold_V is not None:
        before = np.where(s > 0, block[np.maximum(s - 1, 0)].astype(np.float64), -np.inf)
        out["counts"], out["counts_to_peak"] = _counts(seg, off, before, p - s, threshold_V)
    return out


def _frame(windows: HitWindows, parts: list[dict[str, np.ndarray]], *, fs: float,
           gain_dB: float, spec: _Spectral) -> pd.DataFrame:
    """The features of all batches as one DataFrame, in the catalog's column order."""
    def col(name: str, dtype: Any = np.float64) -> np.ndarray:
        return np.concatenate([q[name] for q in parts]) if parts else np.empty(0, dtype)

    amp, en, counts = col("amplitude_V"), col("energy_V2s"), col("counts", np.int64)
    rise = (windows.peak - windows.trigger) / fs
    dur = (windows.end - windows.trigger) / fs
    rms = np.sqrt(en * fs / np.maximum(windows.end - windows.trigger + 1, 1))
    with np.errstate(invalid="ignore", divide="ignore"):
        avg_f = np.where((dur > 0) & (counts >= 0), counts / np.where(dur > 0, dur, 1.0), np.nan)
        ra = rise / amp
    cols: dict[str, np.ndarray] = {
        "start_sample": windows.start.copy(),
        "onset_sample": windows.trigger.copy(),
        "trigger_sample": windows.trigger.copy(),
        "peak_sample": windows.peak.copy(),
        "end_sample": windows.end.copy(),
        "amplitude_V": amp,
        "amplitude_dBAE": amplitude_dBAE(amp, gain_dB=gain_dB),
        "rise_time_s": rise,
        "duration_s": dur,
        "counts": counts,
        "counts_to_peak": col("counts_to_peak", np.int64),
        "signal_strength_Vs": col("signal_strength_Vs"),
        "energy_V2s": en,
        "rms_V": rms,
        "noise_rms_V": col("noise_rms_V"),
        "average_frequency_Hz": avg_f,
        "ra_s_per_V": ra,
    }
    for name in spec.columns():
        cols[name] = col(name)
    return pd.DataFrame(cols)


def _counts(
    seg: np.ndarray, off: np.ndarray, before: np.ndarray, peak: np.ndarray, threshold_V: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positive crossings ``x[i-1] < thr ≤ x[i]`` in each hit, and up to its peak.

    ``seg`` holds the hits' samples (float64, exact copies of the record's values)
    concatenated at ``off``; ``before`` the sample before each trigger (``-inf`` at
    the record start); ``peak`` the peak's offset from the trigger.
    """
    above = seg >= threshold_V  # float64 against the float64 threshold: exact
    prev = np.empty_like(above)
    prev[1:] = above[:-1]
    prev[off[:-1]] = before >= threshold_V
    cs = np.concatenate(([0], np.cumsum(above & ~prev)))
    return cs[off[1:]] - cs[off[:-1]], cs[off[:-1] + peak + 1] - cs[off[:-1]]


def _openae_time(seg: np.ndarray, off: np.ndarray, *, fs: float) -> dict[str, np.ndarray]:
    """The OpenAE time-domain features of each hit (float64; definitions in OPENAE_COLUMNS)."""
    n = np.diff(off)
    a = np.abs(seg)
    peak = np.maximum.reduceat(a, off[:-1]) if len(n) else np.empty(0)
    sq = _segment_sums(seg * seg, off)
    mean_abs = _segment_sums(a, off) / n
    mean_sqrt = _segment_sums(np.sqrt(a), off) / n
    d = seg - np.repeat(_segment_sums(seg, off) / n, n)
    d2 = d * d
    m2 = _segment_sums(d2, off) / n
    m3 = _segment_sums(d2 * d, off) / n
    m4 = _segment_sums(d2 * d2, off) / n
    pos = seg >= 0
    change = np.concatenate(([0], np.cumsum(pos[1:] != pos[:-1])))
    zc = change[off[1:] - 1] - change[off[:-1]]  # sign changes inside each hit only
    rms = np.sqrt(sq / n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "openae_peak_amplitude_V": peak,
            "openae_energy_V2s": sq / fs,
            "openae_rms_V": rms,
            "openae_crest_factor": peak / rms,
            "openae_impulse_factor": peak / mean_abs,
            "openae_clearance_factor": peak / mean_sqrt**2,
            "openae_shape_factor": rms / mean_abs,
            "openae_skewness": np.where(n >= 3, m3 / m2**1.5, np.nan),
            "openae_kurtosis": np.where(n >= 4, m4 / m2**2, np.nan),
            "openae_zero_crossing_rate_Hz": zc * fs / n,
        }


def _taper(kind: str, m: int) -> np.ndarray:
    if kind == "hamming":
        return np.hamming(m)
    if kind == "hann":
        return np.hanning(m)
    return np.ones(m)


class _Spectral:
    """Spectral features of concatenated segments (batched FFTs by length)."""

    def __init__(self, *, fs: float, bands: tuple[tuple[float, float], ...],
                 conv: SpectrumConvention, openae: bool, rolloff: float) -> None:
        self.fs, self.bands, self.conv, self.openae, self.rolloff = (
            fs, bands, conv, openae, rolloff)

    def columns(self) -> list[str]:
        """Column names, in catalog order (OpenAE: the standard's order, partial powers last)."""
        names = ["peak_frequency_Hz", "centroid_frequency_Hz"]
        names += [band_column(lo, hi) for lo, hi in self.bands]
        if self.openae:
            names += [*OPENAE_COLUMNS, *(band_column(lo, hi, "openae_") for lo, hi in self.bands)]
        return names

    def __call__(self, seg: np.ndarray, off: np.ndarray) -> dict[str, np.ndarray]:
        k = len(off) - 1
        lengths = np.diff(off)
        nfft = self.conv.nfft
        n_use = lengths if nfft is None else np.minimum(lengths, nfft)
        sizes = (np.full(k, int(nfft)) if nfft is not None
                 else (1 << np.ceil(np.log2(np.maximum(lengths, 1))).astype(np.int64)))
        out: dict[str, np.ndarray] = {}
        for size in np.unique(sizes).tolist():
            rows = np.flatnonzero(sizes == size)
            buf = np.zeros((len(rows), size))
            for r, h in enumerate(rows.tolist()):
                m = int(n_use[h])
                buf[r, :m] = seg[off[h] : off[h] + m] * _taper(self.conv.window, m)
            X = np.fft.rfft(buf, axis=1)
            for name, v in self._group(X, size).items():
                out.setdefault(name, np.empty(k))[rows] = v
        return out

    def _group(self, X: np.ndarray, size: int) -> dict[str, np.ndarray]:
        """Features of spectra ``X`` (rows) of one FFT length."""
        fs = self.fs
        P = np.abs(X) ** 2
        f = np.fft.rfftfreq(size, d=1.0 / fs)
        total = P.sum(axis=1)
        W = P if self.conv.weighting == "power" else np.abs(X)
        out: dict[str, np.ndarray] = {}
        with np.errstate(invalid="ignore", divide="ignore"):
            out["peak_frequency_Hz"] = f[np.argmax(P, axis=1)]
            if self.conv.centroid == "mean":
                out["centroid_frequency_Hz"] = (W @ f) / W.sum(axis=1)
            else:  # first bin where the cumulated weight reaches half of the total
                cw = np.cumsum(W, axis=1)
                out["centroid_frequency_Hz"] = f[np.argmax(cw >= 0.5 * cw[:, -1:], axis=1)]
            nyquist_bin = size // 2 if size % 2 == 0 else -1
            idx = np.arange(len(f))
            for lo, hi in self.bands:
                sel = (f >= lo * 1e3) & ((f < hi * 1e3) | (
                    (idx == nyquist_bin) & (hi * 1e3 >= fs / 2 * (1 - 1e-12))))
                out[band_column(lo, hi)] = P[:, sel].sum(axis=1) / total
            if self.openae:
                out.update(self._openae(P, f, total))
        return out

    def _openae(self, P: np.ndarray, f: np.ndarray, total: np.ndarray) -> dict[str, np.ndarray]:
        """OpenAE spectral features of power spectra ``P`` (rows) at frequencies ``f``."""
        nb = P.shape[1]
        c = (P @ f) / total
        d = f[None, :] - c[:, None]
        d2 = d * d
        m2 = (P * d2).sum(axis=1) / total
        m3 = (P * d2 * d).sum(axis=1) / total
        m4 = (P * d2 * d2).sum(axis=1) / total
        p = P / total[:, None]
        ent = -np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0).sum(axis=1)
        acc = np.cumsum(P, axis=1)
        k_roll = (acc <= self.rolloff * acc[:, -1:]).sum(axis=1)  # first bin above it
        out = {
            "openae_spectral_centroid_Hz": c,
            "openae_spectral_variance_Hz2": m2,
            "openae_spectral_skewness": m3 / m2**1.5,
            "openae_spectral_kurtosis": m4 / m2**2,
            "openae_spectral_entropy": ent / np.log(nb) if nb > 1 else np.zeros(len(P)),
            "openae_spectral_flatness": np.exp(np.log(P).mean(axis=1)) / P.mean(axis=1),
            "openae_spectral_rolloff_Hz": k_roll * (self.fs / (2 * max(nb - 1, 1))),
            "openae_spectral_peak_frequency_Hz": f[np.argmax(P, axis=1)],
        }
        if nb <= 1:  # a one-bin spectrum has no frequency axis: the standard's NaN
            for name in ("centroid_Hz", "variance_Hz2", "skewness", "kurtosis", "rolloff_Hz",
                         "peak_frequency_Hz"):
                out[f"openae_spectral_{name}"] = np.full(len(P), np.nan)
        nyq = self.fs / 2
        for lo, hi in self.bands:  # the standard's bins: round(f / Δf), [lo, hi)
            b = [int(np.floor((nb - 1) * min(v * 1e3, nyq) / nyq + 0.5)) for v in (lo, hi)]
            out[band_column(lo, hi, "openae_")] = P[:, b[0]:b[1]].sum(axis=1) / total
        return out
