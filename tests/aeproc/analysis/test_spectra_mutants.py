"""Boundaries of ``aeproc/analysis/spectra.py`` that mutation testing asks for (docs/mutation.md).

References are independent of the module: closed forms of the periodic windows, the vertex of a
parabola through three points, ``statistics`` for means and deviations, and hand-built dB
spectra whose peaks, prominences and widths follow from their construction.
"""

from __future__ import annotations

import statistics
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from obspy import Stream, Trace, UTCDateTime
from obspy.core.util import AttribDict

from aeproc.analysis.spectra import (
    average_spectrum,
    catalog_spectra,
    event_spectra,
    spectral_peaks,
    trace_spectra,
    window_gains,
)
from aeproc.core.errors import AeprocError

FS = 1e6
_TRAMPOLINE = str(Path(mutmut.__file__).parent / "mutation" / "trampoline.py") if (
    mutmut := sys.modules.get("mutmut")) else "-"
DF = 1000.0  # bin spacing of the hand-built spectra (Hz): not 1, so Hz and bins differ


def _trace(x, tid="XX.A..HHZ", unit=None):
    net, sta, loc, cha = tid.split(".")
    tr = Trace(np.asarray(x), header={"sampling_rate": FS, "network": net, "station": sta,
                                      "location": loc, "channel": cha,
                                      "starttime": UTCDateTime(2020, 1, 1)})
    if unit is not None:
        tr.stats.aeproc = AttribDict({"unit": unit})
    return tr


# --------------------------------------------------------------------------- windows, frames


def test_windows_are_periodic():
    # periodic Hann of N points: w_n = 0.5 − 0.5 cos(2πn/N), Σw = N/2, Σw² = 3N/8 exactly
    # (the symmetric window would give Σw = (N − 1)/2). 1e-12: a sum of 8 cosines.
    np.testing.assert_allclose(window_gains("hann", 8), (4.0, 3.0), rtol=1e-12)
    # periodic Hamming: Σw = 0.54 N, Σw² = N (0.54² + 0.46²/2)
    np.testing.assert_allclose(window_gains("hamming", 16),
                               (0.54 * 16, 16 * (0.54**2 + 0.46**2 / 2)), rtol=1e-12)
    with pytest.raises(ValueError, match=r"^n_samples must be an integer ≥ 1, got 0$"):
        window_gains("hann", 0)


@pytest.mark.parametrize(("kwargs", "match"), [
    (dict(fs=0.0), r"^fs must be finite and > 0, got 0.0$"),
    (dict(pretrigger_samples=-1), r"^pretrigger_samples must be an integer ≥ 0, got -1$"),
    (dict(nfft=0), r"^nfft must be an integer ≥ 1, got 0$"),
    (dict(detrend="linear"), r"^Unknown detrend 'linear', must be one of: constant, none$"),
    (dict(batch_size=0), r"^batch_size must be an integer ≥ 1, got 0$"),
])
def test_every_bad_option_is_named(kwargs, match):
    kw = dict(fs=FS, n_samples=100) | kwargs
    with pytest.raises(ValueError, match=match):
        event_spectra(np.zeros(1000), [100], **kw)


def test_bad_records_and_onsets_are_named():
    with pytest.raises(AeprocError, match=r"^x must be a 1-D record, got shape \(2, 3\)$"):
        event_spectra(np.zeros((2, 3)), [0], fs=FS, n_samples=1)
    with pytest.raises(AeprocError, match=r"^onsets must be a 1-D array of sample indices, "
                                          r"got shape \(1, 2\)$"):
        event_spectra(np.zeros(100), [[1, 2]], fs=FS, n_samples=10)
    msg = r"^onsets must be integer sample indices \(catalog column onset_sample\)$"
    for bad in ([100.5], [np.nan], [np.inf]):
        with pytest.raises(AeprocError, match=msg):
            event_spectra(np.zeros(1000), bad, fs=FS, n_samples=10)
    # the bound in the message is n_total − n_samples + pretrigger_samples = 1000 − 600 + 50
    with pytest.raises(AeprocError, match=(
            r"^event 1 \(onset_sample 600\) does not leave a full window: the frame of "
            r"n_samples=600 starting pretrigger_samples=50 before the onset needs 50 ≤ "
            r"onset_sample ≤ 450 in a record of 1000 samples \(1 of 2 events affected\)$")):
        event_spectra(np.zeros(1000), [100, 600], fs=FS, n_samples=600, pretrigger_samples=50)


