"""Tests of aeproc.analysis.spectra and aeproc.analysis.sensor_response against closed forms and
naive sums."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from obspy import Stream, Trace, UTCDateTime

from aeproc.analysis.spectra import (
    DB_REF_MV_PER_BAR,
    ObspyResponse,
    PazResponse,
    TableResponse,
    average_spectrum,
    catalog_spectra,
    correct_response,
    event_spectra,
    spectral_peaks,
    trace_spectra,
    window_gains,
)
from aeproc.core.errors import AeprocError

FS = 1e6


def _tones(n_total, freqs, amps, phases, fs=FS):
    t = np.arange(n_total) / fs
    parts = zip(freqs, amps, phases, strict=True)
    return sum(a * np.cos(2 * np.pi * f * t + p) for f, a, p in parts)


@pytest.mark.parametrize("window", ["hamming", "hann", "blackman", "boxcar", "flattop"])
@pytest.mark.parametrize(("n", "nfft"), [(1000, 1000), (1000, 4000), (2000, 2000)])
def test_bin_centred_tones_read_their_amplitude(window, n, nfft):
    # tones on bins of nfft and at least 10 bins apart: the coherent gain Σw makes each read a
    freqs = np.array([50, 120, 300]) * FS / nfft * (nfft // 1000)
    amps = [1.0, 0.25, 2.0]
    x = _tones(10_000, freqs, amps, [0.3, 1.1, -2.0])
    f, a = event_spectra(x, [500, 3000, 7000], fs=FS, n_samples=n, nfft=nfft, window=window,
                         detrend="none")
    k = np.round(freqs / (FS / nfft)).astype(int)
    # 1e-9 for boxcar (exact orthogonality of DFT bins over whole periods); the other windows
    # leak the other tones through far sidelobes (≤ -100 dB for ≥ 10 bins away with flattop /
    # blackman, Hamming ~ -60 dB here): 2e-3 relative bounds the worst (Hamming) case.
    tol = 1e-9 if window == "boxcar" else 2e-3
    np.testing.assert_allclose(a[:, k], np.tile(amps, (3, 1)), rtol=tol)
    np.testing.assert_allclose(f[k], freqs, rtol=1e-12)  # rfftfreq grid


def test_off_bin_tones_found_within_one_bin_with_amplitude(rng):
    n, nfft = 1024, 8192
    freqs = rng.uniform(30e3, 400e3, 4)
    freqs.sort()
    freqs[1:] = np.maximum(freqs[1:], freqs[:-1] + 20e3)  # well separated (≥ 20 main-lobe widths)
    amps = rng.uniform(0.5, 2.0, 4)
    x = _tones(4096, freqs, amps, rng.uniform(0, 2 * np.pi, 4))
    f, a = event_spectra(x, [1000], fs=FS, n_samples=n, nfft=nfft)
    peaks = spectral_peaks(f, a[0], min_prominence_dB=20.0, max_peaks=4)
    df = FS / nfft
    assert np.all(np.abs(peaks.frequency_Hz.to_numpy() - freqs) <= df)  # within one bin
    # 0.05 bin: the log-parabola vertex of a Hamming main lobe is biased by < 0.02 bin at 8x padding
    assert np.all(np.abs(peaks.frequency_interp_Hz.to_numpy() - freqs) <= 0.05 * df)
    # 0.5 %: scalloping at ≤ 1/16 of an unpadded bin is 0.03 dB = 0.35 %, sidelobes -43 dB
    np.testing.assert_allclose(peaks.amplitude.to_numpy(), amps, rtol=5e-3)


def test_matches_a_naive_dft_and_is_batch_independent(rng):
    x = rng.normal(size=5000)
    x0 = x.copy()
    on = np.array([100, 1234, 4000])
    n, nfft, pre = 500, 777, 40  # odd nfft: no Nyquist bin
    kw = dict(fs=FS, n_samples=n, pretrigger_samples=pre, nfft=nfft)
    _, a = event_spectra(x, on, **kw, batch_size=2)
    _, a1 = event_spectra(x, on, **kw, batch_size=1)
    np.testing.assert_array_equal(a, a1)  # batching only changes the loop, not the arithmetic
    w = 0.54 - 0.46 * np.cos(2 * np.pi * np.arange(n) / n)  # periodic Hamming, by its formula
    for row, o in zip(a, on, strict=True):
        seg = x[o - pre : o - pre + n]
        seg = (seg - seg.mean()) * w
        k = np.arange(nfft // 2 + 1)
        dft = np.exp(-2j * np.pi * np.outer(k, np.arange(n)) / nfft) @ seg  # direct sum
        c = np.where(k == 0, 1.0, 2.0)
        # round-off of two summation orders
        np.testing.assert_allclose(row, c * np.abs(dft) / w.sum(), rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(x, x0)  # input untouched (detrend works on a copy)


@pytest.mark.parametrize(("n", "nfft"), [(256, 256), (256, 1024), (300, 301)])
def test_parseval_with_the_window(rng, n, nfft):
    x = rng.normal(size=2000) + 0.3
    on = np.array([0, 700, 1500])
    f, a = event_spectra(x, on, fs=FS, n_samples=n, nfft=nfft, scaling="density", detrend="none")
    _, w_sum2 = window_gains("hamming", n)
    w = np.hamming(n + 1)[:-1]  # periodic Hamming
    for row, o in zip(a, on, strict=True):
        lhs = np.sum(row**2) * (f[1] - f[0])  # ∫ ASD² df
        rhs = np.sum((w * x[o : o + n]) ** 2) / w_sum2  # window-weighted mean square
        assert lhs == pytest.approx(rhs, rel=1e-12)  # exact identity, round-off only


def test_density_of_white_noise_is_independent_of_length(rng):
    sigma = 0.2
    x = rng.normal(scale=sigma, size=400_000)
    levels = []
    for n in (256, 2048):
        on = np.arange(0, 390_000, 4096)
        _, a = event_spectra(x, on, fs=FS, n_samples=n, scaling="density")
        levels.append(np.sqrt(np.mean(a[:, 5:-5] ** 2)))
    # one-sided ASD of white noise is σ·sqrt(2/fs); ~95 frames × ≥ 118 bins average each level to
    # < 1 % statistical scatter, so 3 % is a loose bound for both lengths
    np.testing.assert_allclose(levels, sigma * np.sqrt(2 / FS), rtol=0.03)


def test_float32_stays_float32(rng):
    x = rng.normal(size=3000).astype(np.float32)
    _, a32 = event_spectra(x, [10, 500], fs=FS, n_samples=1000)
    _, a64 = event_spectra(x.astype(np.float64), [10, 500], fs=FS, n_samples=1000)
    assert a32.dtype == np.float32
    # single-precision FFT round-off: ~ ε32·log2(nfft) ≈ 6e-7 of the largest bin (measured
    # 1.3e-7); was rtol 1e-3 + atol 1e-5, up to 1000x looser than float32 allows
    np.testing.assert_allclose(a32, a64, rtol=0, atol=1e-6 * a64.max())


def _damped_events(rng, *, n_events=29, f_res=(54e3, 111e3), tau_s=150e-6, noise=0.01):
    n_total = 400_000
    x = rng.normal(scale=noise, size=n_total)
    onsets = np.sort(rng.choice(np.arange(1000, n_total - 5000, 6000), n_events, replace=False))
    t = np.arange(2048) / FS
    for o in onsets:
        ev = sum(rng.uniform(0.5, 1.5) * np.exp(-t / tau_s) * np.sin(2 * np.pi * f * t
                                                                     + rng.uniform(0, 6.28))
                 for f in f_res)
        x[o : o + t.size] += ev
    return x, onsets


def test_average_spectrum_recovers_known_resonances(rng):
    x, on = _damped_events(rng)
    nfft = 8192
    f, a = event_spectra(x, on, fs=FS, n_samples=2048, pretrigger_samples=100, nfft=nfft)
    avg = average_spectrum(f, a)
    assert avg.n_events == 29
    np.testing.assert_allclose(avg.mean, a.mean(axis=0), rtol=1e-12)  # plain mean
    q = avg.quantiles
    assert np.all(q[:-1] <= q[1:])  # quantiles ordered
    peaks = spectral_peaks(f, avg.mean, fmin_Hz=20e3, fmax_Hz=400e3, min_prominence_dB=6.0)
    assert len(peaks) == 2
    # one bin of nfft: the damped sinusoid's Lorentzian peaks at f·sqrt(1 - 1/(2πfτ)²)·… within
    # 0.1 % of f at Q = πfτ ≥ 25, smaller than df = 122 Hz
    np.testing.assert_allclose(peaks.frequency_Hz, [54e3, 111e3], atol=FS / nfft)


def test_power_average_is_rms():
    a = np.array([[3.0, 0.0], [4.0, 1.0]])
    avg = average_spectrum([0.0, 1.0], a, average="power", quantiles=())
    # √(mean of squares) by hand; 1e-15: two squares, a mean and a sqrt, round-off only
    np.testing.assert_allclose(avg.mean, [np.sqrt(12.5), np.sqrt(0.5)], rtol=1e-15)


# ---------------------------------------------------------------- responses


def _resonant_paz(f0=150e3, zeta=0.05, gain=1.0):
    w0 = 2 * np.pi * f0
    p = -zeta * w0 + 1j * w0 * np.sqrt(1 - zeta**2)
    return PazResponse(zeros=[0.0], poles=[p, np.conj(p)], gain=gain)


def test_paz_response_matches_obspy_paz_to_freq_resp():
    from obspy.signal.invsim import paz_to_freq_resp

    r = _resonant_paz(gain=3.0)
    nfft, dt = 1024, 1 / FS
    h_obspy, f = paz_to_freq_resp(r.poles, r.zeros, 3.0, dt, nfft, freq=True)
    np.testing.assert_allclose(r.evaluate(f), h_obspy, rtol=1e-12)  # same rational function


def test_obspy_response_wrapper_matches_paz():
    from obspy.core.inventory.response import Response

    r = _resonant_paz()
    resp = Response.from_paz(list(r.zeros), list(r.poles), stage_gain=2.0, input_units="M/S",
                             output_units="V", normalization_factor=1.0)
    f = np.array([10e3, 100e3, 150e3, 300e3])
    # from_paz: stage gain × normalisation × Π(s-z)/Π(s-p); 1e-9: evalresp round-off
    got = ObspyResponse(resp, output="VEL").evaluate(f)
    np.testing.assert_allclose(got, 2.0 * r.evaluate(f), rtol=1e-9)


def test_deconvolution_returns_the_input(rng):
    n = 8192
    spec = np.fft.rfft(rng.normal(size=n))
    spec[[0, -1]] = 0  # no 0 Hz (H(0) = 0) and no Nyquist (irfft keeps only its real part)
    x = np.fft.irfft(spec, n)
    f = np.fft.rfftfreq(n, 1 / FS)
    resp = _resonant_paz(gain=1e5)  # resonant, vanishing at 0 Hz
    y = np.fft.irfft(np.fft.rfft(x) * resp.evaluate(f), n)  # the record the sensor would give
    kw = dict(fs=FS, n_samples=n, window="boxcar", detrend="none")
    _, ax = event_spectra(x, [0], **kw)
    _, ay = event_spectra(y, [0], **kw)
    band = (f > 20e3) & (f < 450e3)  # |H| ≥ -29 dB of its peak here
    back = correct_response(f, ay, resp, water_level_dB=60.0)
    np.testing.assert_allclose(back[0, band], ax[0, band], rtol=1e-8)  # round-off of irfft/rfft
    # below the water level the gain is held at the floor, so the result is |X||H|/floor
    hm = np.abs(resp.evaluate(f))
    floor = hm.max() * 10 ** (-60 / 20)
    low = (hm < floor) & (f > 0)
    assert low.any()
    # 1e-8 as above: round-off of irfft/rfft and of the floor (measured 5e-13)
    np.testing.assert_allclose(back[0, low], ax[0, low] * hm[low] / floor, rtol=1e-8)
    # complex spectra: the phase is removed too and the waveform comes back
    xc = correct_response(f[1:-1], np.fft.rfft(y)[1:-1], resp, water_level_dB=None)
    np.testing.assert_allclose(np.fft.irfft(np.r_[0, xc, 0], n), x, atol=1e-10)  # round-off


def test_table_response_in_db_re_mv_per_bar(rng):
    paz = _resonant_paz(gain=1e-8 * 2 * np.pi * 150e3 * 0.1)  # an AE sensor, ~V/Pa
    ft = np.logspace(3, 6, 1201)  # calibration sheet: 400 points per decade
    h = paz.evaluate(ft)
    table = TableResponse(ft, 20 * np.log10(np.abs(h) / DB_REF_MV_PER_BAR),
                          reference=DB_REF_MV_PER_BAR, phase_rad=np.angle(h), unit="V/Pa")
    f = np.linspace(2e3, 9e5, 500)
    # 2e-3: linear-in-log-f interpolation error ~ h²/8·|d²H/dlogf²|, largest at the ζ = 0.05
    # resonance (whose -3 dB width is only 0.04 decade): 2.5 % at 100 points/decade, /16 at 400
    np.testing.assert_allclose(table.evaluate(f), paz.evaluate(f), rtol=2e-3)
    assert np.isnan(table.evaluate(np.array([10.0, 2e6]))).all()  # outside="nan"
    with pytest.raises(AeprocError, match="outside the response table"):
        TableResponse(ft, np.zeros_like(ft), outside="raise").evaluate(np.array([1.0]))


def test_correct_response_needs_explicit_water_level_for_zeros():
    r = PazResponse(zeros=[0.0], poles=[-1.0])
    with pytest.raises(AeprocError, match="water_level_dB"):
        correct_response([0.0, 1.0], [1.0, 1.0], r, water_level_dB=None)
    with pytest.raises(TypeError, match="water_level_dB"):
        correct_response([0.0, 1.0], [1.0, 1.0], r)  # no default: the choice is explicit


# ---------------------------------------------------------------- adapters and bad input


def _trace(x, fs=FS, tid="XX.S1..HHZ"):
    net, sta, loc, cha = tid.split(".")
    return Trace(np.asarray(x), header={"sampling_rate": fs, "network": net, "station": sta,
                                        "location": loc, "channel": cha,
                                        "starttime": UTCDateTime(2020, 1, 1)})


def test_trace_and_catalog_adapters_delegate(rng):
    x1, x2 = rng.normal(size=20_000), rng.normal(size=20_000)
    st = Stream([_trace(x1, tid="XX.A..HHZ"), _trace(x2, tid="XX.B..HHZ")])
    cat = pd.DataFrame({"trace_id": ["XX.B..HHZ", "XX.A..HHZ", "XX.B..HHZ"],
                        "onset_sample": [5000, 300, 19_000]}, index=[10, 11, 12])
    with pytest.raises(AeprocError, match=r"trace XX.B..HHZ: event 1 \(onset_sample 19000\)"):
        catalog_spectra(st, cat, window_s=2e-3, pretrigger_s=1e-4)
    with pytest.warns(UserWarning, match="dropped 1 of 2 hits"):
        out = catalog_spectra(st, cat, window_s=2e-3, pretrigger_s=1e-4, incomplete="drop")
    assert sorted(out) == ["XX.A..HHZ", "XX.B..HHZ"]
    b = out["XX.B..HHZ"]
    assert b.index.tolist() == [10]
    assert b.settings["n_samples"] == 2000
    _, ref = event_spectra(x2, [5000], fs=FS, n_samples=2000, pretrigger_samples=100)
    np.testing.assert_array_equal(b.amplitudes, ref)
    ts = trace_spectra(st[0], [300], window_s=2e-3, pretrigger_s=1e-4, scaling="density")
    assert ts.unit == "V/√Hz"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_samples": 0}, "n_samples must be an integer ≥ 1, got 0"),
        ({"n_samples": 100, "window": "kaiser"}, "Unknown window 'kaiser'"),
        ({"n_samples": 100, "scaling": "power"}, "Unknown scaling 'power'"),
        ({"n_samples": 100, "nfft": 50}, "nfft must be ≥ n_samples=100"),
        ({"n_samples": 600}, r"event 1 \(onset_sample 600\) does not leave a full window"),
        ({"n_samples": 100, "pretrigger_samples": 200}, r"event 0 \(onset_sample 100\)"),
    ],
)
def test_bad_input_messages(kwargs, match):
    with pytest.raises(ValueError, match=match):
        event_spectra(np.zeros(1000), [100, 600], fs=FS, **kwargs)


def test_empty_and_mismatched_inputs():
    with pytest.raises(AeprocError, match="catalog is empty"):
        catalog_spectra(Stream(), pd.DataFrame({"trace_id": [], "onset_sample": []}), window_s=1e-3)
    with pytest.raises(AeprocError, match="not in the stream"):
        catalog_spectra(Stream(), pd.DataFrame({"trace_id": ["X"], "onset_sample": [0]}),
                        window_s=1e-3)
    with pytest.raises(AeprocError, match="at least one event"):
        average_spectrum([0.0, 1.0], np.empty((0, 2)))
    with pytest.raises(AeprocError, match="finite and > 0 inside the search band"):
        spectral_peaks([0.0, 1.0, 2.0, 3.0], [1.0, np.nan, 1.0, 1.0])


def test_trace_spectra_refuses_fractional_onsets_and_takes_integral_floats():
    # A fractional onset sample has no frame: it used to be truncated silently to the sample
    # before (int64 cast), so the spectrum of a different frame was returned. An integral
    # float (a CSV catalog column read as float) is the same frame as its integer: exact.
    fs = 1e6
    x = np.cos(2 * np.pi * 50e3 * np.arange(5000) / fs)
    tr = Trace(x, header={"sampling_rate": fs})
    with pytest.raises(AeprocError, match=r"onsets must be integer sample indices"):
        trace_spectra(tr, [1000.5], window_s=1e-3)
    a = trace_spectra(tr, np.array([1000.0, 2000.0]), window_s=1e-3)
    b = trace_spectra(tr, np.array([1000, 2000]), window_s=1e-3)
    assert np.array_equal(a.amplitudes, b.amplitudes)
