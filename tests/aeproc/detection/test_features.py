"""Per-hit features: a naive per-hit loop as reference, closed forms and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from aeproc.core.errors import AeprocError
from aeproc.detection.features import band_column, default_bands, hit_features
from aeproc.detection.hits import HitWindows, threshold_hits
from aeproc.settings import Features

BANDS = ((0, 100), (100, 200), (200, 500))


def naive_features(x, w, fs, thr, gain_dB, bands, nfft=None):
    """Every feature by its definition, one hit at a time, plain Python/NumPy."""
    x = np.asarray(x, dtype=np.float64)
    rows = []
    for a, s, p, e in zip(w.start, w.trigger, w.peak, w.end, strict=True):
        hit = x[s : e + 1]
        amp = abs(x[p])
        cnt = sum(1 for i in range(s, e + 1) if (i == 0 or x[i - 1] < thr) and x[i] >= thr)
        c2p = sum(1 for i in range(s, p + 1) if (i == 0 or x[i - 1] < thr) and x[i] >= thr)
        dur = (e - s) / fs
        m = len(hit) if nfft is None else min(len(hit), nfft)
        size = nfft or int(2 ** np.ceil(np.log2(len(hit))))
        P = np.abs(np.fft.rfft(hit[:m] * np.hamming(m), n=size)) ** 2
        f = np.fft.rfftfreq(size, 1 / fs)
        row = {
            "amplitude_V": amp,
            "amplitude_dBAE": 20 * np.log10(amp / 1e-6) - gain_dB,
            "rise_time_s": (p - s) / fs,
            "duration_s": dur,
            "counts": cnt,
            "counts_to_peak": c2p,
            "signal_strength_Vs": sum(abs(v) for v in hit) / fs,
            "energy_V2s": sum(v * v for v in hit) / fs,
            "rms_V": np.sqrt(np.mean(hit**2)),
            "noise_rms_V": np.sqrt(np.mean(x[a:s] ** 2)) if s > a else np.nan,
            "average_frequency_Hz": cnt / dur if dur > 0 else np.nan,
            "ra_s_per_V": (p - s) / fs / amp,
            "peak_frequency_Hz": f[np.argmax(P)],
            "centroid_frequency_Hz": np.sum(f * P) / np.sum(P),
        }
        for lo, hi in bands:
            # [lo, hi), and the band that ends at Nyquist includes the Nyquist bin
            sel = (f >= lo * 1e3) & ((f < hi * 1e3) | ((f == fs / 2) & (hi * 1e3 >= fs / 2)))
            row[band_column(lo, hi)] = P[sel].sum() / P.sum()
        rows.append(row)
    return rows


def _signal(rng, n=40_000, fs=1e6, *, bursts=20, length=600, band_Hz=(50e3, 300e3)):
    """Noise with decaying tone bursts of random frequency and size."""
    x = 0.02 * rng.standard_normal(n)
    t = np.arange(length) / fs
    for k in rng.integers(0, n - length, bursts):
        f0 = rng.uniform(*band_Hz)
        x[k : k + length] += (rng.uniform(0.2, 1) * np.sin(2 * np.pi * f0 * t)
                              * np.exp(-t / 80e-6))
    return x


@pytest.mark.parametrize("nfft", [None, 256])
@pytest.mark.parametrize("batch", [1 << 22, 700])
def test_matches_naive_per_hit_loop(rng, nfft, batch):
    fs, thr = 1e6, 0.1
    x = _signal(rng)
    w = threshold_hits(x, fs=fs, threshold_V=thr, hdt_s=40e-6, pretrigger_s=50e-6, pdt_s=20e-6)
    assert len(w) >= 10
    df = hit_features(x, w, fs=fs, threshold_V=thr, gain_dB=6.0, bands_kHz=BANDS, nfft=nfft,
                      batch_samples=batch)  # fmt: skip
    ref = naive_features(x, w, fs, thr, 6.0, BANDS, nfft)
    for col in ref[0]:
        got = df[col].to_numpy()
        want = np.array([r[col] for r in ref])
        if col.startswith("counts"):
            assert got.tolist() == want.astype(int).tolist(), col
        else:
            # 1e-12: summation order (reduceat vs Python sum) and FFT round-off
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=0, err_msg=col)
    assert df.onset_sample.tolist() == w.trigger.tolist()


def test_rectangular_pulse_closed_form():
    fs, A, L = 2e6, 0.3, 400
    x = np.zeros(2000)
    x[1000 : 1000 + L] = A
    w = threshold_hits(x, fs=fs, threshold_V=0.1, hdt_s=1e-5)
    r = hit_features(x, w, fs=fs, threshold_V=0.1).iloc[0]
    assert r.signal_strength_Vs == pytest.approx(A * L / fs, rel=1e-13)  # round-off of a sum
    assert r.energy_V2s == pytest.approx(A**2 * L / fs, rel=1e-13)
    assert r.rms_V == pytest.approx(A, rel=1e-13)
    assert r.duration_s == (L - 1) / fs
    assert r.rise_time_s == 0.0  # ties keep the earliest sample
    assert r.counts == 1
    assert r.counts_to_peak == 1


def test_square_wave_counts_and_average_frequency():
    fs, period, n_periods = 1e6, 20, 50
    one = np.r_[np.ones(period // 2), -np.ones(period // 2)]
    x = np.r_[np.zeros(100), np.tile(one, n_periods), np.zeros(100)]
    w = threshold_hits(x, fs=fs, threshold_V=0.5, hdt_s=50e-6)
    r = hit_features(x, w, fs=fs, threshold_V=0.5).iloc[0]
    assert r.counts == n_periods  # one positive crossing per period
    # duration runs from the first to the last crossing: n·P - 1 samples (1e-13: one division)
    assert r.average_frequency_Hz == pytest.approx(n_periods / ((n_periods * period - 1) / fs),
                                                   rel=1e-13)


def test_tone_on_a_bin_spectral_features():
    fs, nfft = 1e6, 1024
    k = 154  # f0 = 150.39 kHz, exactly on a bin
    f0 = k * fs / nfft
    x = np.r_[np.zeros(10), np.sin(2 * np.pi * f0 * np.arange(nfft) / fs + 0.3), np.zeros(10)]
    w = HitWindows(start=[10], trigger=[10], peak=[10], end=[10 + nfft - 1])
    r = hit_features(x, w, fs=fs, threshold_V=None, bands_kHz=((140, 160), (0, 140))).iloc[0]
    assert r.peak_frequency_Hz == f0
    # Hamming main lobe is symmetric about f0: the centroid stays within a bin
    assert abs(r.centroid_frequency_Hz - f0) < fs / nfft
    assert r["partial_power_140_160kHz"] > 0.999  # Hamming side lobes are ≤ -43 dB
    assert r.counts == -1  # no threshold
    assert np.isnan(r.noise_rms_V)  # no pretrigger window


def test_noise_rms_amplitude_dbae_and_ra():
    fs = 1e6
    x = np.r_[np.tile([0.01, -0.01], 50), [0.5, -2.0, 0.3], np.zeros(50)]
    w = threshold_hits(x, fs=fs, threshold_V=0.1, hdt_s=5e-6, pretrigger_s=100e-6)
    r = hit_features(x, w, fs=fs, threshold_V=0.1, gain_dB=34.0).iloc[0]
    # 1e-13 / 1e-12 dB: a mean of 100 squares and one log10, round-off only
    assert r.noise_rms_V == pytest.approx(0.01, rel=1e-13)
    assert r.amplitude_V == 2.0
    assert r.amplitude_dBAE == pytest.approx(20 * np.log10(2.0 / 1e-6) - 34.0, abs=1e-12)
    assert r.ra_s_per_V == pytest.approx(1e-6 / 2.0, rel=1e-13)  # one division: round-off


def test_float32_input_gives_the_float64_result_of_its_values(rng):
    x = _signal(rng).astype(np.float32)
    w = threshold_hits(x, fs=1e6, threshold_V=0.1, hdt_s=40e-6)
    a = hit_features(x, w, fs=1e6, threshold_V=0.1)
    b = hit_features(x.astype(np.float64), w, fs=1e6, threshold_V=0.1)
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())  # features computed in float64


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(bands_kHz=((200, 100),)), r"band must satisfy 0 ≤ lo < hi"),
        (dict(spectrum_window="kaiser"), r"Unknown spectrum_window 'kaiser'"),
        (dict(nfft=1), r"nfft must be an integer ≥ 2"),
        (dict(threshold_V=-0.1), r"threshold_V must be finite and > 0, got -0\.1"),
    ],
)
def test_bad_options(kw, match):
    x = np.r_[np.zeros(5), np.ones(5), np.zeros(5)]
    w = HitWindows(start=[5], trigger=[5], peak=[5], end=[9])
    args = dict(fs=1.0, threshold_V=0.5)
    args.update(kw)
    with pytest.raises(AeprocError, match=match):
        hit_features(x, w, **args)


def test_inconsistent_windows_are_an_error():
    w = HitWindows(start=[0], trigger=[5], peak=[2], end=[9])
    with pytest.raises(AeprocError, match=r"trigger ≤ peak ≤ end"):
        hit_features(np.ones(20), w, fs=1.0, threshold_V=0.5)


def naive_spectral(x, w, fs, *, origin, fixed, window, nfft, weighting, centroid):
    """Peak and centroid frequency of each hit by a spectrum convention's definition."""
    x = np.asarray(x, dtype=np.float64)
    taper = {"hamming": np.hamming, "boxcar": np.ones}[window]
    out = []
    for a, s, e in zip(w.start, w.trigger, w.end, strict=True):
        first = a if origin == "start" else s
        samples = x[first : first + nfft] if fixed else x[s : e + 1]
        size = nfft or int(2 ** np.ceil(np.log2(len(samples))))
        mag = np.abs(np.fft.rfft(samples * taper(len(samples)), n=size))
        f = np.arange(size // 2 + 1) * fs / size
        wgt = mag**2 if weighting == "power" else mag
        if centroid == "mean":
            c = np.sum(f * wgt) / np.sum(wgt)
        else:  # the first bin at which the running sum reaches half of the total
            c = next(f[i] for i in range(len(f)) if wgt[: i + 1].sum() >= wgt.sum() / 2)
        out.append((f[np.argmax(mag)], c))
    return np.array(out)


@pytest.mark.parametrize(
    ("preset", "conv"),
    [
        ("vallen", dict(origin="start", fixed=True, window="hamming", nfft=4096,
                        weighting="magnitude", centroid="median")),
        ("mistras", dict(origin="trigger", fixed=False, window="boxcar", nfft=None,
                         weighting="magnitude", centroid="mean")),
        ("openae", dict(origin="trigger", fixed=False, window="boxcar", nfft=None,
                        weighting="power", centroid="mean")),
    ],
)
def test_spectrum_presets_match_their_definitions(rng, preset, conv):
    fs = 1e6
    x = _signal(rng)
    w = threshold_hits(x, fs=fs, threshold_V=0.1, hdt_s=40e-6, pretrigger_s=50e-6)
    df = hit_features(x, w, fs=fs, threshold_V=0.1, spectrum_preset=preset, batch_samples=5000)
    ref = naive_spectral(x, w, fs, **conv)
    np.testing.assert_array_equal(df.peak_frequency_Hz, ref[:, 0])  # bins: exact
    if conv["centroid"] == "median":
        np.testing.assert_array_equal(df.centroid_frequency_Hz, ref[:, 1])  # a bin: exact
    else:  # 1e-12: summation order of the weighted mean
        np.testing.assert_allclose(df.centroid_frequency_Hz, ref[:, 1], rtol=1e-12)


def test_vallen_preset_reads_past_the_hit_end_and_stops_at_the_record_end():
    fs, n = 1e6, 6000
    x = np.zeros(n)
    x[5000:5010] = 1.0  # a 10-sample hit 1000 samples before the record's end
    w = HitWindows(start=[4990], trigger=[5000], peak=[5000], end=[5009])
    r = hit_features(x, w, fs=fs, threshold_V=0.5, spectrum_preset="vallen").iloc[0]
    ref = naive_spectral(x, w, fs, origin="start", fixed=True, window="hamming", nfft=4096,
                         weighting="magnitude", centroid="median")[0]
    assert (r.peak_frequency_Hz, r.centroid_frequency_Hz) == tuple(ref)  # bins: exact


@pytest.mark.parametrize("fs", [500e3, 1e6, 2.5e6, 5e6])
def test_default_bands_split_the_band_up_to_nyquist(rng, fs):
    bands = default_bands(fs)
    assert bands[0][0] == 0
    assert bands[-1][1] == fs / 2e3
    assert [hi / lo for lo, hi in bands[1:]] == [2.0, 2.0, 2.0]  # octaves
    x = rng.standard_normal(5000)
    w = HitWindows(start=[100], trigger=[100], peak=[100], end=[4099])
    r = hit_features(x, w, fs=fs, threshold_V=None).iloc[0]
    pp = [r[band_column(lo, hi)] for lo, hi in bands]
    assert sum(pp) == pytest.approx(1.0, rel=1e-12)  # the bands cover every bin once
    assert min(pp) > 0.05  # white noise: every band holds power (≈ 1/8, 1/8, 1/4, 1/2)


def test_band_above_nyquist_is_an_error_naming_the_trace_and_its_nyquist():
    w = HitWindows(start=[5], trigger=[5], peak=[5], end=[9])
    with pytest.raises(AeprocError, match=r"band \(400, 1000\) kHz of trace XX.S1..HHZ lies "
                       r"above its Nyquist frequency 250 kHz .*within 0–250 kHz"):
        hit_features(np.ones(20), w, fs=500e3, threshold_V=0.5, name="trace XX.S1..HHZ",
                     bands_kHz=((0, 100), (400, 1000)))


def test_explicit_bands_win_over_the_default():
    w = HitWindows(start=[5], trigger=[5], peak=[5], end=[9])
    df = hit_features(np.ones(20), w, fs=1e6, threshold_V=0.5,
                      features=Features(bands_kHz=((0, 50), (50, 500))))
    assert [c for c in df if c.startswith("partial_power")] == [
        "partial_power_0_50kHz", "partial_power_50_500kHz"]


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(spectrum_preset="kistler"), r"Unknown spectrum_preset 'kistler', must be one of: "
                                          r"aeproc, vallen, mistras, openae"),
        (dict(openae="yes"), r"openae must be true or false, got 'yes'"),
        (dict(rolloff_fraction=1.0), r"rolloff_fraction must lie in \(0, 1\), got 1\.0"),
        (dict(bands_kHz=()), r"bands_kHz must hold at least one"),
    ],
)
def test_bad_feature_settings(kw, match):
    with pytest.raises(AeprocError, match=match):
        Features(**kw)


