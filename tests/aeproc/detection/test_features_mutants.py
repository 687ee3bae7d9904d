"""Gaps that mutation testing of ``aeproc.detection.features`` found (docs/mutation.md).

Every expected value here is worked out by hand in the test or by a naive reference
written in the test (plain NumPy, one hit at a time), never read from the code under test.
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

from aeproc.core.errors import AeprocError
from aeproc.detection.features import default_bands, feature_batches, hit_features
from aeproc.detection.hits import HitWindows, threshold_hits
from aeproc.settings import Features

# ---------------------------------------------------------------- default_bands (sensor band)


def test_sensor_band_is_split_into_four_equal_bands():
    # (30, 80) kHz: width 50 kHz, quarters of 12.5 kHz — exact in binary, so compared exactly
    assert default_bands(1e6, (30, 80)) == ((30.0, 42.5), (42.5, 55.0), (55.0, 67.5),
                                            (67.5, 80.0))
    # a band starting at 0 kHz is allowed (0 ≤ lo): 0, 25, 50, 75, 100 exactly
    assert default_bands(1e6, (0, 100)) == ((0.0, 25.0), (25.0, 50.0), (50.0, 75.0),
                                           (75.0, 100.0))


def test_sensor_band_is_capped_at_nyquist():
    # fs = 100 kHz: Nyquist 50 kHz, so (20, 80) becomes 20–50 kHz in quarters of 7.5 kHz
    assert default_bands(100e3, (20, 80)) == ((20.0, 27.5), (27.5, 35.0), (35.0, 42.5),
                                             (42.5, 50.0))
    # a sensor band inside Nyquist is not stretched to it
    assert default_bands(100e3, (20, 40))[-1] == (35.0, 40.0)


@pytest.mark.parametrize("band", [(50, 80), (80, 80), (60, 40)])
def test_a_sensor_band_not_below_nyquist_or_empty_is_an_error_with_its_numbers(band):
    # fs = 100 kHz: Nyquist 50 kHz. (50, 80) starts at Nyquist, (80, 80) and (60, 40) are
    # empty after the cap; the whole message is compared (both band edges, Nyquist, fs)
    want = (f"sensor band ({band[0]:g}, {band[1]:g}) kHz lies above the Nyquist frequency "
            f"50 kHz (fs = 100000 Hz)")
    with pytest.raises(AeprocError, match=f"^{re.escape(want)}$"):
        default_bands(100e3, band)


@pytest.mark.parametrize("band", [(30, 30), (40, 30), (-5, 30)])
def test_a_sensor_band_below_nyquist_that_is_empty_or_negative_says_so(band):
    # lo == hi, lo > hi (< Nyquist) or lo < 0: no band to split (0 ≤ lo < hi); the message
    # names the band and the rule, not the Nyquist frequency (which it does not exceed)
    want = (f"sensor band ({band[0]:g}, {band[1]:g}) kHz is empty or has a negative edge: "
            "it needs 0 ≤ low < high (kHz)")
    with pytest.raises(AeprocError, match=f"^{re.escape(want)}$"):
        default_bands(1e6, band)


# ---------------------------------------------------------------- feature_batches


def test_feature_batches_use_the_given_spectrum_convention():
    # Two 11-sample hits 100 samples apart in a 20 000-sample record, batch_samples = 1000.
    # Default convention: each hit reads its own 11 samples (and one before): both fit in one
    # batch. Vallen preset: each hit reads nfft = 4096 samples from its start, more than a
    # batch, so each hit is a batch of its own (the documented "or one hit, if longer").
    w = HitWindows(start=[0, 100], trigger=[10, 110], peak=[10, 110], end=[20, 120])
    assert feature_batches(w, n_x=20_000, batch_samples=1000) == [(0, 2)]
    assert feature_batches(w, n_x=20_000, features=Features(spectrum_preset="vallen"),
                           batch_samples=1000) == [(0, 1), (1, 2)]
    # the fixed-length window stops at the record's end: in a 130-sample record the vallen
    # hits read at most 130 samples, so they share a batch again
    assert feature_batches(w, n_x=130, features=Features(spectrum_preset="vallen"),
                           batch_samples=1000) == [(0, 2)]


# ---------------------------------------------------------------- no hits, dtypes


def test_no_hits_give_an_empty_frame_with_the_column_dtypes_of_a_full_one():
    x = np.r_[np.zeros(10), np.ones(5), np.zeros(10)]
    full = hit_features(x, HitWindows(start=[10], trigger=[10], peak=[10], end=[14]),
                        fs=1e6, threshold_V=0.5)
    empty = hit_features(x, HitWindows.empty(), fs=1e6, threshold_V=0.5)
    assert len(empty) == 0
    assert list(empty.columns) == list(full.columns)
    assert empty.dtypes.to_dict() == full.dtypes.to_dict()
    # the counts are integers (-1 without a threshold), never floats
    assert full.counts.dtype == np.int64
    assert full.counts_to_peak.dtype == np.int64
    assert empty.counts.dtype == np.int64
    assert empty.counts_to_peak.dtype == np.int64
    none = hit_features(x, HitWindows(start=[10], trigger=[10], peak=[10], end=[14]),
                        fs=1e6, threshold_V=None)
    assert none.counts.dtype == np.int64
    assert none.counts.tolist() == [-1]


# ---------------------------------------------------------------- special positions


def test_one_sample_pretrigger_and_one_sample_hit():
    # pretrigger of one sample (0.3 V): noise RMS = 0.3 exactly; the hit is the single
    # sample -2 V: RMS = |x| = 2, duration 0, so the average frequency is undefined (NaN);
    # it does not rise through +0.5 V (it is negative): counts 0
    fs = 1e6
    x = np.array([0.0, 0.3, -2.0, 0.0])
    w = HitWindows(start=[1], trigger=[2], peak=[2], end=[2])
    r = hit_features(x, w, fs=fs, threshold_V=0.5).iloc[0]
    assert r.noise_rms_V == 0.3  # sqrt(0.09 / 1): sqrt of a square is exact here
    assert r.rms_V == 2.0  # sqrt(4 / 1), exact
    assert r.duration_s == 0.0
    assert r.counts == 0
    assert np.isnan(r.average_frequency_Hz)
    # a positive single-sample hit counts its crossing, and still has no average frequency
    w2 = HitWindows(start=[1], trigger=[1], peak=[1], end=[1])
    r2 = hit_features(np.array([0.0, 0.7, 0.0]), w2, fs=fs, threshold_V=0.5).iloc[0]
    assert r2.counts == 1
    assert np.isnan(r2.average_frequency_Hz)


def test_a_negative_only_hit_has_zero_counts_and_zero_average_frequency():
    # |x| crosses 0.5 V at samples 1 and 3, x never rises through +0.5 V: 0 counts over a
    # duration of 2 samples, so the average frequency is 0 Hz (not undefined)
    fs = 1e6
    x = np.array([0.0, -1.0, 0.0, -1.0, 0.0])
    w = threshold_hits(x, fs=fs, threshold_V=0.5, hdt_s=5e-6)
    assert (w.trigger.tolist(), w.end.tolist()) == ([1], [3])
    r = hit_features(x, w, fs=fs, threshold_V=0.5).iloc[0]
    assert r.counts == 0
    assert r.counts_to_peak == 0
    assert r.duration_s == 2 / fs
    assert r.average_frequency_Hz == 0.0


def test_a_zero_amplitude_hit_gives_nan_and_inf_ra_without_warnings():
    # STA/LTA windows may put a peak on a zero sample: RA = rise / 0 — NaN for rise 0 and
    # inf for rise > 0, as IEEE division gives, with no RuntimeWarning
    x = np.zeros(50)
    w = HitWindows(start=[0, 20], trigger=[5, 25], peak=[5, 30], end=[10, 35])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        df = hit_features(x, w, fs=1e6, threshold_V=0.5, openae=True)
    assert np.isnan(df.ra_s_per_V[0])
    assert df.ra_s_per_V[1] == np.inf
    assert df.amplitude_V.tolist() == [0.0, 0.0]
    assert np.isnan(df.openae_crest_factor[0])  # 0 / 0
    assert np.isnan(df.openae_skewness[0])  # 0 / 0: constant hit


def test_squares_that_underflow_give_no_warnings():
    # samples of 1e-170 V: x² underflows to 0 while |x| does not (peak / rms = x / 0);
    # the features are computed without RuntimeWarnings (IEEE results)
    x = np.r_[np.zeros(5), np.full(6, 1e-170), np.zeros(5)]
    w = HitWindows(start=[5], trigger=[5], peak=[5], end=[10])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        df = hit_features(x, w, fs=1e6, threshold_V=None, openae=True)
    assert df.amplitude_V[0] == 1e-170
    assert df.energy_V2s[0] == 0.0  # (1e-170)² = 1e-340 is below the smallest double


def test_one_sample_hit_spectrum_without_warnings():
    # a one-sample hit: Hamming of length 1 is [1] (numpy), nfft = 1: a single bin at 0 Hz
    # holding x²; the 0–500 kHz band holds all of it
    x = np.array([0.0, 0.0, 0.8, 0.0])
    w = HitWindows(start=[2], trigger=[2], peak=[2], end=[2])
    for window in ("hamming", "hann"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            r = hit_features(x, w, fs=1e6, threshold_V=None, spectrum_window=window,
                             bands_kHz=((0, 500),)).iloc[0]
        assert r.peak_frequency_Hz == 0.0
        assert r.centroid_frequency_Hz == 0.0
        assert r["partial_power_0_500kHz"] == 1.0


# ---------------------------------------------------------------- OpenAE short hits


def test_three_sample_skewness_by_hand():
    # x = (1, 0, 0): mean 1/3, deviations (2/3, -1/3, -1/3): m2 = 2/9, m3 = 2/27, so the
    # skewness is (2/27) / (2/9)^1.5 = 1/sqrt(2); defined from 3 samples (kurtosis from 4)
    x = np.array([0.0, 1.0, 0.0, 0.0, 0.0])
    w = HitWindows(start=[1], trigger=[1], peak=[1], end=[3])
    r = hit_features(x, w, fs=1e6, threshold_V=None, openae=True).iloc[0]
    assert r.openae_skewness == pytest.approx(1 / np.sqrt(2), rel=1e-14)  # a few roundings
    assert np.isnan(r.openae_kurtosis)


def test_two_sample_openae_spectrum_by_hand():
    # hit (1, -0.5), boxcar (OpenAE preset), nfft 2: X = (x0 + x1, x0 - x1) = (0.5, 1.5),
    # P = (0.25, 2.25) at f = (0, fs/2); two bins: every OpenAE spectral feature is defined
    fs = 1e6
    x = np.array([0.0, 1.0, -0.5, 0.0])
    w = HitWindows(start=[1], trigger=[1], peak=[1], end=[2])
    r = hit_features(x, w, fs=fs, threshold_V=None, spectrum_preset="openae", openae=True,
                     bands_kHz=((0, 500),)).iloc[0]
    P = np.array([0.25, 2.25])
    f = np.array([0.0, fs / 2])
    p = P / P.sum()
    c = (f * p).sum()  # 0.45 fs
    var = ((f - c) ** 2 * p).sum()
    # 1e-12: the same sums in another order, and exp/log round-off
    assert r.openae_spectral_centroid_Hz == pytest.approx(0.45 * fs, rel=1e-12)
    assert r.openae_spectral_variance_Hz2 == pytest.approx(var, rel=1e-12)
    assert r.openae_spectral_skewness == pytest.approx(((f - c) ** 3 * p).sum() / var**1.5,
                                                       rel=1e-12)
    assert r.openae_spectral_kurtosis == pytest.approx(((f - c) ** 4 * p).sum() / var**2,
                                                       rel=1e-12)
    assert r.openae_spectral_entropy == pytest.approx(-(p * np.log(p)).sum() / np.log(2),
                                                      rel=1e-12)
    assert r.openae_spectral_flatness == pytest.approx(np.sqrt(P.prod()) / P.mean(), rel=1e-12)
    # cumulated P: 0.25 ≤ 0.85 · 2.5 = 2.125 < 2.5, so one bin lies below the roll-off:
    # the roll-off is the second bin, fs / 2 (exact)
    assert r.openae_spectral_rolloff_Hz == fs / 2
    assert r.openae_spectral_peak_frequency_Hz == fs / 2


def test_window_columns_are_the_windows_and_every_column_is_a_catalog_column():
    from aeproc.detection.catalog import COLUMNS

    x = np.r_[np.zeros(10), np.ones(10), np.zeros(10), np.ones(5), np.zeros(10)]
    w = HitWindows(start=[5, 25], trigger=[10, 30], peak=[12, 31], end=[19, 34])
    df = hit_features(x, w, fs=1e6, threshold_V=0.5, bands_kHz=((0, 500),))
    for col, want in (("start_sample", w.start), ("onset_sample", w.trigger),
                      ("trigger_sample", w.trigger), ("peak_sample", w.peak),
                      ("end_sample", w.end)):
        assert df[col].tolist() == want.tolist(), col
        assert df[col].dtype == np.int64, col
    bands = [c for c in df if c.startswith("partial_power_")]
    assert bands == ["partial_power_0_500kHz"]
    assert [c for c in df if c not in bands and c not in COLUMNS] == []


# ---------------------------------------------------------------- band bins


def test_the_nyquist_bin_belongs_only_to_a_band_that_reaches_nyquist():
    # x = (+1, -1, …) over 16 samples, boxcar (MISTRAS preset): all power in the Nyquist
    # bin (500 kHz). A band ending at 499.9 kHz stops below it; the band ending at Nyquist
    # (500 kHz) includes it. Power fractions 0 and 1, exact up to the leaked round-off.
    fs = 1e6
    x = np.r_[np.zeros(4), np.tile([1.0, -1.0], 8), np.zeros(4)]
    w = HitWindows(start=[4], trigger=[4], peak=[4], end=[19])
    r = hit_features(x, w, fs=fs, threshold_V=None, spectrum_preset="mistras",
                     bands_kHz=((0, 499.9), (499.9, 500), (200, 400))).iloc[0]
    assert r["partial_power_0_499.9kHz"] < 1e-28  # round-off of the DC/other bins only
    assert r["partial_power_499.9_500kHz"] == pytest.approx(1.0, abs=1e-28)
    assert r["partial_power_200_400kHz"] < 1e-28


def test_openae_band_bins_are_rounded_bin_numbers():
    # OpenAE band [lo, hi) in bins round(f / Δf): 1024-sample hit, Δf = 976.5625 Hz, 513
    # bins; 100.05 kHz is bin 102.45 → 102, so the band 0–100.05 kHz is bins [0, 102). A
    # boxcar tone on bin 102 (99.61 kHz, below 100.05 kHz) is therefore *outside* the
    # OpenAE band but inside the aeproc band [0, 100.05) kHz of frequency.
    fs, n = 1e6, 1024
    x = np.cos(2 * np.pi * 102 * np.arange(n) / n)
    w = HitWindows(start=[0], trigger=[0], peak=[0], end=[n - 1])
    r = hit_features(x, w, fs=fs, threshold_V=None, spectrum_preset="openae", openae=True,
                     bands_kHz=((0, 100.05), (100.05, 500))).iloc[0]
    # a tone on a bin under a boxcar does not leak: fractions 0 and 1 up to round-off
    assert r["partial_power_0_100.05kHz"] == pytest.approx(1.0, abs=1e-20)
    assert r["openae_partial_power_0_100.05kHz"] < 1e-20
    assert r["openae_partial_power_100.05_500kHz"] == pytest.approx(1.0, abs=1e-20)


# ---------------------------------------------------------------- the taper pool


def test_a_restarted_taper_pool_gives_the_same_tapers(monkeypatch):
    # Hits of 40 distinct lengths, a few per batch. With a tiny pool limit (32 samples) the
    # pool of tapers is started afresh in almost every batch; each hit's Hamming taper must
    # still be numpy's: peak and centroid frequency against a naive per-hit spectrum.
    from aeproc.detection import features as fmod

    rng = np.random.default_rng(11)
    fs = 1e6
    lengths = rng.permutation(np.arange(20, 60))
    gap = 10
    starts = np.cumsum(np.r_[gap, lengths[:-1] + gap])
    x = rng.standard_normal(int(starts[-1] + lengths[-1] + gap))
    w = HitWindows(start=starts, trigger=starts, peak=starts, end=starts + lengths - 1)
    whole = hit_features(x, w, fs=fs, threshold_V=None, batch_samples=200)
    monkeypatch.setattr(fmod, "_TAPER_POOL_SAMPLES", 32)
    monkeypatch.setattr(fmod, "_TAPER_POOLS", {})  # the pool is per process: start afresh
    small = hit_features(x, w, fs=fs, threshold_V=None, batch_samples=200)
    for k, (s, m) in enumerate(zip(starts.tolist(), lengths.tolist(), strict=True)):
        size = int(2 ** np.ceil(np.log2(m)))
        P = np.abs(np.fft.rfft(x[s:s + m] * np.hamming(m), n=size)) ** 2
        f = np.fft.rfftfreq(size, 1 / fs)
        assert small.peak_frequency_Hz[k] == f[np.argmax(P)]
        # 1e-12: FFT and summation round-off (pocketfft vs numpy.fft)
        assert small.centroid_frequency_Hz[k] == pytest.approx((f * P).sum() / P.sum(),
                                                               rel=1e-12)
    np.testing.assert_array_equal(small.to_numpy(), whole.to_numpy())  # the same bits


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize(("start", "trigger", "peak", "end", "match"), [
    (0, 2, 8, 5, r"^hit windows of rec must satisfy trigger ≤ peak ≤ end$"),  # peak > end
    (0, 5, 2, 8, r"^hit windows of rec must satisfy trigger ≤ peak ≤ end$"),  # peak < trigger
    (-1, 2, 3, 5, r"^hit windows of rec must lie within its 20 samples \(0 ≤ start, "
                  r"trigger and end < 20\)$"),  # a start before the record, trigger inside
    (0, 20, 20, 20, r"^hit windows of rec must lie within its 20 samples"),  # end past it
])
def test_bad_windows_are_the_projects_error(start, trigger, peak, end, match):
    w = HitWindows(start=[start], trigger=[trigger], peak=[peak], end=[end])
    with pytest.raises(AeprocError, match=match):
        hit_features(np.ones(20), w, fs=1e6, threshold_V=0.5, name="rec")


@pytest.mark.parametrize("thr", [0.0, -0.5, np.inf, np.nan])
def test_threshold_must_be_finite_and_positive(thr):
    w = HitWindows(start=[0], trigger=[2], peak=[3], end=[5])
    with pytest.raises(AeprocError, match=r"^threshold_V must be finite and > 0, got "):
        hit_features(np.ones(20), w, fs=1e6, threshold_V=thr)


def test_features_of_the_wrong_type_are_the_projects_error():
    # a preset name where a Features object is wanted (it raised AttributeError before)
    w = HitWindows(start=[0], trigger=[2], peak=[3], end=[5])
    with pytest.raises(AeprocError, match=r"^features must be an aeproc\.settings\.Features, "
                                          r"got str$"):
        hit_features(np.ones(20), w, fs=1e6, threshold_V=0.5, features="vallen")


def test_default_record_name_and_gain():
    x = np.r_[np.zeros(10), 0.02, np.zeros(9)]
    w = HitWindows(start=[10], trigger=[10], peak=[10], end=[10])
    r = hit_features(x, w, fs=1e6, threshold_V=0.01).iloc[0]
    # default gain 0 dB: 20·log10(0.02 V / 1 µV) = 20·log10(2e4) = 86.0206 dB (1e-12: log10)
    assert r.amplitude_dBAE == pytest.approx(20 * np.log10(2e4), abs=1e-12)
    with pytest.raises(AeprocError, match=r"^hit windows of x must lie within its 20 samples"):
        hit_features(x, HitWindows(start=[0], trigger=[0], peak=[0], end=[20]), fs=1e6,
                     threshold_V=0.01)
    x[12] = np.nan
    w = HitWindows(start=[10], trigger=[10], peak=[10], end=[14])
    with pytest.raises(AeprocError, match=r"^x holds a non-finite sample at index 12"):
        hit_features(x, w, fs=1e6, threshold_V=0.01)
    with pytest.raises(AeprocError, match=r"^rec holds a non-finite sample at index 12"):
        hit_features(x, w, fs=1e6, threshold_V=0.01, name="rec")


def test_a_hit_at_sample_zero_is_measured():
    x = np.r_[1.0, 0.0, 1.0, np.zeros(7)]
    w = HitWindows(start=[0], trigger=[0], peak=[0], end=[2])
    r = hit_features(x, w, fs=1e6, threshold_V=0.5).iloc[0]
    assert r.counts == 2  # sample 0 (nothing before it) and sample 2
    assert np.isnan(r.noise_rms_V)  # no pretrigger


def test_counts_look_at_the_sample_before_the_trigger_in_every_batch():
    # each hit starts (start = trigger) on a sample whose predecessor is already above the
    # threshold (a hit split by a lockout): that pair is no crossing. Hit [i, i+2] of
    # x = 1, 1, 0, 1: one crossing (at i+2). batch_samples=1 puts every hit first in a batch.
    x = np.zeros(40)
    trig = np.array([5, 15, 25])
    for t in trig:
        x[t - 1 : t + 1] = 1.0
        x[t + 2] = 1.0
    w = HitWindows(start=trig, trigger=trig, peak=trig, end=trig + 2)
    for batch in (1, 1 << 22):
        df = hit_features(x, w, fs=1e6, threshold_V=0.5, batch_samples=batch)
        assert df.counts.tolist() == [1, 1, 1], batch


def _greedy_batches(w, need_end, batch_samples):
    """The batching rule of ``feature_batches``' docstring, hit by hit: from hit k0, add hits
    while (a) the samples from the first hit's first read sample (its start, or the sample
    before its trigger) to the furthest end read stay within ``batch_samples`` and (b) the
    samples copied (twice each hit's start … end read) stay within it; at least one hit."""
    out, k0, n = [], 0, len(w)
    while k0 < n:
        lo = max(min(int(w.start[k0]), int(w.trigger[k0]) - 1), 0)
        k1, hi, copied = k0 + 1, int(need_end[k0]), 2 * int(need_end[k0] - w.start[k0])
        while k1 < n:
            hi2 = max(hi, int(need_end[k1]))
            c2 = copied + 2 * int(need_end[k1] - w.start[k1])
            if hi2 - lo > batch_samples or c2 > batch_samples:
                break
            hi, copied, k1 = hi2, c2, k1 + 1
        out.append((k0, k1))  # a hit longer than a batch is a batch of its own
        k0 = k1
    return out


def test_feature_batches_follow_the_documented_rule_at_every_batch_size():
    # overlapping hits with long pretriggers (copied samples exceed the span), one hit
    # nested in another (ends earlier), hits at sample 0 and 1; every batch size 1…400 hits
    # the boundaries (a span or a copy total exactly equal to the batch size) many times
    rng = np.random.default_rng(5)
    trig = np.sort(rng.integers(0, 900, 40))
    trig[:2] = [0, 1]
    start = np.maximum(trig - rng.integers(0, 60, 40), 0)
    end = trig + rng.integers(0, 40, 40)
    end[10] = end[9] + 50  # hit 9 ends before hit 10, which starts later
    end[9] = trig[9] + 1
    dense = HitWindows(start=start, trigger=trig, peak=trig, end=end)
    # and sparse short hits (gaps of 40–80 samples): there the span, not the copies, binds
    trig = np.cumsum(rng.integers(40, 80, 15))
    sparse = HitWindows(start=trig - 2, trigger=trig, peak=trig, end=trig + 3)
    for w in (dense, sparse):
        need_end = w.end + 1  # the default convention reads the hit only
        for b in range(1, 401):
            assert feature_batches(w, n_x=2000, batch_samples=b) == _greedy_batches(
                w, need_end, b), b


class _Source:
    """A sliceable record that is not an ndarray: every read is a copy of its slice."""

    def __init__(self, x):
        self.x = x

    def __len__(self):
        return len(self.x)

    def __getitem__(self, item):
        return self.x[item].copy()


def test_a_source_that_is_not_an_ndarray_gives_the_ndarray_result():
    # nested hits (a later hit ending before an earlier one ends) and the fixed-length
    # vallen window: every batch must hold every sample its hits read. With copies, a
    # sample read past the block would not be the record's (the bits would differ).
    rng = np.random.default_rng(8)
    x = rng.standard_normal(12_000)
    w = HitWindows(start=[100, 150, 3000, 3000], trigger=[200, 220, 3100, 3150],
                   peak=[250, 230, 3120, 3160], end=[900, 300, 3500, 3200])
    for preset in ("aeproc", "vallen"):
        for batch in (50, 1000, 1 << 22):
            kw = dict(fs=1e6, threshold_V=0.5, spectrum_preset=preset, batch_samples=batch,
                      openae=True)
            a = hit_features(x, w, **kw)
            b = hit_features(_Source(x), w, **kw)
            np.testing.assert_array_equal(b.to_numpy(), a.to_numpy())  # the same bits


def test_trace_bands_use_the_sensor_band_and_refuse_bands_above_nyquist():
    from aeproc.detection.features import trace_bands

    # fs = 1 MHz: (30, 80) kHz in quarters of 12.5 kHz (exact)
    assert trace_bands(Features(sensor_band_kHz=(30, 80)), 1e6) == (
        (30.0, 42.5), (42.5, 55.0), (55.0, 67.5), (67.5, 80.0))
    # fs = 500 kHz: Nyquist 250 kHz; a band to 300 kHz (between Nyquist and twice it) is
    # refused, one to exactly 250 kHz accepted; the default name is "x"
    assert trace_bands(Features(bands_kHz=((0, 250),)), 500e3) == ((0, 250),)
    with pytest.raises(AeprocError, match=r"^bands_kHz: band \(0, 300\) kHz of x lies above "
                                          r"its Nyquist frequency 250 kHz"):
        trace_bands(Features(bands_kHz=((0, 300),)), 500e3)


def test_a_taper_pool_restarted_at_its_exact_size(monkeypatch):
    # batch 1: hits of 20 and 30 samples (pool of 50); batch 2: 21 and 29 samples (50 new
    # ones): the pool restarts and the new tapers fill it exactly. Each taper is checked
    # through the hit's peak and centroid frequency against numpy's Hamming window.
    from aeproc.detection import features as fmod

    rng = np.random.default_rng(12)
    lengths = [20, 30, 21, 29]
    starts = [10, 40, 400, 430]
    x = rng.standard_normal(500)
    w = HitWindows(start=starts, trigger=starts, peak=starts,
                   end=[s + m - 1 for s, m in zip(starts, lengths, strict=True)])
    assert feature_batches(w, n_x=500, batch_samples=120) == [(0, 2), (2, 4)]  # the setup
    monkeypatch.setattr(fmod, "_TAPER_POOL_SAMPLES", 32)
    monkeypatch.setattr(fmod, "_TAPER_POOLS", {})  # the pool is per process: start afresh
    df = hit_features(x, w, fs=1e6, threshold_V=None, batch_samples=120)
    for k, (s, m) in enumerate(zip(starts, lengths, strict=True)):
        size = int(2 ** np.ceil(np.log2(m)))
        P = np.abs(np.fft.rfft(x[s:s + m] * np.hamming(m), n=size)) ** 2
        f = np.fft.rfftfreq(size, 1 / 1e6)
        assert df.peak_frequency_Hz[k] == f[np.argmax(P)]
        # 1e-12: FFT and summation round-off (pocketfft vs numpy.fft)
        assert df.centroid_frequency_Hz[k] == pytest.approx((f * P).sum() / P.sum(), rel=1e-12)


def test_nfft_shorter_than_the_hit_uses_its_first_nfft_samples():
    # the aeproc convention with nfft = 256 and hits of 801 and 601 samples: the spectrum
    # of the first 256 samples under numpy's Hamming window of 256 (naive reference)
    rng = np.random.default_rng(21)
    x = rng.standard_normal(3000)
    w = HitWindows(start=[100, 1000], trigger=[100, 1000], peak=[100, 1000], end=[900, 1600])
    df = hit_features(x, w, fs=1e6, threshold_V=0.5, nfft=256)
    f = np.fft.rfftfreq(256, 1 / 1e6)
    for k, s in enumerate(w.trigger.tolist()):
        P = np.abs(np.fft.rfft(x[s:s + 256] * np.hamming(256))) ** 2
        assert df.peak_frequency_Hz[k] == f[np.argmax(P)]
        # 1e-12: FFT and summation round-off (pocketfft vs numpy.fft)
        assert df.centroid_frequency_Hz[k] == pytest.approx((f * P).sum() / P.sum(), rel=1e-12)


def test_more_rows_of_one_fft_length_than_one_fft_call_holds():
    # five 100 000-sample hits: FFT length 2**17, two rows per FFT call (2**18 samples), so
    # three calls; every hit gets its own spectrum (naive reference per hit)
    rng = np.random.default_rng(22)
    m, n_hits = 100_000, 5
    x = rng.standard_normal(m * n_hits + 10)
    starts = np.arange(n_hits) * m + 5
    w = HitWindows(start=starts, trigger=starts, peak=starts, end=starts + m - 1)
    df = hit_features(x, w, fs=1e6, threshold_V=None, spectrum_preset="mistras")
    size = 1 << 17
    f = np.fft.rfftfreq(size, 1 / 1e6)
    for k, s in enumerate(starts.tolist()):
        mag = np.abs(np.fft.rfft(x[s:s + m], n=size))  # boxcar, magnitude-weighted mean
        assert df.peak_frequency_Hz[k] == f[np.argmax(mag)]
        # 1e-10: summation round-off over 65 537 bins (pocketfft vs numpy.fft)
        assert df.centroid_frequency_Hz[k] == pytest.approx((f * mag).sum() / mag.sum(),
                                                            rel=1e-10)