def test_integer_valued_float_onsets_and_integer_records(rng):
    x = rng.normal(size=3000)
    _, ref = event_spectra(x, [100, 2000], fs=FS, n_samples=512)
    _, got = event_spectra(x, np.array([100.0, 2000.0]), fs=FS, n_samples=512)
    np.testing.assert_array_equal(got, ref)  # the same frames: bit for bit
    xi = np.round(1000 * x).astype(np.int16)
    _, a_int = event_spectra(xi, [100, 2000], fs=FS, n_samples=512, window="hann")
    _, a_flt = event_spectra(xi.astype(np.float64), [100, 2000], fs=FS, n_samples=512,
                             window="hann")
    assert a_int.dtype == np.float64
    np.testing.assert_array_equal(a_int, a_flt)  # an integer record is converted first


# --------------------------------------------------------------------------- averages


def test_average_mean_std_sem_and_quantiles_against_statistics():
    a = np.array([[1.0, 2.0, 7.0], [3.0, 6.0, 7.0], [5.0, 1.0, 4.0]])
    f = np.array([0.0, 1.0, 2.0])
    avg = average_spectrum(f, a, quantiles=(0.0, 0.5, 1.0))
    cols = [list(a[:, j]) for j in range(3)]
    # 1e-12: a few float operations on small integers
    np.testing.assert_allclose(avg.mean, [statistics.fmean(c) for c in cols], rtol=1e-12)
    np.testing.assert_allclose(avg.std, [statistics.stdev(c) for c in cols], rtol=1e-12)
    np.testing.assert_allclose(avg.sem, [statistics.stdev(c) / np.sqrt(3) for c in cols],
                               rtol=1e-12)
    np.testing.assert_array_equal(avg.quantiles, [[min(c) for c in cols],
                                                  [statistics.median(c) for c in cols],
                                                  [max(c) for c in cols]])
    np.testing.assert_array_equal(avg.freqs_Hz, f)
    assert avg.quantile_levels == (0.0, 0.5, 1.0)
    assert avg.average == "amplitude"
    assert avg.n_events == 3
    two = average_spectrum(f[:2], [[1.0, 2.0], [4.0, 2.0]])  # n = 2: std = |a1 − a2| / √2
    np.testing.assert_allclose(two.std, [3 / np.sqrt(2), 0.0], rtol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # ddof=1 of one event would warn and give NaN
        one = average_spectrum(f[:2], [[1.0, 2.0]], quantiles=())
    np.testing.assert_array_equal(one.std, [0.0, 0.0])
    np.testing.assert_array_equal(one.sem, [0.0, 0.0])
    assert one.quantiles.shape == (0, 2)


def test_power_average_of_large_integers_does_not_overflow():
    # int64 2**33 squared is 2**66: the amplitudes must become float64 before A²
    avg = average_spectrum([0.0, 1.0], np.array([[2**33, 0], [2**33, 0]]), average="power")
    assert avg.mean.tolist() == [2.0**33, 0.0]
    assert avg.average == "power"


def test_event_spectra_average_is_average_spectrum(rng):
    tr = _trace(rng.normal(size=5000))
    es = trace_spectra(tr, [0, 1000, 3000], window_s=1e-3)
    got = es.average(average="power", quantiles=(0.5,))
    ref = average_spectrum(es.freqs_Hz, es.amplitudes, average="power", quantiles=(0.5,))
    np.testing.assert_array_equal(got.mean, ref.mean)
    np.testing.assert_array_equal(got.quantiles, ref.quantiles)
    assert got.average == "power"


@pytest.mark.parametrize(("args", "kwargs", "match"), [
    (([0.0, np.nan], [[1.0, 1.0]]), {}, r"^freqs_Hz holds a non-finite value at flat index 1"),
    (([[0.0, 1.0]], [[1.0, 1.0]]), {}, r"^freqs_Hz must be 1-D, got shape \(1, 2\)$"),
    (([0.0, 1.0], [1.0, 1.0]), {},
     r"^amplitudes must have shape \(n_events, 2\) to match freqs_Hz, got \(2,\)$"),
    (([0.0, 1.0], [[1.0, 1.0, 1.0]]), {},
     r"^amplitudes must have shape \(n_events, 2\) to match freqs_Hz, got \(1, 3\)$"),
    (([0.0, 1.0], np.empty((0, 2))), {},
     r"^average_spectrum needs at least one event spectrum, got 0$"),
    (([0.0, 1.0], [[1.0, 1.0]]), dict(average="rms"),
     r"^Unknown average 'rms', must be one of: amplitude, power$"),
    (([0.0, 1.0], [[1.0, 1.0]]), dict(quantiles=(0.5, 1.5)),
     r"^quantiles must lie in \[0, 1\], got \(0.5, 1.5\)$"),
    (([0.0, 1.0], [[1.0, 1.0]]), dict(quantiles=(-0.1,)),
     r"^quantiles must lie in \[0, 1\], got \(-0.1,\)$"),
])
def test_average_messages(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        average_spectrum(*args, **kwargs)


# --------------------------------------------------------------------------- peaks


def _spectrum(db):
    db = np.asarray(db, dtype=np.float64)
    return DF * np.arange(db.size), 10 ** (db / 20)


def _db():
    db = np.zeros(20)
    db[4:7] = [4.0, 10.0, 8.0]  # a peak at bin 5: prominence 10 dB (bases 0 dB)
    db[10:13] = 6.0  # a three-bin plateau: find_peaks reports its middle, bin 11
    return db


def test_peak_columns_interpolation_prominence_and_width():
    f, a = _spectrum(_db())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the flat plateau must not divide 0 by 0
        p = spectral_peaks(f, a)
    assert list(p.columns) == ["frequency_Hz", "frequency_interp_Hz", "amplitude",
                               "amplitude_dB", "prominence_dB", "width_Hz"]
    assert p.frequency_Hz.tolist() == [5 * DF, 11 * DF]
    assert p.frequency_interp_Hz.dtype == np.float64
    # the parabola through (−1, 4), (0, 10), (1, 8) is −4x² + 2x + 10: vertex at x = 0.25 bin;
    # a flat plateau has no curvature: no offset. 1e-9 relative: round-off of the dB values.
    np.testing.assert_allclose(p.frequency_interp_Hz, [5.25 * DF, 11 * DF], rtol=1e-9)
    np.testing.assert_allclose(p.amplitude, [10**0.5, 10**0.3], rtol=1e-12)
    np.testing.assert_allclose(p.amplitude_dB, [10.0, 6.0], rtol=1e-9)
    np.testing.assert_allclose(p.prominence_dB, [10.0, 6.0], rtol=1e-9)
    # half prominence (5 dB, 3 dB), linear interpolation between bins: the bin-5 peak crosses
    # 5 dB at 4 + 1/6 (4 → 10 dB) and 6 + 3/8 (8 → 0 dB); the plateau at 9.5 and 12.5
    np.testing.assert_allclose(p.width_Hz, [(6 + 3 / 8 - 4 - 1 / 6) * DF, 3.0 * DF], rtol=1e-9)


def test_band_edges_are_inclusive_and_three_bins_suffice():
    f, a = _spectrum(_db())
    # exactly bins 4, 5, 6 (4, 10, 8 dB): inside the band the prominence is 10 − 8 = 2 dB
    p = spectral_peaks(f, a, fmin_Hz=4 * DF, fmax_Hz=6 * DF, min_prominence_dB=1.0)
    assert p.frequency_Hz.tolist() == [5 * DF]
    np.testing.assert_allclose(p.prominence_dB, [2.0], rtol=1e-9)
    np.testing.assert_allclose(p.frequency_interp_Hz, [5.25 * DF], rtol=1e-9)
    assert spectral_peaks(f, a, fmin_Hz=9 * DF).frequency_Hz.tolist() == [11 * DF]
    with pytest.raises(AeprocError, match=r"^the band \[4000.0, 5000.0\] Hz holds 2 bins; "
                                          r"need ≥ 3$"):
        spectral_peaks(f, a, fmin_Hz=4 * DF, fmax_Hz=5 * DF)


def test_prominence_threshold_default_and_zero():
    db = np.zeros(12)
    db[3], db[8] = 3.5, 2.0  # prominences 3.5 and 2 dB
    f, a = _spectrum(db)
    assert spectral_peaks(f, a).frequency_Hz.tolist() == [3 * DF]  # default 3 dB
    assert spectral_peaks(f, a, min_prominence_dB=0.0).frequency_Hz.tolist() == [3 * DF, 8 * DF]
    assert spectral_peaks(f, a, max_peaks=1).frequency_Hz.tolist() == [3 * DF]
    assert spectral_peaks(f, a, min_prominence_dB=0.0, max_peaks=1).frequency_Hz.tolist() == [
        3 * DF]


def test_min_distance_in_hz_becomes_bins():
    db = np.zeros(14)
    db[5], db[8] = 10.0, 8.0  # 3 bins apart
    f, a = _spectrum(db)
    assert spectral_peaks(f, a, min_distance_Hz=3 * DF).frequency_Hz.tolist() == [5 * DF, 8 * DF]
    assert spectral_peaks(f, a, min_distance_Hz=4 * DF).frequency_Hz.tolist() == [5 * DF]
    assert spectral_peaks(f, a, min_distance_Hz=0.1 * DF).frequency_Hz.tolist() == [5 * DF,
                                                                                    8 * DF]


@pytest.mark.parametrize(("kwargs", "match"), [
    (dict(min_prominence_dB=-1.0), r"^min_prominence_dB must be finite and ≥ 0, got -1.0$"),
    (dict(min_distance_Hz=0.0), r"^min_distance_Hz must be finite and > 0, got 0.0$"),
    (dict(max_peaks=0), r"^max_peaks must be an integer ≥ 1, got 0$"),
])
def test_peak_options_are_named(kwargs, match):
    db = np.zeros(12)
    db[3], db[8] = 3.5, 2.0
    with pytest.raises(ValueError, match=match):
        spectral_peaks(*_spectrum(db), **kwargs)


def test_peak_inputs_are_named():
    f, a = _spectrum(_db())
    with pytest.raises(ValueError, match=r"^freqs_Hz must be 1-D, got shape \(1, 20\)$"):
        spectral_peaks(f[None, :], a[None, :])
    with pytest.raises(ValueError, match=r"^freqs_Hz holds a non-finite value at flat index 0"):
        spectral_peaks(np.r_[np.nan, f[1:]], a)
    with pytest.raises(AeprocError, match=r"^amplitude must have the shape of freqs_Hz \(20,\), "
                                          r"got \(19,\)$"):
        spectral_peaks(f, a[1:])
    zero = a.copy()
    zero[15] = 0.0  # log10(0) would be −inf
    with pytest.raises(AeprocError, match=(
            r"^amplitude must be finite and > 0 inside the search band \(a response correction "
            r"outside its table gives NaN: restrict fmin_Hz/fmax_Hz to the table's range\)$")):
        spectral_peaks(f, zero)


# --------------------------------------------------------------------------- Trace/Stream adapters


def test_trace_spectra_defaults_settings_and_labels(rng):
    x = rng.normal(size=5000)
    tr = _trace(x)
    es = trace_spectra(tr, np.array([0.0, 4000.0]), window_s=1e-3)  # default pretrigger 0
    f, ref = event_spectra(x, [0, 4000], fs=FS, n_samples=1000)
    np.testing.assert_array_equal(es.amplitudes, ref)
    np.testing.assert_array_equal(es.freqs_Hz, f)
    assert es.trace_id == "XX.A..HHZ"
    assert es.onset_sample.dtype == np.int64
    assert es.onset_sample.tolist() == [0, 4000]
    assert es.index.tolist() == [0, 1]
    assert es.unit == "V"
    assert es.settings == {"n_samples": 1000, "pretrigger_samples": 0, "nfft": 1000,
                           "window": "hamming", "scaling": "amplitude", "detrend": "constant",
                           "fs": FS}


def test_trace_spectra_passes_every_option_on(rng):
    x = rng.normal(size=5000)
    tr = _trace(x, unit="Pa")
    kw = dict(nfft=4096, window="hann", scaling="density", detrend="none")
    es = trace_spectra(tr, [500], window_s=2e-3, pretrigger_s=1e-4, index=[7], **kw)
    _, ref = event_spectra(x, [500], fs=FS, n_samples=2000, pretrigger_samples=100, **kw)
    np.testing.assert_array_equal(es.amplitudes, ref)
    assert es.unit == "Pa/√Hz"
    assert es.index.tolist() == [7]
    assert es.settings == {"n_samples": 2000, "pretrigger_samples": 100, "nfft": 4096,
                           "window": "hann", "scaling": "density", "detrend": "none", "fs": FS}
    assert trace_spectra(tr, [500], window_s=1e-3).unit == "Pa"


def test_a_one_sample_window_is_allowed_and_a_shorter_one_is_named(rng):
    x = rng.normal(size=100)
    es = trace_spectra(_trace(x), [10], window_s=1 / FS, detrend="none", window="boxcar")
    assert es.amplitudes.tolist() == [[abs(x[10])]]  # one sample: |x| (c_0 = 1, Σw = 1)
    with pytest.raises(AeprocError, match=r"^window_s=4e-07 is shorter than one sample at "
                                          r"1e\+06 Hz$"):
        trace_spectra(_trace(x), [10], window_s=4e-7)
    with pytest.raises(ValueError, match=r"^window_s must be finite and > 0, got 0.0$"):
        trace_spectra(_trace(x), [10], window_s=0.0)
    with pytest.raises(ValueError, match=r"^pretrigger_s must be finite and ≥ 0, got -1e-06$"):
        trace_spectra(_trace(x), [10], window_s=1e-5, pretrigger_s=-1e-6)


def test_catalog_spectra_defaults_order_and_options(rng):
    xa, xb = rng.normal(size=5000), rng.normal(size=5000)
    st = Stream([_trace(xa, "XX.A..HHZ"), _trace(xb, "XX.B..HHZ")])
    cat = pd.DataFrame({"trace_id": ["XX.B..HHZ", "XX.A..HHZ"], "onset_sample": [0, 10]})
    out = catalog_spectra(st, cat, window_s=1e-3, nfft=2048)  # default pretrigger 0
    assert list(out) == ["XX.A..HHZ", "XX.B..HHZ"]  # by trace id
    _, ref = event_spectra(xb, [0], fs=FS, n_samples=1000, nfft=2048)
    np.testing.assert_array_equal(out["XX.B..HHZ"].amplitudes, ref)


def test_dropped_hits_boundaries_message_and_caller():
    n_total, n, pre = 20_000, 2000, 100
    st = Stream([_trace(np.zeros(n_total), "XX.A..HHZ"), _trace(np.zeros(n_total), "XX.B..HHZ")])
    # on trace B: first and last onsets that leave a full frame, and one past each
    on = [pre - 1, pre, n_total - n + pre, n_total - n + pre + 1]
    cat = pd.DataFrame({"trace_id": ["XX.A..HHZ", "XX.A..HHZ"] + ["XX.B..HHZ"] * 4,
                        "onset_sample": [50, 19500, *on]})
    with pytest.warns(UserWarning, match="frame runs past the record") as rec:
        out = catalog_spectra(st, cat, window_s=n / FS, pretrigger_s=pre / FS,
                              incomplete="drop")
    msgs = [str(w.message) for w in rec]
    assert msgs == [
        "trace XX.A..HHZ: dropped 2 of 2 hits whose 0.002 s frame runs past the record",
        "trace XX.B..HHZ: dropped 2 of 4 hits whose 0.002 s frame runs past the record",
    ]
    # stacklevel: the warning points at the caller's line. Under mutmut a trampoline frame
    # sits between the caller and the function (docs/mutation.md), and is accepted instead.
    assert {w.filename for w in rec} <= {__file__, _TRAMPOLINE}
    assert list(out) == ["XX.B..HHZ"]  # a trace with every hit dropped is skipped, not the end
    assert out["XX.B..HHZ"].onset_sample.tolist() == [pre, n_total - n + pre]
    assert out["XX.B..HHZ"].index.tolist() == [3, 4]


def test_catalog_messages():
    st = Stream([_trace(np.zeros(100))])
    cat = pd.DataFrame({"trace_id": ["XX.A..HHZ"], "onset_sample": [0]})
    with pytest.raises(ValueError, match=r"^Unknown incomplete 'skip', must be one of: raise, "
                                         r"drop$"):
        catalog_spectra(st, cat, window_s=1e-5, incomplete="skip")
    with pytest.raises(AeprocError, match=r"^catalog lacks column\(s\) \['onset_sample'\] "
                                          r"needed for spectra$"):
        catalog_spectra(st, cat[["trace_id"]], window_s=1e-5)
    with pytest.raises(AeprocError, match=r"^the catalog is empty: no event spectra to compute$"):
        catalog_spectra(st, cat.iloc[:0], window_s=1e-5)