def test_traces_of_different_rates_give_the_union_of_their_bands_with_nan():
    from obspy import Stream, Trace, UTCDateTime

    from aeproc.detection.detector import detect

    traces = []
    for sta, fs in (("A", 1e6), ("B", 500e3)):
        x = np.zeros(4000)
        x[1000:1200] = np.sin(2 * np.pi * 50e3 * np.arange(200) / fs)
        traces.append(Trace(x, header={"station": sta, "sampling_rate": fs,
                                       "starttime": UTCDateTime(2024, 1, 1)}))
    cat = detect(Stream(traces), threshold_V=0.5, hdt_s=50e-6)
    assert len(cat) == 2
    for tr in traces:
        row = cat[cat.trace_id == tr.id].iloc[0]
        own = [band_column(lo, hi) for lo, hi in default_bands(tr.stats.sampling_rate)]
        other = [c for c in cat if c.startswith("partial_power") and c not in own]
        assert len(other) == 2  # 62.5-125 and 125-250 kHz are bands of both rates
        assert row[own].sum() == pytest.approx(1.0, rel=1e-12)  # each trace's own split
        assert row[other].isna().all()  # the other trace's bands: NaN


def test_sensor_band_of_an_experiment_channel_sets_the_default_bands(tmp_path):
    """A channel's ``band_Hz`` = [30e3, 80e3] splits 30–80 kHz, not 0–Nyquist.

    Truth: two tones on FFT bins (50 and 70 kHz, amplitudes 2:1) under a boxcar window have
    no leakage, so the 42.5–55 and 67.5–80 kHz bands hold 4/5 and 1/5 of the power.
    """
    import aeproc
    from aeproc.io.experiment import Experiment

    fs, n = 1e6, 4096
    t = np.arange(3 * n) / fs
    x = np.zeros(t.size)
    hit = slice(n, 2 * n)
    f1, f2 = 205 * fs / n, 287 * fs / n  # on bins: 50.05 and 70.07 kHz
    x[hit] = 2 * np.sin(2 * np.pi * f1 * t[hit]) + np.sin(2 * np.pi * f2 * t[hit])
    np.save(tmp_path / "hf.npy", x)
    (tmp_path / "exp.toml").write_text(
        '[experiment]\nname = "b"\n\n[[channels]]\nfile = "hf.npy"\nrole = "hf"\n'
        "sampling_rate_Hz = 1e6\nband_Hz = [30e3, 80e3]\n", encoding="utf-8")
    exp = Experiment.load(tmp_path / "exp.toml")
    assert exp.channels[0].band_Hz == (30e3, 80e3)
    assert Experiment.from_dict(exp.to_dict()).channels[0].band_Hz == (30e3, 80e3)
    st = exp.read_stream()
    assert st[0].stats.aeproc.band_Hz == (30e3, 80e3)
    cat = aeproc.detect(st, threshold_V=0.5, hdt_s=1e-3, spectrum_window="boxcar",
                        nfft=n)
    assert len(cat) == 1
    cols = [band_column(lo, hi) for lo, hi in ((30, 42.5), (42.5, 55), (55, 67.5), (67.5, 80))]
    assert [c for c in cat.columns if c.startswith("partial_power_")] == cols
    # 1e-2: the hit window may differ from the tones' span by a few samples (each sample of
    # 4096 moves the leakage-free shares by < 1e-3)
    np.testing.assert_allclose(cat.loc[0, cols].to_numpy(float), [0, 0.8, 0, 0.2], atol=1e-2)
    # an explicit sensor band (command line --sensor-band-kHz) wins over the channel's
    cat2 = aeproc.detect(st, threshold_V=0.5, hdt_s=1e-3, sensor_band_kHz=(0, 100))
    assert [c for c in cat2.columns if c.startswith("partial_power_")] == [
        band_column(lo, hi) for lo, hi in ((0, 25), (25, 50), (50, 75), (75, 100))]
    with pytest.raises(AeprocError, match="band_Hz must satisfy"):
        Experiment.from_dict({"experiment": {"name": "b"}, "channels": [
            {"file": "hf.npy", "role": "hf", "band_Hz": [80e3, 30e3]}]})
    with pytest.raises(AeprocError, match="lies above the Nyquist"):
        default_bands(100e3, (60, 80))


