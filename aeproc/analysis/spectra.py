# ruff: noqa: N815  (unit suffixes such as _Hz are the project convention)
"""Windowed amplitude spectra of AE events, their averages and peaks, sensor-response correction.

Two layers, as everywhere in aeproc:

- array functions count in samples: :func:`event_spectra` (batched gather + ``rfft``),
  :func:`average_spectrum`, :func:`spectral_peaks`, :func:`correct_response`;
- thin adapters take a :class:`~obspy.core.trace.Trace` or a Stream plus a catalog's
  ``onset_sample`` column and convert seconds to samples: :func:`trace_spectra`,
  :func:`catalog_spectra`.

Amplitude normalisation (so that spectra of different lengths compare)
-----------------------------------------------------------------------
The frame of one event is ``x[onset - pretrigger : onset - pretrigger + n_samples]``, the mean
removed (``detrend="constant"``), multiplied by a periodic window ``w`` (default Hamming) and
zero-padded to ``nfft``. With ``X_k = Σ_n w_n x_n e^{-2πikn/nfft}`` and the one-sided factor
``c_k = 2`` (``c_k = 1`` at 0 Hz and at Nyquist):

``scaling="amplitude"`` (unit of the trace, e.g. V)
    ``A_k = c_k |X_k| / Σw``. Dividing by the window's *coherent gain* Σw makes a tone
    ``a cos(2π f t)`` whose frequency sits on a bin read exactly ``a``, whatever ``n_samples``,
    ``nfft`` or window; off-bin tones read low by the scalloping loss (Hamming: up to 1.75 dB
    without zero padding, 0.03 dB with ``nfft = 8 n_samples``; ``benchmarks/bench_spectra.py``).
    Use it to compare resonance amplitudes between windows of different lengths.
``scaling="density"`` (unit/√Hz)
    ``A_k = sqrt(c_k / (fs Σw²)) |X_k|``, the amplitude spectral density. Broadband noise reads
    the same level whatever the length, and Parseval holds exactly:
    ``Σ_k A_k² · fs/nfft = Σ (w x)² / Σ w²`` (the window-weighted mean square).

Sensor-response correction
--------------------------
A response is an object with ``evaluate(freqs_Hz) -> complex ndarray`` (output per input unit,
e.g. V/Pa): :class:`TableResponse` (a calibration sheet in dB re a reference, interpolated
linearly in dB against log-frequency, optional phase), :class:`PazResponse` (poles and zeros in
rad/s) or :class:`ObspyResponse` (any :class:`obspy.core.inventory.response.Response`).
:func:`correct_response` divides by it with an explicit water level.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pandas as pd

from aeproc.analysis.sensor_response import (
    DB_REF_MV_PER_BAR,
    DB_REF_V_PER_M_S2,
    DB_REF_V_PER_UBAR,
    ObspyResponse,
    PazResponse,
    SensorResponse,
    TableResponse,
    correct_response,
)
from aeproc.core.errors import AeprocError
from models._checks import choice, finite_array, positive, positive_int

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Stream, Trace

__all__ = [
    "DB_REF_MV_PER_BAR",
    "DB_REF_V_PER_M_S2",
    "DB_REF_V_PER_UBAR",
    "WINDOWS",
    "AverageSpectrum",
    "EventSpectra",
    "ObspyResponse",
    "PazResponse",
    "SensorResponse",
    "TableResponse",
    "average_spectrum",
    "catalog_spectra",
    "correct_response",
    "event_spectra",
    "spectral_peaks",
    "trace_spectra",
    "window_gains",
]

Window = Literal["hamming", "hann", "blackman", "boxcar", "flattop"]
Scaling = Literal["amplitude", "density"]
WINDOWS: tuple[str, ...] = ("hamming", "hann", "blackman", "boxcar", "flattop")
SCALINGS: tuple[str, ...] = ("amplitude", "density")

# --------------------------------------------------------------------------- windows


def _window(window: str, n_samples: int) -> np.ndarray:
    from scipy.signal import get_window

    choice("window", window, WINDOWS)
    return get_window(window, n_samples, fftbins=True)  # periodic (DFT-even) window


def window_gains(window: Window, n_samples: int) -> tuple[float, float]:
    """Return the coherent gain Σw and the noise gain Σw² of a periodic window.

    Examples
    --------
    >>> window_gains("boxcar", 8)
    (8.0, 8.0)
    """
    w = _window(window, positive_int("n_samples", n_samples))
    return float(w.sum()), float(np.dot(w, w))


def _one_sided_factor(nfft: int) -> np.ndarray:
    c = np.full(nfft // 2 + 1, 2.0)
    c[0] = 1.0
    if nfft % 2 == 0:
        c[-1] = 1.0
    return c


# --------------------------------------------------------------------------- event spectra


def _frame_starts(
    onsets: Any, *, n_total: int, n_samples: int, pretrigger_samples: int
) -> np.ndarray:
    on = np.asarray(onsets)
    if on.ndim != 1:
        raise AeprocError(f"onsets must be a 1-D array of sample indices, got shape {on.shape}")
    if on.size and not np.issubdtype(on.dtype, np.integer):
        if not np.all(np.isfinite(on)) or np.any(on != np.round(on)):
            raise AeprocError("onsets must be integer sample indices (catalog column onset_sample)")
        on = on.astype(np.int64)
    starts = on.astype(np.int64) - pretrigger_samples
    bad = np.flatnonzero((starts < 0) | (starts + n_samples > n_total))
    if bad.size:
        i = int(bad[0])
        raise AeprocError(
            f"event {i} (onset_sample {int(on[i])}) does not leave a full window: the frame of "
            f"n_samples={n_samples} starting pretrigger_samples={pretrigger_samples} before the "
            f"onset needs {pretrigger_samples} ≤ onset_sample ≤ "
            f"{n_total - n_samples + pretrigger_samples} "
            f"in a record of {n_total} samples ({bad.size} of {on.size} events affected)"
        )
    return starts


def event_spectra(
    x: Any,
    onsets: Any,
    *,
    fs: float,
    n_samples: int,
    pretrigger_samples: int = 0,
    nfft: int | None = None,
    window: Window = "hamming",
    scaling: Scaling = "amplitude",
    detrend: Literal["constant", "none"] = "constant",
    batch_size: int = 64,
) -> tuple[np.ndarray, np.ndarray]:
    """Windowed one-sided amplitude spectra of many events in one record.

    Parameters
    ----------
    x : array_like, shape (n_total,)
        The continuous record (any unit; float32 stays float32).
    onsets : array_like of int, shape (n_events,)
        Onset sample of each event (a catalog's ``onset_sample``).
    fs : float
        Sampling rate in Hz.
    n_samples : int
        Frame length in samples, starting ``pretrigger_samples`` before each onset.
    pretrigger_samples : int
        Samples of the frame before the onset (≥ 0).
    nfft : int, optional
        FFT length ≥ ``n_samples`` (zero padding interpolates the spectrum, it adds no
        resolution). Default ``n_samples``.
    window : {"hamming", "hann", "blackman", "boxcar", "flattop"}
        Periodic window applied to each frame (the paper uses Hamming).
    scaling : {"amplitude", "density"}
        ``"amplitude"``: ``c_k |X_k| / Σw`` (tone amplitudes, unit of ``x``); ``"density"``:
        ``sqrt(c_k/(fs Σw²)) |X_k|`` (amplitude spectral density, unit/√Hz). See the module
        docstring.
    detrend : {"constant", "none"}
        Remove each frame's mean before windowing.
    batch_size : int
        Events transformed at once (default 64, the fastest in ``benchmarks/bench_spectra.py``).
        Memory besides the output is about ``batch_size * nfft * 24`` bytes; the result does
        not depend on it.

    Returns
    -------
    freqs_Hz : ndarray, shape (nfft // 2 + 1,)
    amplitudes : ndarray, shape (n_events, nfft // 2 + 1)

    Examples
    --------
    >>> fs, f0 = 1e6, 50e3                    # a 1 V tone on a bin of a 1000-sample frame
    >>> x = np.cos(2 * np.pi * f0 * np.arange(5000) / fs)
    >>> f, a = event_spectra(x, [1000, 2000], fs=fs, n_samples=1000)
    >>> round(float(f[a[0].argmax()])), round(float(a[0].max()), 6)
    (50000, 1.0)
    """
    import scipy.fft

    from aeproc.core._pages import release

    fs = positive("fs", fs)
    n_samples = positive_int("n_samples", n_samples)
    pretrigger_samples = positive_int("pretrigger_samples", pretrigger_samples, minimum=0)
    nfft = n_samples if nfft is None else positive_int("nfft", nfft)
    if nfft < n_samples:
        raise AeprocError(f"nfft must be ≥ n_samples={n_samples} (no truncation), got {nfft}")
    choice("scaling", scaling, SCALINGS)
    choice("detrend", detrend, ("constant", "none"))
    batch_size = positive_int("batch_size", batch_size)
    arr = np.asarray(x)
    if arr.ndim != 1:
        raise AeprocError(f"x must be a 1-D record, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        arr = arr.astype(np.float64)
    starts = _frame_starts(
        onsets, n_total=arr.size, n_samples=n_samples, pretrigger_samples=pretrigger_samples
    )
    w = _window(window, n_samples).astype(arr.dtype)
    c = _one_sided_factor(nfft)
    if scaling == "amplitude":
        scale = c / w.sum(dtype=np.float64)
    else:
        scale = np.sqrt(c / (fs * np.dot(w.astype(np.float64), w)))
    scale = scale.astype(arr.dtype)
    out = np.empty((starts.size, nfft // 2 + 1), dtype=arr.dtype)
    offsets = np.arange(n_samples)
    for lo in range(0, starts.size, batch_size):
        frames = arr[starts[lo : lo + batch_size, None] + offsets]  # gather: (batch, n_samples)
        if detrend == "constant":
            frames = frames - frames.mean(axis=1, keepdims=True)
        spec = scipy.fft.rfft(frames * w, n=nfft, axis=1)
        out[lo : lo + batch_size] = np.abs(spec) * scale
        release(x)  # a memory-mapped record: this batch's pages are not kept
    freqs = np.fft.rfftfreq(nfft, d=1.0 / fs)
    return freqs, out


# --------------------------------------------------------------------------- averages, peaks


@dataclass(frozen=True, eq=False)
class AverageSpectrum:
    """Average of many event spectra with its spread.

    Attributes
    ----------
    freqs_Hz : ndarray
    mean : ndarray
        Mean amplitude per bin (``average="amplitude"``), or the RMS ``sqrt(mean(A²))``
        (``average="power"``).
    std : ndarray
        Sample standard deviation (ddof=1) of the amplitudes per bin (0 for one event).
    sem : ndarray
        ``std / sqrt(n_events)``.
    quantile_levels : tuple of float
    quantiles : ndarray, shape (len(quantile_levels), n_freqs)
    n_events : int
    average : str
    """

    freqs_Hz: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    sem: np.ndarray
    quantile_levels: tuple[float, ...]
    quantiles: np.ndarray
    n_events: int
    average: str


def average_spectrum(
    freqs_Hz: Any,
    amplitudes: Any,
    *,
    average: Literal["amplitude", "power"] = "amplitude",
    quantiles: Sequence[float] = (0.05, 0.25, 0.5, 0.75, 0.95),
) -> AverageSpectrum:
    """Average event spectra (the paper's Fig. 8 averages 29 events per sensor).

    Parameters
    ----------
    freqs_Hz : array_like, shape (n_freqs,)
    amplitudes : array_like, shape (n_events, n_freqs)
        Spectra from :func:`event_spectra` (same ``n_samples``, ``nfft``, window, scaling).
    average : {"amplitude", "power"}
        ``"amplitude"``: arithmetic mean of the amplitudes (the paper's average);
        ``"power"``: ``sqrt(mean(A²))``, unbiased for the power of stationary noise.
    quantiles : sequence of float in [0, 1]
        Quantile levels of the amplitudes per bin.

    Examples
    --------
    >>> avg = average_spectrum([0.0, 1.0], [[1.0, 2.0], [3.0, 4.0]])
    >>> avg.mean.tolist(), avg.n_events
    ([2.0, 3.0], 2)
    """
    f = finite_array("freqs_Hz", freqs_Hz, ndim=1)
    a = np.asarray(amplitudes, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != f.size:
        raise AeprocError(
            f"amplitudes must have shape (n_events, {f.size}) to match freqs_Hz, got {a.shape}"
        )
    if a.shape[0] == 0:
        raise AeprocError("average_spectrum needs at least one event spectrum, got 0")
    choice("average", average, ("amplitude", "power"))
    q = tuple(float(v) for v in quantiles)
    if any(not 0.0 <= v <= 1.0 for v in q):
        raise AeprocError(f"quantiles must lie in [0, 1], got {q}")
    n = a.shape[0]
    mean = a.mean(axis=0) if average == "amplitude" else np.sqrt(np.mean(a * a, axis=0))
    std = a.std(axis=0, ddof=1) if n > 1 else np.zeros(f.size)
    qs = np.quantile(a, q, axis=0) if q else np.empty((0, f.size))
    return AverageSpectrum(f, mean, std, std / np.sqrt(n), q, qs, n, average)


def spectral_peaks(
    freqs_Hz: Any,
    amplitude: Any,
    *,
    min_prominence_dB: float = 3.0,
    fmin_Hz: float | None = None,
    fmax_Hz: float | None = None,
    min_distance_Hz: float | None = None,
    max_peaks: int | None = None,
) -> pd.DataFrame:
    """Local peaks of a spectrum with their prominence (:func:`scipy.signal.find_peaks`).

    Peaks are sought on ``20 log10(amplitude)``: AE spectra fall by decades across the band
    (the paper's Fig. 8), so a prominence in dB ranks a resonance on the decaying trend by how
    far it stands out locally, not by the absolute level at low frequency.

    Parameters
    ----------
    freqs_Hz, amplitude : array_like, shape (n_freqs,)
        A spectrum (e.g. ``AverageSpectrum.mean``); amplitudes > 0 within the band.
    min_prominence_dB : float
        Minimum prominence in dB.
    fmin_Hz, fmax_Hz : float, optional
        Search band (inclusive); default the whole spectrum.
    min_distance_Hz : float, optional
        Minimum distance between peaks (``find_peaks(distance=...)`` in bins).
    max_peaks : int, optional
        Keep only the most prominent peaks.

    Returns
    -------
    DataFrame
        One row per peak, by frequency: ``frequency_Hz`` (bin), ``frequency_interp_Hz``
        (parabola through the three dB values around the bin; sub-bin), ``amplitude``,
        ``amplitude_dB``, ``prominence_dB``, ``width_Hz`` (at half the prominence).

    Examples
    --------
    >>> f = np.arange(10.0)
    >>> spectral_peaks(f, [1, 1, 1, 4, 1, 1, 1, 1, 1, 1]).frequency_Hz.tolist()
    [3.0]
    """
    from scipy.signal import find_peaks

    f = finite_array("freqs_Hz", freqs_Hz, ndim=1)
    a = np.asarray(amplitude, dtype=np.float64)
    if a.shape != f.shape:
        raise AeprocError(f"amplitude must have the shape of freqs_Hz {f.shape}, got {a.shape}")
    positive("min_prominence_dB", min_prominence_dB, allow_zero=True)
    lo = -np.inf if fmin_Hz is None else float(fmin_Hz)
    hi = np.inf if fmax_Hz is None else float(fmax_Hz)
    band = np.flatnonzero((f >= lo) & (f <= hi))
    if band.size < 3:
        raise AeprocError(f"the band [{fmin_Hz}, {fmax_Hz}] Hz holds {band.size} bins; need ≥ 3")
    ab = a[band]
    if not np.all(np.isfinite(ab)) or np.any(ab <= 0):
        raise AeprocError(
            "amplitude must be finite and > 0 inside the search band (a response correction "
            "outside its table gives NaN: restrict fmin_Hz/fmax_Hz to the table's range)"
        )
    db = 20 * np.log10(ab)
    df_bin = float(np.median(np.diff(f))) if f.size > 1 else 1.0
    distance = None
    if min_distance_Hz is not None:
        distance = max(1, round(positive("min_distance_Hz", min_distance_Hz) / df_bin))
    idx, props = find_peaks(db, prominence=min_prominence_dB, distance=distance, wlen=None)
    if max_peaks is not None and idx.size > positive_int("max_peaks", max_peaks):
        keep = np.sort(np.argsort(props["prominences"])[::-1][:max_peaks])
        idx = idx[keep]
        props = {k: v[keep] for k, v in props.items()}
    from scipy.signal import peak_widths

    widths = peak_widths(db, idx, rel_height=0.5, prominence_data=(
        props["prominences"], props["left_bases"], props["right_bases"]))[0]
    # parabolic interpolation of the dB values: offset in bins of the vertex
    ym, y0, yp = db[idx - 1], db[idx], db[idx + 1]
    den = ym - 2 * y0 + yp
    delta = np.where(den != 0, 0.5 * (ym - yp) / np.where(den != 0, den, 1.0), 0.0)
    fb = f[band]
    return pd.DataFrame(
        {
            "frequency_Hz": fb[idx],
            "frequency_interp_Hz": fb[idx] + delta * df_bin,
            "amplitude": ab[idx],
            "amplitude_dB": y0,
            "prominence_dB": props["prominences"],
            "width_Hz": widths * df_bin,
        }
    )


# --------------------------------------------------------------------------- Trace/Stream adapters


@dataclass(frozen=True, eq=False)
class EventSpectra:
    """Spectra of the events of one trace, with what is needed to label them.

    Attributes
    ----------
    trace_id : str
    freqs_Hz : ndarray, shape (n_freqs,)
    amplitudes : ndarray, shape (n_events, n_freqs)
    onset_sample : ndarray of int64
    index : ndarray
        Catalog index labels of the rows (positions for :func:`trace_spectra`).
    unit : str
        ``"<trace unit>"`` (amplitude) or ``"<trace unit>/√Hz"`` (density).
    settings : dict
        ``n_samples``, ``pretrigger_samples``, ``nfft``, ``window``, ``scaling``, ``detrend``,
        ``fs``.
    """

    trace_id: str
    freqs_Hz: np.ndarray
    amplitudes: np.ndarray
    onset_sample: np.ndarray
    index: np.ndarray
    unit: str
    settings: Mapping[str, Any] = field(default_factory=dict)

    def average(self, **kwargs: Any) -> AverageSpectrum:
        """:func:`average_spectrum` of these spectra."""
        return average_spectrum(self.freqs_Hz, self.amplitudes, **kwargs)


def trace_spectra(
    trace: Trace,
    onset_sample: Any,
    *,
    window_s: float,
    pretrigger_s: float = 0.0,
    nfft: int | None = None,
    window: Window = "hamming",
    scaling: Scaling = "amplitude",
    detrend: Literal["constant", "none"] = "constant",
    batch_size: int = 64,
    index: Any = None,
) -> EventSpectra:
    """:func:`event_spectra` of one Trace; seconds become samples (rounded).

    ``window_s`` is the frame length, ``pretrigger_s`` the part of it before the onset.
    """
    fs = float(trace.stats.sampling_rate)
    n = round(positive("window_s", window_s) * fs)
    pre = round(positive("pretrigger_s", pretrigger_s, allow_zero=True) * fs)
    if n < 1:
        raise AeprocError(f"window_s={window_s} is shorter than one sample at {fs:g} Hz")
    on = np.asarray(onset_sample)  # event_spectra refuses fractional onsets (no silent cut)
    try:
        freqs, amps = event_spectra(
            trace.data, on, fs=fs, n_samples=n, pretrigger_samples=pre, nfft=nfft,
            window=window, scaling=scaling, detrend=detrend, batch_size=batch_size,
        )
    except AeprocError as exc:
        raise AeprocError(f"trace {trace.id}: {exc}") from None
    aeproc_stats = trace.stats.get("aeproc", {}) or {}
    unit = str(aeproc_stats.get("unit", "V"))
    settings = {"n_samples": n, "pretrigger_samples": pre, "nfft": nfft or n, "window": window,
                "scaling": scaling, "detrend": detrend, "fs": fs}
    return EventSpectra(
        trace.id, freqs, amps, on.astype(np.int64),  # integral (event_spectra checked)
        np.arange(on.size) if index is None else np.asarray(index),
        unit if scaling == "amplitude" else f"{unit}/√Hz", settings,
    )


def catalog_spectra(
    stream: Stream,
    catalog: pd.DataFrame,
    *,
    window_s: float,
    pretrigger_s: float = 0.0,
    incomplete: Literal["raise", "drop"] = "raise",
    **kwargs: Any,
) -> dict[str, EventSpectra]:
    """Spectra of every catalog hit, grouped by ``trace_id`` (matched to ``trace.id``).

    Parameters
    ----------
    stream : Stream
        The recording the catalog was detected on (one trace per id).
    catalog : DataFrame
        Needs columns ``trace_id`` and ``onset_sample``.
    window_s, pretrigger_s
        Frame length and its part before the onset, in seconds.
    incomplete : {"raise", "drop"}
        What to do with hits whose frame runs past either end of the trace: raise (default),
        or drop them with a warning saying how many.
    **kwargs
        ``nfft``, ``window``, ``scaling``, ``detrend``, ``batch_size`` for :func:`event_spectra`.
    """
    import warnings

    choice("incomplete", incomplete, ("raise", "drop"))
    missing = {"trace_id", "onset_sample"} - set(catalog.columns)
    if missing:
        raise AeprocError(f"catalog lacks column(s) {sorted(missing)} needed for spectra")
    if len(catalog) == 0:
        raise AeprocError("the catalog is empty: no event spectra to compute")
    traces = {tr.id: tr for tr in stream}
    out: dict[str, EventSpectra] = {}
    for tid, rows in catalog.groupby("trace_id", sort=True):
        if tid not in traces:
            raise AeprocError(f"catalog trace_id {tid!r} is not in the stream ({sorted(traces)})")
        tr = traces[tid]
        fs = float(tr.stats.sampling_rate)
        on = rows["onset_sample"].to_numpy(dtype=np.int64)
        if incomplete == "drop":
            n, pre = round(window_s * fs), round(pretrigger_s * fs)
            ok = (on - pre >= 0) & (on - pre + n <= tr.stats.npts)
            if not ok.all():
                warnings.warn(
                    f"trace {tid}: dropped {int((~ok).sum())} of {ok.size} hits whose "
                    f"{window_s} s frame runs past the record", stacklevel=2,
                )
            rows, on = rows[ok], on[ok]
            if on.size == 0:
                continue
        out[str(tid)] = trace_spectra(
            tr, on, window_s=window_s, pretrigger_s=pretrigger_s, index=rows.index.to_numpy(),
            **kwargs,
        )
    return out
