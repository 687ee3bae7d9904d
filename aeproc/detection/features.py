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

A hit's features depend only on its own samples and the settings, not on the other hits
measured with it: the sums are compiled per-hit passes in sample order and per-row passes
over its spectrum in bin order (:mod:`aeproc.detection._feature_kernels`), and the spectra
of a batch are one batched ``scipy.fft.rfft`` per FFT length whose rows are independent.
Any split of the hits into calls or batches gives the same bits.
"""

from __future__ import annotations

import functools
import itertools
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from aeproc.core.errors import AeprocError
from aeproc.detection.blocks import read_block
from aeproc.detection.hits import HitWindows, amplitude_dBAE, check_fs
from aeproc.settings.detection import DEFAULT_BAND_FRACTIONS, Features

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["OPENAE_COLUMNS", "SPECTRUM_CONVENTIONS", "SpectrumConvention", "band_column",
           "default_bands", "feature_batches", "hit_feature_columns", "hit_features",
           "spectrum_convention", "trace_bands"]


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
        band = f"sensor band ({sensor_band_kHz[0]:g}, {sensor_band_kHz[1]:g}) kHz"
        if lo >= nyq_kHz:
            raise AeprocError(f"{band} lies above the Nyquist frequency {nyq_kHz:g} kHz "
                              f"(fs = {fs:g} Hz)")
        raise AeprocError(f"{band} is empty or has a negative edge: it needs "
                          "0 ≤ low < high (kHz)")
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
        # a later hit's pretrigger may reach before this one's (windows out of order)
        yield k0, k1, min(lo, int(lo_all[k0:k1].min())), int(hi_all[k1 - 1])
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

    A hit's features depend only on its own samples and the settings, not on the batch it
    is measured in (every sum is the hit's own, in sample or bin order, and every FFT row is
    the hit's own spectrum; ``tests/aeproc/detection/test_features_batches.py``), so any
    split of the hits gives the rows of the whole call bit for bit. The batches are where a
    call reads the record (a bounded block each): a catalog measured a part at a time may
    follow them to read each sample once.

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


def _check(windows: HitWindows, threshold_V: float | None, name: str, n_x: int) -> None:
    if threshold_V is not None and not (np.isfinite(threshold_V) and threshold_V > 0):
        raise AeprocError(f"threshold_V must be finite and > 0, got {threshold_V!r}")
    if np.any(windows.end < windows.trigger) or np.any(windows.peak < windows.trigger) or np.any(
        windows.peak > windows.end
    ):
        raise AeprocError(f"hit windows of {name} must satisfy trigger ≤ peak ≤ end")
    if len(windows) and (windows.start.min() < 0 or windows.trigger.min() < 0
                         or windows.end.max() >= n_x):
        raise AeprocError(f"hit windows of {name} must lie within its {n_x} samples "
                          f"(0 ≤ start, trigger and end < {n_x})")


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
    import pandas as pd

    return pd.DataFrame(hit_feature_columns(
        x, windows, fs=fs, threshold_V=threshold_V, gain_dB=gain_dB, features=features,
        batch_samples=batch_samples, name=name, **options))


def hit_feature_columns(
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
) -> dict[str, np.ndarray]:
    """:func:`hit_features` as a dict of column arrays, in the same order (no pandas)."""
    fs = check_fs(fs)
    base = Features() if features is None else features
    if not isinstance(base, Features):  # before with_options: a str has none
        raise AeprocError(f"features must be an aeproc.settings.Features, got "
                          f"{type(features).__name__}")
    feat = base.with_options(**options)
    bands = trace_bands(feat, fs, name=name)
    conv = spectrum_convention(feat)
    n_x = len(x)
    _check(windows, threshold_V, name, n_x)
    spec = _Spectral(fs=fs, bands=bands, conv=conv, openae=feat.openae,
                     rolloff=feat.rolloff_fraction)
    spec_start = windows.start if conv.origin == "start" else windows.trigger
    need_end = _need_end(windows, conv, n_x)
    parts: list[dict[str, np.ndarray]] = []
    for k0, k1, lo, hi in _batches(windows, int(batch_samples), need_end):
        block = read_block(x, lo, hi, name=name)  # as stored: the kernels widen per sample
        if not block.dtype.isnative:  # numba reads native byte order only
            block = block.astype(block.dtype.newbyteorder("="))
        s = windows.trigger[k0:k1] - lo
        e = windows.end[k0:k1] - lo
        out = _time_features(block, s, e, windows.peak[k0:k1] - lo,
                             windows.start[k0:k1] - lo, fs=fs, threshold_V=threshold_V)
        if conv.origin == "trigger" and not conv.fixed_length:
            a, b = s, e + 1
        else:  # from the origin: the hit, or nfft samples up to the record's end
            a = spec_start[k0:k1] - lo
            b = np.minimum(a + conv.nfft, n_x - lo) if conv.fixed_length else e + 1
        out.update(spec(block, a, b - a))
        if feat.openae:
            out.update(_openae_time(block, s, e, fs=fs))
        parts.append(out)
    return _columns(windows, parts, fs=fs, gain_dB=gain_dB, spec=spec)


def _time_features(block: np.ndarray, s: np.ndarray, e: np.ndarray, p: np.ndarray,
                   st: np.ndarray, *, fs: float, threshold_V: float | None
                   ) -> dict[str, np.ndarray]:
    """Amplitude, V·s, energy, noise RMS and counts of the hits of one batch (one compiled
    pass over each hit's samples as stored; every hit's sums its own, in sample order)."""
    from aeproc.detection import _feature_kernels as fk

    k = len(s)
    sums = np.empty((k, fk.N_T))
    counts = np.full((k, 2), -1, dtype=np.int64)
    thr = np.nan if threshold_V is None else float(threshold_V)
    fk.time_features(block, s, e, p, st, thr, sums, counts)
    pre_len = s - st
    with np.errstate(invalid="ignore", divide="ignore"):
        noise = np.where(pre_len > 0, np.sqrt(sums[:, fk.T_PRE] / np.maximum(pre_len, 1)),
                         np.nan)
    return {"amplitude_V": sums[:, fk.T_AMP], "signal_strength_Vs": sums[:, fk.T_ABS] / fs,
            "energy_V2s": sums[:, fk.T_SQ] / fs, "noise_rms_V": noise,
            "counts": counts[:, 0].copy(), "counts_to_peak": counts[:, 1].copy()}


def _columns(windows: HitWindows, parts: list[dict[str, np.ndarray]], *, fs: float,
             gain_dB: float, spec: _Spectral) -> dict[str, np.ndarray]:
    """The features of all batches as one column per feature, in the catalog's order."""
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
    return cols