def test_time_sums_are_the_sequential_sums_of_the_hit_bit_for_bit(rng):
    """The compiled pass sums each hit's own samples in order: a plain Python loop over the
    float32 samples widened to float64 gives the same bits (same operations, same order)."""
    fs, thr = 1e6, 0.1
    x = _signal(rng).astype(np.float32)
    w = threshold_hits(x, fs=fs, threshold_V=thr, hdt_s=40e-6, pretrigger_s=50e-6)
    df = hit_features(x, w, fs=fs, threshold_V=thr)
    for k, (s, e) in enumerate(zip(w.trigger.tolist(), w.end.tolist(), strict=True)):
        sa = sq = 0.0
        for v in x[s : e + 1].tolist():  # Python floats: float64 values of the samples
            sa += abs(v)
            sq += v * v
        assert df.signal_strength_Vs[k] == sa / fs
        assert df.energy_V2s[k] == sq / fs


def test_windows_out_of_order_and_beyond_the_record():
    """A later hit whose pretrigger reaches before an earlier hit's still reads its own samples;
    a window past the record's end is an error naming the record and its length."""
    x = np.r_[np.full(100, 0.5), np.zeros(100), np.full(100, 2.0)]
    w = HitWindows(start=[150, 0], trigger=[160, 200], peak=[160, 200], end=[170, 299])
    r = hit_features(x, w, fs=1.0, threshold_V=1.0, batch_samples=50)
    assert r.noise_rms_V.tolist() == [0.0, np.sqrt((100 * 0.25 + 100 * 0.0) / 200)]
    assert r.energy_V2s.tolist() == [0.0, 400.0]  # 100 samples of 2² (exact in binary)
    with pytest.raises(AeprocError, match=r"hit windows of rec must lie within its 300 samples"):
        hit_features(x, HitWindows(start=[250], trigger=[250], peak=[250], end=[300]), fs=1.0,
                     threshold_V=1.0, name="rec")


def test_big_endian_samples_give_the_native_result(rng):
    x = _signal(rng).astype(np.float32)
    w = threshold_hits(x, fs=1e6, threshold_V=0.1, hdt_s=40e-6)
    a = hit_features(x, w, fs=1e6, threshold_V=0.1, openae=True)
    b = hit_features(x.astype(">f4"), w, fs=1e6, threshold_V=0.1, openae=True)
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())  # the same values: same bits
