"""Boundaries of ``aeproc/analysis/jumps.py`` that mutation testing asks for (docs/mutation.md).

Truths used: levels of piecewise-constant or straight stress are exact (least squares through
exact lines), the step statistic of an instantaneous step Δ between flat levels is exactly Δ
at the step (halves of ±Δ/2 after centring, ``L`` a power of two), and every option's message
names the option, echoes the value and says what is allowed.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from obspy import Trace, UTCDateTime
from obspy.core.util import AttribDict

from aeproc.analysis.jumps import classify_loading, displacement_m, find, find_drops, shear_stress

FS = 1600.0


def _trace(data, unit="Pa", calibration=None, processing=None):
    tr = Trace(np.asarray(data, dtype=np.float64),
               header={"sampling_rate": FS, "starttime": UTCDateTime(2014, 6, 26, 12),
                       "station": "FRC"})
    if unit is not None:
        tr.stats.aeproc = AttribDict({"role": "force", "unit": unit,
                                      "calibration": calibration or {}})
    if processing is not None:
        tr.stats.processing = list(processing)
    return tr


def _step(n_high, n_low, high=100.0, low=0.0):
    return np.r_[np.full(n_high, high), np.full(n_low, low)]


KW = dict(fs=FS, min_drop_Pa=100.0, window_samples=4, min_separation_samples=0, level_samples=3)


# --------------------------------------------------------------------------- stress


def test_shear_stress_metadata_and_processing():
    tr = _trace([0.1, 0.2], unit="V", calibration={"calibration_N_per_V": 200.0, "serial": "X1"},
                processing=["earlier step"])
    st = shear_stress(tr, area_m2=0.0225)
    assert dict(st.stats.aeproc.calibration) == {"calibration_N_per_V": 200.0, "serial": "X1"}
    assert st.stats.aeproc.shear_area_m2 == 0.0225
    assert st.stats.aeproc.role == "force"
    assert st.stats.aeproc.unit == "Pa"
    assert st.stats.processing == [
        "earlier step", "aeproc.analysis.jumps.shear_stress(area_m2=0.0225, N_per_V=200.0)"]
    n = shear_stress(_trace([1.0], unit="N"), area_m2=2.0)
    assert dict(n.stats.aeproc.calibration) == {"calibration_N_per_V": 1.0}
    assert n.data.tolist() == [0.5]


@pytest.mark.parametrize(("tr", "kw", "match"), [
    (_trace([1.0]), dict(area_m2=1.0),
     r"^trace \.FRC\.\.: already a stress in Pa; pass it to find\(\)$"),
    (_trace([1.0], unit="mV"), dict(area_m2=1.0),
     r"^force trace \.FRC\.\. has unit 'mV'; expected 'V' or 'N'$"),
    (_trace([1.0], unit="V"), dict(area_m2=1.0),
     r"^force trace \.FRC\.\. is in V and has no calibration: pass calibration_N_per_V "
     r"\(load-cell N/V\) or set calibration_N_per_V in the experiment's force channel$"),
    (_trace([1.0], unit="V"), dict(area_m2=1.0, calibration_N_per_V=-1.0),
     r"^calibration_N_per_V must be finite and > 0, got -1.0$"),
])
def test_shear_stress_messages(tr, kw, match):
    with pytest.raises(ValueError, match=match):
        shear_stress(tr, **kw)


def test_displacement_rate_is_named():
    msg = r"^displacement_rate_m_per_s must be finite and > 0, got 0.0$"
    with pytest.raises(ValueError, match=msg):
        displacement_m(_trace(np.zeros(3)), displacement_rate_m_per_s=0.0)
    with pytest.raises(ValueError, match=msg):
        find(_trace(np.zeros(3)), min_drop_Pa=1.0, displacement_rate_m_per_s=0.0)


# --------------------------------------------------------------------------- find_drops


@pytest.mark.parametrize(("kw", "match"), [
    (dict(fs=0.0), r"^fs must be finite and > 0, got 0.0$"),
    (dict(window_samples=0), r"^window_samples must be an integer ≥ 1, got 0$"),
    (dict(min_separation_samples=-1), r"^min_separation_samples must be an integer ≥ 0, got -1$"),
    (dict(level_samples=2), r"^level_samples must be an integer ≥ 3, got 2$"),
    (dict(trigger_fraction=0.0), r"^trigger_fraction must lie in \(0, 1\], got 0.0$"),
    (dict(trigger_fraction=1.5), r"^trigger_fraction must lie in \(0, 1\], got 1.5$"),
    (dict(hysteresis=0.0), r"^hysteresis must lie in \(0, 1\], got 0.0$"),
    (dict(hysteresis=1.5), r"^hysteresis must lie in \(0, 1\], got 1.5$"),
])
def test_find_drops_options_are_named(kw, match):
    with pytest.raises(ValueError, match=match):
        find_drops(_step(8, 8), **(KW | kw))


def test_find_drops_inputs_are_named():
    with pytest.raises(ValueError, match=r"^stress_Pa must be 1-D, got shape \(1, 16\)$"):
        find_drops(_step(8, 8)[None, :], **KW)
    with pytest.raises(ValueError, match=r"^stress_Pa holds a non-finite value at flat index 2"):
        find_drops(np.r_[1.0, 2.0, np.inf, 0.0], **KW)


def test_defaults_find_a_step_just_above_min_drop_with_its_last_high_and_first_low_sample():
    # defaults trigger_fraction = hysteresis = 0.5: the candidate opens where D ≥ 24.75 Pa,
    # before the step, so the onset is the last sample at 100 Pa and the end the first at 0
    # (min_drop_Pa 99, not 100: the fitted levels of a 100 Pa step carry round-off)
    d = find_drops(_step(64, 64), fs=FS, min_drop_Pa=99.0, window_samples=8,
                   min_separation_samples=8, level_samples=32)
    assert d.onset.tolist() == [63]
    assert d.end.tolist() == [64]
    assert d.onset.dtype == np.int64
    assert d.end.dtype == np.int64
    # 1e-9 Pa: least-squares lines through exactly flat data
    np.testing.assert_allclose(d.before_Pa, [100.0], atol=1e-9)
    np.testing.assert_allclose(d.drop_Pa, [100.0], atol=1e-9)


def test_thresholds_are_inclusive_and_the_edges_accepted():
    # trigger_fraction = hysteresis = 1 (the upper edges, allowed): both thresholds equal the
    # step statistic at the step, D = 100 Pa exactly, so the step is found only because both
    # comparisons are "≥"; min_separation_samples = 0 and level_samples = 3 are the minima
    d = find_drops(_step(64, 64), **(KW | dict(trigger_fraction=1.0, hysteresis=1.0)))
    assert d.drop_Pa.size == 1
    np.testing.assert_allclose(d.drop_Pa, [100.0], atol=1e-9)  # exact levels, as above


@pytest.mark.parametrize("L", [4, 8])
def test_the_shortest_record_is_2l_plus_1_samples(L):
    kw = KW | dict(window_samples=L)
    assert find_drops(_step(L, L), **kw).drop_Pa.size == 0  # 2L samples: no statistic at all
    d = find_drops(_step(L, L + 1), **kw)  # 2L + 1: the statistic exists at the step
    np.testing.assert_allclose(d.drop_Pa, [100.0], atol=1e-9)


# --------------------------------------------------------------------------- loading, find


def test_a_ten_sample_loading_segment_gets_its_rates():
    # min_loading_samples = 10 and a segment of exactly 10 samples: thirds of m = 3 samples
    s = np.r_[5.0 * np.arange(10), 0.0, 0.0]
    out = classify_loading(s, [9], [10], fs=FS, min_loading_samples=10)
    assert out.phase.tolist() == ["jamming"]
    # 5 Pa per sample: 1e-9 relative, a straight line fitted exactly
    np.testing.assert_allclose(out.loading_rate_start_Pa_per_s, [5.0 * FS], rtol=1e-9)
    np.testing.assert_allclose(out.loading_rate_end_Pa_per_s, [5.0 * FS], rtol=1e-9)


def test_find_without_aeproc_metadata_is_in_pa_and_passes_hysteresis_on():
    # two 100 Pa steps 20 samples apart (200 → 100 → 0 Pa), L = 8, thresholds 99 Pa and
    # hysteresis · 99 Pa. D = 100·(1 − k/8) k samples before a step, so with hysteresis = 1
    # each candidate is its step sample alone (gap 19 ≥ 15: two jumps); with the default 0.5
    # (continue while D ≥ 49.5, k ≤ 4 on both sides) the gap is 11 < 15: one 200 Pa jump.
    # So the count of jumps shows whether the option reached find_drops.
    plain = _trace(np.r_[np.full(640, 200.0), np.full(20, 100.0), np.full(640, 0.0)], unit=None)
    kw = dict(min_drop_Pa=99.0, window_s=8 / FS, level_window_s=32 / FS, min_separation_s=15 / FS,
              trigger_fraction=1.0)
    jumps = find(plain, hysteresis=1.0, **kw)
    assert jumps.onset_sample.tolist() == [639, 659]  # the last sample of each upper level
    assert jumps.end_sample.tolist() == [640, 660]
    # 1e-9 Pa: least-squares lines through exactly flat data
    np.testing.assert_allclose(jumps.drop_Pa, [100.0, 100.0], atol=1e-9)
    assert jumps.attrs["hysteresis"] == 1.0
    merged = find(plain, **kw)  # default hysteresis 0.5
    assert merged.onset_sample.tolist() == [639]
    assert merged.end_sample.tolist() == [660]
    np.testing.assert_allclose(merged.drop_Pa, [200.0], atol=1e-9)


def test_no_warning_when_min_drop_is_above_1p5_noise(rng):
    x = rng.normal(scale=10.0, size=20_000)  # noise rms 10 Pa, estimated within ~1 %
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        find(_trace(x), min_drop_Pa=20.0)  # 2 σ: above 1.5 σ, no warning
    with pytest.warns(UserWarning, match=r"min_drop_Pa=14 is below 1\.5× the noise rms"):
        find(_trace(x), min_drop_Pa=14.0)


def test_plastic_onset_is_the_centre_of_the_first_slow_window():
    # slope 1 Pa/sample, then 0.1 Pa/sample from sample 150: plastic (r1 = 0.1 r0 < 0.5 r0).
    # Naive reference: a least-squares line (np.polyfit) through every window of m = n // 3
    # samples; the onset is the first window slower than 0.5 r0, reported at its centre.
    n = 300
    t = np.arange(n, dtype=np.float64)
    s = np.r_[np.where(t < 150, t, 150 + 0.1 * (t - 150)), 0.0, 0.0]
    out = classify_loading(s, [n - 1], [n], fs=FS)
    assert out.phase.tolist() == ["plastic"]
    m = n // 3
    slopes = [np.polyfit(np.arange(m), s[j:j + m], 1)[0] for j in range(n - m + 1)]
    first = next(j for j, v in enumerate(slopes) if v < 0.5 * 1.0)
    assert out.plastic_onset_sample.tolist() == [first + m // 2]
    # straight-line fits of the first and last thirds: 1e-9 relative, exact lines
    np.testing.assert_allclose(out.loading_rate_start_Pa_per_s, [FS], rtol=1e-9)
    np.testing.assert_allclose(out.loading_rate_end_Pa_per_s, [0.1 * FS], rtol=1e-9)


# --------------------------------------------------------------------------- second pass
# The gaps the first re-run left open (docs/mutation.md, jumps section).


def test_a_float32_force_trace_gives_a_float64_stress():
    # float32 samples times a Python float stay float32 in numpy; the stress must be float64:
    # the float64 product of the samples' exact values (compared exactly: the same two
    # float64 operations)
    v = np.array([0.1, 0.2, 0.3], dtype=np.float32)
    tr = _trace(v.astype(np.float64), unit="V")
    tr.data = v
    st = shear_stress(tr, area_m2=0.0225, calibration_N_per_V=200.0)
    assert st.data.dtype == np.float64
    np.testing.assert_array_equal(st.data, v.astype(np.float64) * (200.0 / 0.0225))


@pytest.mark.parametrize("n", range(1, 13))
@pytest.mark.parametrize("deg", [1, 2])
def test_level_fits_keep_three_samples_per_coefficient(rng, n, deg):
    # _poly_at fits a polynomial of degree min(deg, n // 3 - 1) (at least 3 samples per
    # coefficient; a mean below 6 samples, a line for 6-8). Naive reference: np.polyfit on the
    # raw abscissa with that degree. Random data, so fits of different degrees differ by O(1);
    # 1e-9: two least-squares solutions of a well-conditioned problem (n ≤ 12, degree ≤ 2)
    from aeproc.analysis.jumps import _poly_at

    s = rng.normal(size=n + 10)
    lo, hi = 5, 5 + n
    at = np.array([lo - 1, lo, hi - 1, hi], dtype=np.float64)
    d = min(deg, max(n // 3 - 1, 0))
    ref = np.polyval(np.polyfit(np.arange(lo, hi, dtype=np.float64), s[lo:hi], d), at)
    np.testing.assert_allclose(_poly_at(s, lo, hi, at, deg), ref, rtol=1e-9, atol=1e-9)
    assert np.isnan(_poly_at(s, lo, lo, at, deg)).all()  # no sample: NaN


def test_a_step_at_sample_l_is_seen_by_the_first_statistic():
    # The first defined statistic is D[L] = mean(s[0:L]) − mean(s[L:2L]). A 100 Pa step at
    # sample L = 4 gives D[4] = 100 (exact: binary fractions), the only value ≥ the thresholds
    # 99.9 (both fractions 1): the candidate is the step sample alone. The onset is the sample
    # before it (the last at 100 Pa), the end the step. Levels: fits of ≤ 5 samples are means.
    kw = dict(fs=FS, min_drop_Pa=99.9, window_samples=4, min_separation_samples=0,
              trigger_fraction=1.0, hysteresis=1.0)
    d = find_drops(np.r_[np.full(4, 100.0), np.zeros(60)], level_samples=3, **kw)
    assert d.onset.tolist() == [3]
    assert d.end.tolist() == [4]
    np.testing.assert_allclose(d.drop_Pa, [100.0], atol=1e-9)  # means of flat data
    # level_samples = 4: the before level is the mean of samples 0..3 (sample 0 included)
    d = find_drops(np.r_[104.0, np.full(3, 100.0), np.zeros(60)], level_samples=4, **kw)
    assert d.onset.tolist() == [3]
    np.testing.assert_allclose(d.before_Pa, [101.0], atol=1e-9)  # (104 + 3·100)/4


def test_a_rising_record_does_not_open_a_candidate_before_sample_l():
    # D is undefined (0) before sample L. A record that ends 200 Pa above its start must not
    # get a statistic there (a wrapped-around cumulative sum gives D = 156, 106, 56 Pa at
    # samples 0..2: a candidate at 0, without a before level, merged with the step at 8).
    # Expected: the step 100 → 0 at sample 8 only: onset 7, end 8 (instantaneous drop).
    s = np.r_[np.full(8, 100.0), np.zeros(32), np.full(24, 300.0)]
    d = find_drops(s, fs=FS, min_drop_Pa=50.0, window_samples=4, min_separation_samples=8,
                   level_samples=3)
    assert d.onset.tolist() == [7]
    assert d.end.tolist() == [8]
    np.testing.assert_allclose(d.drop_Pa, [100.0], atol=1e-9)  # means of flat data


def _naive_statistic(s, L):
    D = np.zeros(s.size)
    for i in range(L, s.size - L + 1):
        D[i] = np.mean(s[i - L : i]) - np.mean(s[i : i + L])
    return D


def test_onset_and_end_are_the_10_and_90_percent_crossings_of_a_ramp():
    # 100 Pa → 0 over a ramp 95, 85, …, 5 (samples 64..73), L = 16 > the ramp, default
    # thresholds: the candidate opens and closes on the flat levels, so the levels are 100 and
    # 0 Pa (to round-off). Onset: the last sample ≥ 100 − 10 = 90 before the step (95 at 64);
    # end: the first sample ≤ 0 + 10 (5 at 73). The margins are 5 Pa, far above round-off.
    s = np.r_[np.full(64, 100.0), 95.0 - 10.0 * np.arange(10), np.full(64, 0.0)]
    step = int(np.argmax(_naive_statistic(s, 16)))
    assert 64 < step <= 73  # the naive step lies between the two crossings
    d = find_drops(s, fs=FS, min_drop_Pa=50.0, window_samples=16, min_separation_samples=0,
                   level_samples=3)
    assert d.onset.tolist() == [64]
    assert d.end.tolist() == [73]
    np.testing.assert_allclose(d.before_Pa, [100.0], atol=1e-9)  # fits of flat data
    np.testing.assert_allclose(d.after_Pa, [0.0], atol=1e-9)


def test_fall_backs_when_no_candidate_sample_crosses_10_percent():
    # The same kind of ramp (90, 80, 70, 60, 45, 40, 30, 20, 10 at 64..72), L = 16, thresholds
    # 80 Pa (both fractions 1). Naive statistic (by hand): D ≥ 80 exactly on 66..71, maximum
    # 84.69 at 68 (next 84.06 at 69). Levels: means of 3 samples (fits of < 6 samples),
    # before = mean(100, 90, 80) = 90, after = mean(10, 0, 0) = 10/3, drop 86.67 ≥ 80; the
    # 10 % lines are 81.33 and 12: no candidate sample before the step is above (70, 60), none
    # from it is below (45 … 20). Fall-backs: onset = the sample before the step (67), end =
    # the step (68).
    s = np.r_[np.full(64, 100.0), [90.0, 80, 70, 60, 45, 40, 30, 20, 10], np.full(64, 0.0)]
    D = _naive_statistic(s, 16)
    assert np.flatnonzero(D >= 80.0).tolist() == list(range(66, 72))
    assert int(np.argmax(D)) == 68
    d = find_drops(s, fs=FS, min_drop_Pa=80.0, window_samples=16, min_separation_samples=0,
                   level_samples=3, trigger_fraction=1.0, hysteresis=1.0)
    assert d.onset.tolist() == [67]
    assert d.end.tolist() == [68]
    np.testing.assert_allclose(d.before_Pa, [90.0], atol=1e-9)  # means of 3 samples
    np.testing.assert_allclose(d.after_Pa, [10.0 / 3.0], atol=1e-9)


@pytest.mark.parametrize(("trigger_fraction", "hysteresis"), [(0.5, 0.5), (1.0, 1.0)])
def test_an_instantaneous_step_on_a_ramp_has_end_onset_plus_1(trigger_fraction, hysteresis):
    # Loading at 2 Pa/sample, a 500 Pa step at sample 200: s = 1000 + 2i before, 500 + 2i
    # from 200. Whatever the thresholds, the onset is the last sample before the step (199)
    # and the end the first after (200): end = onset + 1, and the levels are the loading lines
    # at those samples (1398 and 900 Pa). With both fractions 1 (thresholds 480 Pa) the
    # candidate is the step sample alone (D = 500 − 2·8 = 484 there, 422.5 and 420.5 beside).
    # 1e-9 relative: quadratic / straight fits of exact lines
    x = np.arange(400.0)
    s = np.where(x < 200, 1000 + 2 * x, 500 + 2 * x)
    d = find_drops(s, fs=FS, min_drop_Pa=480.0, window_samples=8, min_separation_samples=0,
                   level_samples=32, trigger_fraction=trigger_fraction, hysteresis=hysteresis)
    assert d.onset.tolist() == [199]
    assert d.end.tolist() == [200]
    np.testing.assert_allclose(d.before_Pa, [1398.0], rtol=1e-9)
    np.testing.assert_allclose(d.after_Pa, [900.0], rtol=1e-9)


def test_find_reports_a_positive_duration_for_a_step_at_the_candidate_start():
    # the case that gave onset = end = 64 and duration 0 before the fix: a 100 Pa step,
    # L = 4, level 3 samples, both fractions 1 (the candidate is the step sample alone)
    jumps = find(_trace(_step(64, 64)), min_drop_Pa=99.9, window_s=4 / FS,
                 level_window_s=3 / FS, min_separation_s=0.0, trigger_fraction=1.0,
                 hysteresis=1.0)
    assert jumps.onset_sample.tolist() == [63]
    assert jumps.end_sample.tolist() == [64]
    assert jumps.duration_s.tolist() == [1 / FS]


@pytest.mark.parametrize(("sep", "onsets", "drops"), [
    (3, [99, 299, 309], [100.0, 100.0, 100.0]),  # gap 3 = sep: not closer, separate jumps
    (4, [99, 299], [100.0, 200.0]),  # gap 3 < sep: the last two steps are one jump
])
def test_candidates_exactly_min_separation_apart_are_separate(sep, onsets, drops):
    # 100 Pa steps at samples 100, 300 and 310 (300 → 200 → 100 → 0 Pa), L = 4, default
    # thresholds 25 / 12.5 Pa: D = 100·(1 − k/4) k samples before a step, so each candidate is
    # [step − 3, step + 4) and the last two are 307 − 304 = 3 samples apart. The first is far
    # from both (the gap is measured to the previous candidate, not to the first).
    s = np.r_[np.full(100, 300.0), np.full(200, 200.0), np.full(10, 100.0), np.zeros(200)]
    d = find_drops(s, fs=FS, min_drop_Pa=50.0, window_samples=4, min_separation_samples=sep,
                   level_samples=3)
    assert d.onset.tolist() == onsets
    np.testing.assert_allclose(d.drop_Pa, drops, atol=1e-9)  # fits of flat data


def test_drops_below_1_pa_are_found():
    # only the ratio to min_drop_Pa matters: a 0.75 Pa step with min_drop_Pa = 0.5 is found
    # like a 75 Pa step with min_drop_Pa = 50
    d = find_drops(_step(64, 64, high=0.75), fs=FS, min_drop_Pa=0.5, window_samples=4,
                   min_separation_samples=0, level_samples=3)
    assert d.onset.tolist() == [63]
    np.testing.assert_allclose(d.drop_Pa, [0.75], atol=1e-12)  # fits of flat data


def test_a_candidate_whose_levels_do_not_drop_is_not_a_jump():
    # 60 Pa for 5 samples, then −100 Pa; L = 7: the step lies before the first statistic. The
    # candidate is 7..11 (D = 114.3, 91.4, 68.6, 45.7, 22.9 ≥ 2.5 Pa), its before line is the
    # least-squares line through samples 0..6 (7 samples: degree 1), 14.29 − 28.57 (i − 3), and
    # its after level −100: before − after over the candidate is 0, −28.6, −57.1, −85.7,
    # −114.3, median −57.1 ≤ 0, so the candidate is rejected — although the lines' values at
    # the fall-back onset 6 and end 7 differ by −71.4 + 100 = 28.6 Pa ≥ min_drop_Pa.
    s = np.r_[np.full(5, 60.0), np.full(25, -100.0)]
    d = find_drops(s, fs=FS, min_drop_Pa=10.0, window_samples=7, min_separation_samples=3,
                   level_samples=7, trigger_fraction=0.25, hysteresis=1.0)
    assert d.drop_Pa.size == 0


def test_the_10_percent_line_follows_the_loading_slope_sample_by_sample():
    # loading 1000 + 2i Pa up to sample 199, then 1351 (1 Pa above the 10 % line at 200,
    # 1400 − 50 = 1350, but 1 Pa below the line's value one sample later, 1352), 1100, and
    # 500 + 2i from 202 on: a 500 Pa drop. The onset is the last sample ≥ its own
    # before-line − 10 % — sample 200 — not 199. Margins of 1 Pa, far above the round-off of
    # quadratic fits of exact lines (1e-9 relative below).
    x = np.arange(400.0)
    s = np.where(x < 200, 1000 + 2 * x, 500 + 2 * x)
    s[200], s[201] = 1351.0, 1100.0
    d = find_drops(s, fs=FS, min_drop_Pa=400.0, window_samples=8, min_separation_samples=0,
                   level_samples=32)
    assert d.onset.tolist() == [200]
    assert d.end.tolist() == [202]  # first sample ≤ after line + 50 (904 ≤ 954; 1100 is not)
    np.testing.assert_allclose(d.before_Pa, [1400.0], rtol=1e-9)
    np.testing.assert_allclose(d.after_Pa, [904.0], rtol=1e-9)