def _openae_time(block: np.ndarray, s: np.ndarray, e: np.ndarray, *, fs: float
                 ) -> dict[str, np.ndarray]:
    """The OpenAE time-domain features of each hit (float64; definitions in OPENAE_COLUMNS)."""
    from aeproc.detection import _feature_kernels as fk

    n = e - s + 1
    o = np.empty((len(s), fk.N_O))
    fk.openae_time(block, s, e, o)
    peak, sq = o[:, fk.O_PEAK], o[:, fk.O_SQ]
    mean_abs, mean_sqrt = o[:, fk.O_ABS] / n, o[:, fk.O_SQRT] / n
    m2, m3, m4 = o[:, fk.O_M2] / n, o[:, fk.O_M3] / n, o[:, fk.O_M4] / n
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
            "openae_zero_crossing_rate_Hz": o[:, fk.O_ZC] * fs / n,
        }


#: Taper samples kept between batches (hit lengths recur); started afresh above this.
_TAPER_POOL_SAMPLES = 1 << 22
#: Samples of one FFT call (rows × length): a buffer that stays in the CPU cache.
_FFT_CALL_SAMPLES = 1 << 18


class _Spectral:
    """Spectral features of the hits of a batch: per FFT length, the tapered rows filled
    into a reused buffer (compiled), one batched ``scipy.fft.rfft`` per buffer (``workers``:
    scipy's default, set with ``scipy.fft.set_workers``) and compiled per-row sums.

    Every row is a hit's own spectrum (pocketfft transforms rows independently) and every
    sum is over that row alone, in bin order, so a hit's features do not depend on the
    other hits in its batch.
    """

    def __init__(self, *, fs: float, bands: tuple[tuple[float, float], ...],
                 conv: SpectrumConvention, openae: bool, rolloff: float) -> None:
        self.fs, self.bands, self.conv, self.openae, self.rolloff = (
            fs, bands, conv, openae, rolloff)
        self._tapers = None if conv.window == "boxcar" else _taper_pool(conv.window)

    def columns(self) -> list[str]:
        """Column names, in catalog order (OpenAE: the standard's order, partial powers last)."""
        names = ["peak_frequency_Hz", "centroid_frequency_Hz"]
        names += [band_column(lo, hi) for lo, hi in self.bands]
        if self.openae:
            names += [*OPENAE_COLUMNS, *(band_column(lo, hi, "openae_") for lo, hi in self.bands)]
        return names

    def __call__(self, block: np.ndarray, a: np.ndarray, lengths: np.ndarray
                 ) -> dict[str, np.ndarray]:
        """Features of the spectra of ``block[a[k]:a[k] + lengths[k]]`` (at most ``nfft``)."""
        k = len(a)
        nfft = self.conv.nfft
        n_use = lengths if nfft is None else np.minimum(lengths, nfft)
        sizes = (np.full(k, int(nfft)) if nfft is not None
                 else (1 << np.ceil(np.log2(np.maximum(lengths, 1))).astype(np.int64)))
        out = {name: np.empty(k) for name in self.columns()}
        for size in np.unique(sizes).tolist():
            rows = np.flatnonzero(sizes == size)
            step = max(1, _FFT_CALL_SAMPLES // size)
            for r0 in range(0, len(rows), step):
                sel = rows[r0 : r0 + step]
                for name, v in self._group(block, a[sel], n_use[sel], size).items():
                    out[name][sel] = v
        return out

    def _taper_rows(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pool of tapers and each row's offset in it (-1: boxcar)."""
        if self._tapers is None:
            return np.empty(0), np.full(len(m), -1, dtype=np.int64)
        return self._tapers.rows(m)

    def _grid(self, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frequencies of an rFFT of ``size`` and the bins ``[first, last + 1)`` of each band
        (the band ending at Nyquist includes it) and of each OpenAE band."""
        return _grid(float(self.fs), tuple(self.bands), int(size))

    def _group(self, block: np.ndarray, a: np.ndarray, m: np.ndarray, size: int
               ) -> dict[str, np.ndarray]:
        """Features of the rows ``block[a:a + m]`` of one FFT length (one rFFT call)."""
        import scipy.fft

        from aeproc.detection import _feature_kernels as fk

        k = len(a)
        buf = _scratch_rows(k, size)
        taper, t_off = self._taper_rows(m)
        fk.fill_rows(block, a, m, taper, t_off, buf)
        X = scipy.fft.rfft(buf, axis=1, overwrite_x=True)
        f, bands, oa = self._grid(size)
        res = np.empty((k, fk.N_S + len(bands) + (len(oa) if self.openae else 0)))
        fk.spectral_rows(X, f, bands, oa if self.openae else oa[:0],
                         self.conv.weighting == "magnitude", self.conv.centroid == "median",
                         self.openae, float(self.rolloff), res)
        total = res[:, fk.S_TOTAL]
        out: dict[str, np.ndarray] = {}
        with np.errstate(invalid="ignore", divide="ignore"):
            out["peak_frequency_Hz"] = res[:, fk.S_PEAK]
            out["centroid_frequency_Hz"] = res[:, fk.S_CENT]
            for j, (lo, hi) in enumerate(self.bands):
                out[band_column(lo, hi)] = res[:, fk.N_S + j] / total
            if self.openae:
                out.update(self._openae(res, len(f), total))
        return out

    def _openae(self, res: np.ndarray, nb: int, total: np.ndarray) -> dict[str, np.ndarray]:
        """OpenAE spectral features from the per-row sums of ``spectral_rows``."""
        from aeproc.detection import _feature_kernels as fk

        m2, m3, m4 = (res[:, c] / total for c in (fk.S_M2, fk.S_M3, fk.S_M4))
        out = {
            "openae_spectral_centroid_Hz": res[:, fk.S_OC],
            "openae_spectral_variance_Hz2": m2,
            "openae_spectral_skewness": m3 / m2**1.5,
            "openae_spectral_kurtosis": m4 / m2**2,
            "openae_spectral_entropy": (res[:, fk.S_ENT] / np.log(nb) if nb > 1
                                        else np.zeros(len(res))),
            "openae_spectral_flatness": np.exp(res[:, fk.S_LOGSUM] / nb) / (total / nb),
            "openae_spectral_rolloff_Hz": res[:, fk.S_ROLL] * (self.fs / (2 * max(nb - 1, 1))),
            "openae_spectral_peak_frequency_Hz": res[:, fk.S_PEAK],
        }
        if nb <= 1:  # a one-bin spectrum has no frequency axis: the standard's NaN
            for name in ("centroid_Hz", "variance_Hz2", "skewness", "kurtosis", "rolloff_Hz",
                         "peak_frequency_Hz"):
                out[f"openae_spectral_{name}"] = np.full(len(res), np.nan)
        nb_bands = len(self.bands)
        for j, (lo, hi) in enumerate(self.bands):
            out[band_column(lo, hi, "openae_")] = res[:, fk.N_S + nb_bands + j] / total
        return out


class _TaperPool:
    """Tapers of one kind for every length seen, one after the other in one array: shared
    by every :class:`_Spectral` of the process (every ``detect`` call, every thread), so a
    length is evaluated once, not once per call (a split record's blocks, a campaign's
    experiments, the batches of one record: hit lengths recur).

    Bounded: past ``_TAPER_POOL_SAMPLES`` (or the lengths of one batch, if more) the pool
    starts afresh in a new array. Thread-safe: the pool only grows in place past the
    samples handed out (a grown or restarted pool is a new array), so a caller's
    ``(pool, offsets)`` stay valid while other threads add lengths. A taper's values do not
    depend on where it sits in the pool (:func:`_tapers`), so the features are the same
    bits as with a pool per call.
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._lock = threading.Lock()
        self._pool, self._n = np.empty(0), 0
        self._at: dict[int, int] = {}  # length → offset in the pool

    def rows(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pool and the offset of the taper of each row length ``m``."""
        uniq, inv = np.unique(m, return_inverse=True)
        lengths = uniq.tolist()
        with self._lock:
            new = [n for n in lengths if n not in self._at]
            if new:
                need = self._n + sum(new)
                if need > max(_TAPER_POOL_SAMPLES, sum(lengths)):
                    self._pool, self._n, self._at = np.empty(0), 0, {}
                    new, need = lengths, sum(lengths)
                if need > len(self._pool):
                    grown = np.empty(max(need, 2 * len(self._pool)))
                    grown[: self._n] = self._pool[: self._n]
                    self._pool = grown
                block = _tapers(self.kind, new)
                self._pool[self._n : self._n + len(block)] = block
                for n, o in zip(new, np.cumsum([0, *new[:-1]]).tolist(), strict=True):
                    self._at[n] = self._n + o
                self._n += len(block)
            pool = self._pool
            at = np.array([self._at[n] for n in lengths], dtype=np.int64)
        return pool, at[inv.reshape(-1)]


_TAPER_POOLS: dict[str, _TaperPool] = {}
_TAPER_POOLS_LOCK = threading.Lock()


def _taper_pool(kind: str) -> _TaperPool:
    """The process's :class:`_TaperPool` of taper ``kind`` (one per window kind)."""
    with _TAPER_POOLS_LOCK:
        return _TAPER_POOLS.setdefault(kind, _TaperPool(kind))


@functools.lru_cache(maxsize=64)
def _grid(fs: float, bands: tuple[tuple[float, float], ...], size: int
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies of an rFFT of ``size`` at ``fs`` and the bins ``[first, last + 1)`` of
    each band (the band ending at Nyquist includes it) and of each OpenAE band; kept for
    the next calls with the same exact arguments (read-only arrays)."""
    f = np.fft.rfftfreq(size, d=1.0 / fs)
    nyquist_bin = size // 2 if size % 2 == 0 else -1
    idx = np.arange(len(f))
    out_bands = np.zeros((len(bands), 2), dtype=np.int64)
    for j, (lo, hi) in enumerate(bands):
        sel = np.flatnonzero((f >= lo * 1e3) & ((f < hi * 1e3) | (
            (idx == nyquist_bin) & (hi * 1e3 >= fs / 2 * (1 - 1e-12)))))
        if len(sel):  # contiguous: f increases
            out_bands[j] = sel[0], sel[-1] + 1
    nb, nyq = len(f), fs / 2
    oa = np.array([[int(np.floor((nb - 1) * min(v * 1e3, nyq) / nyq + 0.5)) for v in (lo, hi)]
                   for lo, hi in bands], dtype=np.int64).reshape(-1, 2)
    oa = np.clip(oa, 0, nb)
    oa[:, 1] = np.maximum(oa[:, 1], oa[:, 0])  # the standard's bins: round(f / Δf), [lo, hi)
    for arr in (f, out_bands, oa):
        arr.flags.writeable = False
    return f, out_bands, oa


#: Scratch rows of the FFT calls kept per thread up to this many samples (a larger call
#: gets its own buffer).
_SCRATCH_KEEP_SAMPLES = 2 * _FFT_CALL_SAMPLES
_scratch = threading.local()


def _scratch_rows(k: int, size: int) -> np.ndarray:
    """A ``(k, size)`` float64 scratch array (contents undefined): a view of this thread's
    kept buffer when it fits ``_SCRATCH_KEEP_SAMPLES``, so the FFT calls of every ``detect``
    call reuse one buffer instead of allocating one per call and FFT length."""
    need = k * size
    if need > _SCRATCH_KEEP_SAMPLES:
        return np.empty((k, size))
    buf = getattr(_scratch, "buf", None)
    if buf is None or len(buf) < need:
        buf = _scratch.buf = np.empty(_SCRATCH_KEEP_SAMPLES)
    return buf[:need].reshape(k, size)


def _tapers(kind: str, lengths: list[int]) -> np.ndarray:
    """``numpy.hamming(m)`` (or ``hanning``) of every length ``m``, one after the other.

    The expression is NumPy's own (``c0 + c1·cos(π·n / (m - 1))``, ``n = 1 - m, 3 - m,
    …, m - 1``), evaluated elementwise on the concatenated ``n``, so each taper equals
    NumPy's bit for bit (tested), without one call per length.
    """
    c0, c1 = (0.54, 0.46) if kind == "hamming" else (0.5, 0.5)
    m = np.asarray(lengths, dtype=np.int64)
    n = np.arange(int(m.sum()), dtype=np.float64) - np.repeat(np.cumsum(m) - m, m)
    n = 2.0 * n + np.repeat(1.0 - m, m)  # arange(1 - m, m, 2) of each length
    with np.errstate(invalid="ignore", divide="ignore"):
        v = c0 + c1 * np.cos(np.pi * n / np.repeat((m - 1).astype(np.float64), m))
    v[np.repeat(m == 1, m)] = 1.0  # numpy: ones(1)
    return v
