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
    plain = _trace(_step(640, 640), unit=None)
    jumps = find(plain, min_drop_Pa=99.0, window_s=8 / FS, level_window_s=32 / FS,
                 min_separation_s=8 / FS, trigger_fraction=1.0, hysteresis=1.0)
    # thresholds 99 Pa and D = 100 Pa at the step only: hysteresis = 1 keeps the candidate to
    # the step sample alone; the default 0.5 opens it
    # earlier (see the defaults test): the onsets differ, so the option must reach find_drops
    ref = find_drops(plain.data, fs=FS, min_drop_Pa=99.0, window_samples=8,
                     min_separation_samples=8, level_samples=32, trigger_fraction=1.0,
                     hysteresis=1.0)
    half = find_drops(plain.data, fs=FS, min_drop_Pa=99.0, window_samples=8,
                      min_separation_samples=8, level_samples=32, trigger_fraction=1.0)
    assert ref.onset.tolist() != half.onset.tolist()
    assert jumps.onset_sample.tolist() == ref.onset.tolist()
    assert jumps.attrs["hysteresis"] == 1.0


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
