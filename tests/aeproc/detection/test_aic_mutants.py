"""Boundaries of ``aeproc/detection/aic.py`` that mutation testing asks for (docs/mutation.md).

The reference pick is Maeda's AIC from its definition, one ``np.var`` per split (the same
independent O(N²) reference as tests/aeproc/detection/test_aic.py, repeated here so this
file stands alone). Picks are sample indices: compared with ``==``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from aeproc.core.errors import AeprocError
from aeproc.detection.aic import MIN_WINDOW, aic_curve, aic_onsets, aic_pick, aic_windows
from aeproc.detection.hits import HitWindows


def naive_pick(x, floor_rel=1e-12):
    x = np.asarray(x, dtype=np.float64)
    n, floor = x.size, floor_rel * np.var(x)
    best, k_best = np.inf, -1
    for k in range(2, n - 2):
        v = k * np.log(max(np.var(x[:k]), floor)) + (n - k - 1) * np.log(
            max(np.var(x[k + 1:]), floor))
        if floor > 0 and v < best:
            best, k_best = v, k
    return k_best


def test_a_window_of_exactly_min_window_samples_is_picked_and_one_less_is_not():
    assert MIN_WINDOW == 5
    x = np.array([0.0, 0.01, -0.01, 0.02, 3.0, -2.5, 2.0, 0.0, 0.1, -0.1])
    w5 = HitWindows(start=[0], trigger=[4], peak=[4], end=[4])  # lo = 0, hi = 4: 5 samples
    got = aic_onsets(x, w5, pretrigger_samples=4, post_samples=0)
    assert got.tolist() == [naive_pick(x[0:5])]
    w4 = w5  # with pretrigger 3: lo = 1, hi = 4: 4 samples
    assert aic_onsets(x, w4, pretrigger_samples=3, post_samples=0).tolist() == [4]
    assert aic_pick(x[:4]) == -1
    assert aic_pick(x[:5]) == naive_pick(x[:5])


def test_batches_of_one_row_equal_one_batch(rng):
    x = 0.05 * rng.standard_normal(3000)
    trig = np.array([300, 900, 1500, 2400])
    for t, n_sig in zip(trig, [40, 200, 70, 500], strict=True):
        x[t:t + n_sig] += np.sin(0.4 * np.arange(n_sig))
    w = HitWindows(start=trig - 50, trigger=trig, peak=trig + 5, end=trig + 30)
    kw = dict(pretrigger_samples=60, post_samples=25)
    one = aic_onsets(x, w, batch_samples=1, **kw)
    assert one.tolist() == aic_onsets(x, w, **kw).tolist()
    lo, hi = aic_windows(w, n_total=x.size, **kw)
    assert one.tolist() == [lo[i] + naive_pick(x[lo[i]:hi[i] + 1]) for i in range(4)]


@pytest.mark.parametrize("floor_rel", [0.0, 1.0, -1e-12, np.nan, np.inf])
def test_floor_rel_outside_the_open_unit_interval_is_named(floor_rel):
    with pytest.raises(AeprocError, match=r"^floor_rel must be in \(0, 1\), got"):
        aic_curve(np.arange(10.0), floor_rel=floor_rel)


def test_floor_rel_just_inside_is_accepted():
    x = np.r_[np.zeros(10), np.ones(10)]
    assert np.isfinite(aic_curve(x, floor_rel=0.999)).any()
    assert np.isfinite(aic_curve(x, floor_rel=1e-300)).any()


def test_curve_shape_and_empty_input():
    with pytest.raises(AeprocError, match=r"^x must be 1-D, got shape \(2, 3\)$"):
        aic_curve(np.zeros((2, 3)))
    e = aic_curve([])
    assert e.shape == (0,)
    assert aic_pick([]) == -1


@pytest.mark.parametrize(("kw", "match"), [
    (dict(pretrigger_samples=True), r"pretrigger_samples must be an integer ≥ 0, got True"),
    (dict(pretrigger_samples=2.5), r"pretrigger_samples must be an integer ≥ 0, got 2.5"),
    (dict(pretrigger_samples=5, post_samples=-1), r"post_samples must be an integer ≥ 0, got -1"),
])
def test_window_options_are_named(kw, match):
    w = HitWindows(start=[0], trigger=[5], peak=[6], end=[9])
    with pytest.raises(AeprocError, match=match):
        aic_windows(w, n_total=10, **kw)


def test_windows_must_lie_in_the_record_and_the_last_sample_is_inside():
    w = HitWindows(start=[0], trigger=[5], peak=[6], end=[9])
    lo, hi = aic_windows(w, pretrigger_samples=0, n_total=10)  # end = n_total - 1: inside
    assert lo.tolist() == [5]
    assert hi.tolist() == [6]
    with pytest.raises(AeprocError, match=r"hit windows must lie in the record's 9 samples"):
        aic_windows(w, pretrigger_samples=0, n_total=9)
    neg = HitWindows(start=[0], trigger=[-1], peak=[0], end=[3])
    with pytest.raises(AeprocError, match=r"record's 10 samples"):
        aic_windows(neg, pretrigger_samples=0, n_total=10)


def naive_curve(x, floor_rel):
    x = np.asarray(x, dtype=np.float64)
    n, floor = x.size, floor_rel * np.var(x)
    out = np.full(n, np.inf)
    for k in range(2, n - 2):
        out[k] = k * np.log(max(np.var(x[:k]), floor)) + (n - k - 1) * np.log(
            max(np.var(x[k + 1:]), floor))
    return out


@pytest.mark.parametrize("floor_rel", [1e-12, 1e-3, 0.5])
def test_the_variance_floor_is_floor_rel_times_the_window_variance(floor_rel):
    # zeros, then a wave: the left variances are 0, so every left term is the floor's log
    x = np.r_[np.zeros(30), np.sin(0.9 * np.arange(40)) * np.linspace(0.1, 1, 40)]
    ref = naive_curve(x, floor_rel)
    got = aic_curve(x, floor_rel=floor_rel)
    fin = np.isfinite(ref)
    np.testing.assert_array_equal(np.isfinite(got), fin)
    # 1e-9: prefix-sum variances against np.var (see test_aic.py); values are O(N·|log var|)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-9, atol=1e-9 * x.size)
    assert aic_pick(x, floor_rel=floor_rel) == int(np.argmin(ref))


def test_a_pick_uses_its_floor_rel():
    # a ramp out of exact zeros: a higher floor moves the pick to where the wave exceeds it
    x = np.r_[np.zeros(50), np.geomspace(1e-9, 1.0, 50)]
    picks = {f: aic_pick(x, floor_rel=f) for f in (1e-12, 1e-2)}
    assert picks[1e-12] == int(np.argmin(naive_curve(x, 1e-12)))
    assert picks[1e-2] == int(np.argmin(naive_curve(x, 1e-2)))
    assert picks[1e-12] != picks[1e-2]


def test_curve_is_float64_without_warnings_and_one_sample_is_undefined():
    x = np.r_[np.zeros(10), np.ones(10)].astype(np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # log(0) and 0/0 in undefined entries stay silent
        c = aic_curve(x)
        aic_curve(np.ones(12))
    assert c.dtype == np.float64
    np.testing.assert_allclose(c, aic_curve(x.astype(np.float64)), rtol=0)
    one = aic_curve([1.0])
    assert one.shape == (1,)
    assert one[0] == np.inf
    with pytest.raises(AeprocError, match=r"^x holds non-finite samples; the AIC needs "
                                          r"finite ones$"):
        aic_curve([1.0, np.nan])


def test_default_post_samples_is_zero_and_a_hit_may_trigger_at_sample_zero():
    w = HitWindows(start=[0], trigger=[0], peak=[0], end=[9])
    lo, hi = aic_windows(w, pretrigger_samples=5, n_total=10)
    assert lo.tolist() == [0]
    assert hi.tolist() == [0]  # max(peak, trigger + 0): the default adds nothing


def test_the_default_record_name_is_x():
    x = np.ones(20)
    x[3] = np.nan
    w = HitWindows(start=[0], trigger=[5], peak=[6], end=[9])
    with pytest.raises(AeprocError, match=r"^x holds a non-finite sample at index 3"):
        aic_onsets(x, w, pretrigger_samples=5, post_samples=0)


def test_a_record_that_is_not_1d_is_named():
    w = HitWindows(start=[0], trigger=[1], peak=[1], end=[2])
    with pytest.raises(AeprocError, match=r"^x must be 1-D, got shape \(2, 5\)"):
        aic_onsets(np.zeros((2, 5)), w, pretrigger_samples=1, post_samples=0)
    with pytest.raises(AeprocError, match=r"^rec must be 1-D"):
        aic_onsets(np.zeros((2, 5)), w, pretrigger_samples=1, post_samples=0, name="rec")


def _two_hits(rng):
    x = 0.05 * rng.standard_normal(400)
    for t in (50, 250):
        x[t:t + 40] += np.sin(0.7 * np.arange(40))
    return x, HitWindows(start=[50, 250], trigger=[50, 250], peak=[60, 260], end=[80, 280])


def test_a_non_finite_sample_of_the_record_is_named_with_its_value(rng):
    # an array the compiled pass reads directly: the message is read_block's, with the value
    x, w = _two_hits(rng)
    x[240] = np.nan  # in the second window (lo = 250 - 30 = 220 … hi = 260)
    with pytest.raises(AeprocError, match=r"^rec holds a non-finite sample at index 240: "
                                          r"np\.float64\(nan\); samples must be finite"):
        aic_onsets(x, w, pretrigger_samples=30, post_samples=5, name="rec")


@pytest.mark.parametrize("bad", [240, 220, 260, 20, 60])
def test_a_source_read_end_to_end_names_the_record_index_of_its_non_finite_sample(rng, bad):
    # an object array is not checked when read (not a float dtype) and is widened to float64
    # end to end: the bad sample's index in the packed windows must be mapped back to the
    # record (the second window, 220…260, is packed after the first one's 41 samples, 20…60:
    # 240 left unmapped would read 61). The first and last sample of each window are the
    # edges of the packed index's lookup (a first sample belongs to its own window)
    x, w = _two_hits(rng)
    xo = x.astype(object)
    xo[bad] = float("nan")
    with pytest.raises(AeprocError, match=rf"^rec holds a non-finite sample at index {bad}$"):
        aic_onsets(xo, w, pretrigger_samples=30, post_samples=5, name="rec")
    xo[bad] = x[bad]  # finite again: the same picks as the float64 array (exact: same values)
    kw = dict(pretrigger_samples=30, post_samples=5)
    assert aic_onsets(xo, w, **kw).tolist() == aic_onsets(x, w, **kw).tolist()


@pytest.mark.parametrize("dtype", [np.float16, np.longdouble])
def test_records_the_compiled_passes_cannot_read_give_the_float64_picks(rng, dtype):
    # numba has no float16 or long double: such records are widened to float64 first. The
    # reference is the definition (naive_pick) on the float64 values of the same samples;
    # picks are sample indices, compared exactly
    x, w = _two_hits(rng)
    x = x.astype(dtype)
    x64 = x.astype(np.float64)
    kw = dict(pretrigger_samples=30, post_samples=5)
    lo, hi = aic_windows(w, n_total=x.size, **kw)
    expected = [int(lo[i]) + naive_pick(x64[lo[i]:hi[i] + 1]) for i in range(2)]
    assert aic_onsets(x, w, **kw).tolist() == expected


def test_a_non_finite_first_sample_of_the_record_is_refused(rng):
    # the compiled pass reports the bad sample's index, 0 here: index 0 is a bad sample too
    x, w = _two_hits(rng)
    x[0] = np.inf
    with pytest.raises(AeprocError, match=r"^x holds a non-finite sample at index 0: "):
        aic_onsets(x, w, pretrigger_samples=50, post_samples=5)  # lo = max(50 - 50, 0) = 0


def test_a_big_endian_record_names_itself_at_its_non_finite_sample(rng):
    # a big-endian array is read window by window (not by the compiled pass): the reader's
    # message must carry the record's name and index
    x, w = _two_hits(rng)
    x[240] = np.nan
    with pytest.raises(AeprocError, match=r"^rec holds a non-finite sample at index 240: "):
        aic_onsets(x.astype(">f8"), w, pretrigger_samples=30, post_samples=5, name="rec")
