"""Gaps found by mutation testing of ``aeproc/detection/hits.py`` (docs/mutation.md).

The reference is a sample-by-sample state machine written from the module docstring's
definitions (crossing, HDT, maximum duration, HLT, PDT, pretrigger), independent of the
vectorised grouper: hypothesis compares the two, and the chunked run with the whole run,
at every block size, so every block edge (including one that falls on the first crossing
after a maximum-duration split) is exercised.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aeproc.core.errors import AeprocError
from aeproc.detection.hits import (
    HitWindows,
    amplitude_dBAE,
    crossing_mask,
    find_peaks,
    peak_index,
    resolve_threshold,
    seconds_to_samples,
    threshold_from_dBAE,
    threshold_hits,
)


def naive_hits(x, thr, n_hdt, n_hlt, n_max, n_pdt, n_pre):
    """(start, trigger, peak, end) lists from the definitions, one sample at a time."""
    a = np.abs(np.asarray(x, dtype=np.float64))
    dead_until = -(10**9)
    hits = []
    open_ = None
    for i in range(len(a)):
        if a[i] < thr:
            continue
        if open_ is not None:
            s, e = open_
            if i - e <= n_hdt and (n_max is None or i < s + n_max):
                open_ = (s, i)
                continue
            close = e + n_hdt + 1 if n_max is None else min(e + n_hdt + 1, s + n_max)
            hits.append(open_)
            dead_until = close + n_hlt
            open_ = None
        if i >= dead_until:
            open_ = (i, i)
    if open_ is not None:
        hits.append(open_)
    out = []
    for s, e in hits:
        seg = a[s : e + 1]
        best, k_best = seg[0], 0
        for k in range(1, len(seg)):
            if seg[k] > best:  # a new maximum (ties keep the earlier sample)
                if n_pdt is not None and k - k_best > n_pdt:
                    break  # the PDT expired before this maximum: the peak is fixed
                best, k_best = seg[k], k
        out.append((max(s - n_pre, 0), s, s + k_best, e))
    return out


def as_tuples(w: HitWindows):
    return list(zip(w.start.tolist(), w.trigger.tolist(), w.peak.tolist(), w.end.tolist(),
                    strict=True))


records = st.lists(st.integers(-3, 3), min_size=1, max_size=60)


@settings(max_examples=60, deadline=None)
@given(
    values=records,
    thr=st.sampled_from([0.5, 1.0, 2.0, 2.5, 3.0]),  # 1, 2, 3: exactly equal to samples
    n_hdt=st.integers(1, 5),
    n_hlt=st.integers(0, 4),
    n_max=st.one_of(st.none(), st.integers(1, 8)),
    n_pdt=st.one_of(st.none(), st.integers(1, 4)),
    n_pre=st.integers(0, 3),
    dtype=st.sampled_from([np.float64, np.float32]),
    data=st.data(),
)
def test_matches_the_definitions_and_every_block_size(
    values, thr, n_hdt, n_hlt, n_max, n_pdt, n_pre, dtype, data
):
    # small integers are exact in float32 and float64: the comparison is exact, no tolerance
    x = np.asarray(values, dtype=dtype)
    opts = dict(fs=1.0, threshold_V=thr, hdt_s=n_hdt, hlt_s=n_hlt, max_duration_s=n_max,
                pdt_s=n_pdt, pretrigger_s=n_pre)
    expected = naive_hits(x, thr, n_hdt, n_hlt, n_max, n_pdt, n_pre)
    assert as_tuples(threshold_hits(x, chunk_samples=None, **opts)) == expected
    chunk = data.draw(st.integers(1, len(x)), label="chunk_samples")
    assert as_tuples(threshold_hits(x, chunk_samples=chunk, **opts)) == expected


@pytest.mark.parametrize("chunk", [1, 2, 3, 4, 5, 6, 7, 8, None])
def test_max_duration_reached_at_the_first_crossing_of_a_new_block(chunk):
    # crossings at 0..9 every sample, max duration 4 samples, no lockout: hits [0, 3],
    # [4, 7], [8, 9]; with chunk 4 the split falls exactly on the first crossing of a block
    x = np.ones(10)
    w = threshold_hits(x, fs=1.0, threshold_V=1.0, hdt_s=2, max_duration_s=4,
                       chunk_samples=chunk)
    assert w.trigger.tolist() == [0, 4, 8]
    assert w.end.tolist() == [3, 7, 9]


def test_hit_at_sample_zero_and_single_sample_hits():
    x = np.zeros(20)
    x[[0, 10, 19]] = [2.0, -2.0, 2.0]
    w = threshold_hits(x, fs=1.0, threshold_V=2.0, hdt_s=3, pretrigger_s=5)
    assert w.trigger.tolist() == [0, 10, 19]
    assert w.end.tolist() == w.trigger.tolist() == w.peak.tolist()  # single samples
    assert w.start.tolist() == [0, 5, 14]  # pretrigger 5, clipped at sample 0


def test_hit_right_after_a_lockout_whose_previous_sample_is_above():
    # maximum duration 3: one hit 0..2, closed at min(2 + 1 + 1, 0 + 3) = 3; lockout 3
    # samples → dead until 6; samples 3..5 are ignored, 6 (previous sample 5 above, inside
    # the lockout) triggers a new hit that runs to the last crossing, 7
    x = np.array([1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0], dtype=float)
    w = threshold_hits(x, fs=1.0, threshold_V=1.0, hdt_s=1, hlt_s=3, max_duration_s=3)
    assert w.trigger.tolist() == [0, 6]
    assert w.end.tolist() == [2, 7]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_a_sample_exactly_at_the_threshold_crosses(dtype):
    v = dtype(0.1)  # not a round number in binary: the threshold is this exact value
    x = np.array([0, v, 0, -v, 0], dtype=dtype)
    assert crossing_mask(x, float(v)).tolist() == [False, True, False, True, False]
    # the next float64 above the sample: the sample is below, in either dtype
    above = float(np.nextafter(np.float64(v), np.inf))
    assert not crossing_mask(x, above).any()


def test_float32_threshold_between_two_float32_steps_is_not_rounded_down():
    v = np.float32(0.3)
    nxt = np.nextafter(v, np.float32(np.inf))
    # a float64 threshold a quarter of the step above v rounds to v in float32: a naive
    # float32 comparison would count v as a crossing, the exact one must not
    thr = float(v) + 0.25 * (float(nxt) - float(v))
    assert np.float32(thr) == v
    x = np.array([v, nxt, -v, -nxt], dtype=np.float32)
    assert crossing_mask(x, thr).tolist() == [False, True, False, True]


def test_threshold_and_amplitude_in_dbae_are_inverse_with_gain():
    # 40 dB_AE at the sensor = 100 µV; +20 dB of gain → 1 mV recorded
    assert threshold_from_dBAE(40.0, gain_dB=20.0) == pytest.approx(1e-3, rel=1e-12)
    assert threshold_from_dBAE(40.0) == pytest.approx(1e-4, rel=1e-12)
    # amplitude back to dB_AE at the sensor: rel 1e-12 = a few ulps of log10 / pow
    assert amplitude_dBAE(1e-3, gain_dB=20.0) == pytest.approx(40.0, rel=1e-12)
    assert amplitude_dBAE(1e-4) == pytest.approx(40.0, rel=1e-12)
    with pytest.raises(AeprocError, match=r"threshold_dBAE must be finite, got nan"):
        threshold_from_dBAE(math.nan)


def test_gain_reaches_the_threshold_of_threshold_hits():
    x = np.zeros(10)
    x[3], x[6] = 2e-3, 5e-4  # 40 dB_AE + 20 dB gain = 1 mV: only sample 3 crosses
    w = threshold_hits(x, fs=1.0, threshold_dBAE=40.0, gain_dB=20.0, hdt_s=1)
    assert w.trigger.tolist() == [3]


def test_resolve_threshold_needs_exactly_one_and_a_positive_value():
    assert resolve_threshold(0.25, None) == 0.25
    with pytest.raises(AeprocError, match=r"exactly one of threshold_V and threshold_dBAE"):
        resolve_threshold(None, None)
    with pytest.raises(AeprocError, match=r"exactly one of threshold_V and threshold_dBAE"):
        resolve_threshold(1.0, 40.0)
    for bad in (0.0, -1.0, math.inf):
        with pytest.raises(AeprocError, match=r"threshold_V must be finite and > 0, got"):
            resolve_threshold(bad, None)


def test_seconds_to_samples_rounds_and_names_the_option_and_unit():
    assert seconds_to_samples("hdt_s", 2.6e-6, 1e6, minimum=1) == 3
    assert seconds_to_samples("hlt_s", 0.0, 1e6) == 0
    assert seconds_to_samples("pdt_s", None, 1e6, minimum=1, none=7) == 7
    with pytest.raises(AeprocError, match=r"pdt_s must be finite and > 0 s, got 0"):
        seconds_to_samples("pdt_s", 0, 1e6, minimum=1)
    with pytest.raises(AeprocError, match=r"hlt_s must be finite and ≥ 0 s, got -1"):
        seconds_to_samples("hlt_s", -1, 1e6)
    with pytest.raises(AeprocError, match=r"hdt_s=1e-07 s is 0.1 samples at fs=1e\+06 Hz; "
                                          r"it must round to at least 1 sample"):
        seconds_to_samples("hdt_s", 1e-7, 1e6, minimum=1)


@pytest.mark.parametrize("fs", [0.0, -1.0, math.nan, math.inf])
def test_a_bad_fs_is_named_with_its_unit(fs):
    with pytest.raises(AeprocError, match=r"fs.*Hz"):
        threshold_hits(np.ones(4), fs=fs, threshold_V=0.5)


def test_hit_windows_of_unequal_lengths_are_the_projects_error():
    with pytest.raises(AeprocError, match=r"equal lengths, got \[1, 2\]"):
        HitWindows([0], [0], [0], [0, 1])
    w = HitWindows([0, 5], [1, 6], [2, 7], [3, 8])
    assert as_tuples(w.shifted(10)) == [(10, 11, 12, 13), (15, 16, 17, 18)]
    both = HitWindows.concat([w, w.shifted(100)])
    assert both.trigger.tolist() == [1, 6, 101, 106]
    assert len(both) == 4
    assert len(HitWindows.concat([])) == 0


def test_peak_index_pdt_boundaries():
    a = np.array([1.0, 3.0, 2.0, 2.0, 2.0, 5.0])
    # the new maximum at 5 comes 4 samples after the one at 1: PDT 4 keeps it, 3 does not
    assert peak_index(a, 4) == 5
    assert peak_index(a, 3) == 1
    assert peak_index(a, None) == 5
    assert peak_index(np.array([2.0, 2.0]), 1) == 0  # a tie keeps the earlier sample
    assert peak_index(np.array([4.0]), 1) == 0  # a single-sample hit


def test_amplitude_dbae_of_zero_is_minus_inf_without_a_warning_and_float64():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the divide-by-zero of log10(0) is silenced on purpose
        out = amplitude_dBAE(np.array([0.0, 1e-6], dtype=np.float32))
    assert out[0] == -np.inf
    # float32(1e-6) is not 1 µV: the float64 value of the float32 sample, in float64 (==)
    assert out[1] == 20.0 * np.log10(np.float64(np.float32(1e-6)) / 1e-6)
    assert out.dtype == np.float64  # float32 amplitudes are converted, not kept in float32


def test_find_peaks_returns_int64_and_refuses_unequal_bounds():
    x = np.array([0.0, 1.0, 3.0, 2.0, 0.0, 5.0, 4.0])
    p = find_peaks(x, np.array([1, 5]), np.array([3, 6]))
    assert p.dtype == np.int64
    assert p.tolist() == [2, 5]
    with pytest.raises(ValueError, match="zip"):
        find_peaks(x, np.array([1, 5]), np.array([3]))


def naive_track_hits(x, edges, levels, n_hdt):
    """Crossings against each sample's own window threshold, grouped by HDT only."""
    thr = np.repeat(levels, np.diff(edges))
    c = np.flatnonzero(np.abs(x) >= thr)
    hits = []
    for i in c.tolist():
        if hits and i - hits[-1][1] <= n_hdt:
            hits[-1][1] = i
        else:
            hits.append([i, i])
    return [tuple(h) for h in hits]


@settings(max_examples=40, deadline=None)
@given(values=st.lists(st.integers(-3, 3), min_size=2, max_size=40), data=st.data())
def test_threshold_track_compares_each_sample_with_its_window(values, data):
    x = np.asarray(values, dtype=float)
    n = len(x)
    cuts = sorted(data.draw(st.sets(st.integers(1, n - 1), max_size=4), label="cuts"))
    edges = np.array([0, *cuts, n])
    levels = np.array(data.draw(st.lists(st.sampled_from([1.0, 2.0, 2.5, 3.0]),
                                         min_size=len(edges) - 1, max_size=len(edges) - 1)))
    chunk = data.draw(st.integers(1, n), label="chunk")
    w = threshold_hits(x, fs=1.0, threshold_V=99.0, hdt_s=2, chunk_samples=chunk,
                       threshold_track=(edges, levels))
    got = list(zip(w.trigger.tolist(), w.end.tolist(), strict=True))
    assert got == naive_track_hits(x, edges, levels, 2)


@pytest.mark.parametrize(("track", "match"), [
    (([0, 5], [1.0]), r"x: threshold_track must be increasing edges from 0 to 10"),
    (([1, 10], [1.0]), r"from 0 to 10 and one threshold per window, got 2 edges"),
    (([0, 5, 5, 10], [1.0, 1.0, 1.0]), r"increasing edges"),
    (([0, 10], [1.0, 2.0]), r"got 2 edges and \(2,\) thresholds"),
    (([0], []), r"got 1 edges"),
    (([[0, 5], [5, 10]], [1.0]), r"threshold_track must be increasing edges"),  # 2-D edges
    (([0, 5, 10], [1.0, 0.0]), r"x: every threshold of threshold_track must be finite and > 0"),
    (([0, 10], [np.nan]), r"every threshold of threshold_track must be finite and > 0"),
])
def test_a_bad_threshold_track_is_named(track, match):
    with pytest.raises(AeprocError, match=match):
        threshold_hits(np.ones(10), fs=1.0, threshold_track=track)


@pytest.mark.parametrize("dtype", [np.float16, np.longdouble, ">f8"])
def test_records_the_compiled_passes_cannot_read_give_the_float64_results(dtype):
    # numba has no float16 or long double: such records (and big-endian ones) are read into
    # float64 first. Small integers and halves are exact in every one of these types, so the
    # result is compared exactly (==) with the definitions' reference on the float64 values.
    rng = np.random.default_rng(7)
    x64 = rng.integers(-6, 7, 300) / 2.0
    x = x64.astype(dtype)
    opts = dict(fs=1.0, threshold_V=2.5, hdt_s=3, hlt_s=1, max_duration_s=20, pdt_s=2,
                pretrigger_s=2)
    got = threshold_hits(x, chunk_samples=64, **opts)
    assert as_tuples(got) == naive_hits(x64, 2.5, 3, 1, 20, 2, 2)
    assert len(got) > 5  # the case has hits
    np.testing.assert_array_equal(find_peaks(x, got.trigger, got.end, n_pdt=2), got.peak)


def naive_peak(a, n_pdt):
    """The PDT definition, one sample at a time (as in naive_hits)."""
    best, k_best = a[0], 0
    for k in range(1, len(a)):
        if a[k] > best:
            if n_pdt is not None and k - k_best > n_pdt:
                break
            best, k_best = a[k], k
    return k_best


@pytest.mark.parametrize("n_pdt", [0, 1, 2, None])
def test_peak_index_of_short_hits_follows_the_definition_for_every_pdt(n_pdt):
    # every hit of 1…4 samples of values 1…3 (ties included): the sample-by-sample
    # definition, the NumPy peak_index and the compiled find_peaks agree exactly (indices).
    # PDT 0 (a new maximum one sample later is already too late) tells the two-sample hit
    # [1, 3] (peak 0) from the maximum (peak 1)
    import itertools

    for size in range(1, 5):
        for vals in itertools.product([1.0, 2.0, 3.0], repeat=size):
            a = np.array(vals)
            want = naive_peak(a, n_pdt)
            assert peak_index(a, n_pdt) == want, (vals, n_pdt)
            got = find_peaks(a, np.array([0]), np.array([size - 1]), n_pdt=n_pdt)
            assert got.tolist() == [want], (vals, n_pdt)
    assert peak_index(np.array([1.0, 3.0]), 0) == 0


def test_resolve_threshold_default_gain_is_zero_and_its_message_starts_the_error():
    # 40 dB_AE = 100 µV at the sensor; without a gain argument nothing is added (rel 1e-12:
    # a few ulps of 10**x)
    assert resolve_threshold(None, 40.0) == pytest.approx(1e-4, rel=1e-12)
    with pytest.raises(AeprocError, match=r"^give exactly one of threshold_V and "
                                          r"threshold_dBAE, got threshold_V=None, "
                                          r"threshold_dBAE=None$"):
        resolve_threshold(None, None)


@pytest.mark.parametrize("chunk", [*range(1, 21), None])
def test_threshold_track_at_every_block_size_when_blocks_span_windows(chunk):
    # |x| = 2 everywhere; the middle windows' threshold 3 is above it, the others' 1 below:
    # crossings 0…4 and 10…19 only, whatever block (one that starts inside a window and
    # reaches the next takes each window's part at that window's threshold; [9, 10) is a
    # window of one sample). The reference is the per-sample threshold (naive_track_hits);
    # indices compared exactly
    x = np.full(20, 2.0)
    x[1::2] = -2.0
    edges, levels = np.array([0, 5, 9, 10, 20]), np.array([1.0, 3.0, 3.0, 1.0])
    w = threshold_hits(x, fs=1.0, threshold_V=99.0, hdt_s=1, chunk_samples=chunk,
                       threshold_track=(edges, levels))
    got = list(zip(w.trigger.tolist(), w.end.tolist(), strict=True))
    assert got == naive_track_hits(x, edges, levels, 1) == [(0, 4), (10, 19)]


def test_the_default_gain_of_threshold_hits_is_zero_db():
    # 40 dB_AE = 100 µV with no gain: 1.05e-4 V crosses; with 1 dB it would not (1.12e-4)
    x = np.zeros(10)
    x[4] = 1.05e-4
    w = threshold_hits(x, fs=1.0, threshold_dBAE=40.0, hdt_s=1)
    assert w.trigger.tolist() == [4]
    from aeproc.detection.hits import iter_threshold_hits

    parts = [p for _, p in iter_threshold_hits(x, fs=1.0, threshold_dBAE=40.0, hdt_s=1)]
    assert HitWindows.concat(parts).trigger.tolist() == [4]


def test_a_hit_definition_object_is_used():
    from aeproc.settings.detection import HitDefinition

    # hdt 1 sample joins crossings 2 and 3 only; hdt 3 (the definition) also joins 6
    x = np.zeros(12)
    x[[2, 3, 6]] = 1.0
    d = HitDefinition(threshold_V=0.5, hdt_s=3.0)
    w = threshold_hits(x, d, fs=1.0)
    assert list(zip(w.trigger.tolist(), w.end.tolist(), strict=True)) == [(2, 6)]
    w1 = threshold_hits(x, d, fs=1.0, hdt_s=1.0)  # an option over the definition
    assert list(zip(w1.trigger.tolist(), w1.end.tolist(), strict=True)) == [(2, 3), (6, 6)]


def test_the_progress_bar_is_off_by_default_and_on_when_asked():
    import contextlib
    import io

    x = np.zeros(100)
    x[50] = 1.0
    for kw, shown in ((dict(), False), (dict(progress=True), True)):
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            w = threshold_hits(x, fs=1.0, threshold_V=0.5, hdt_s=1, **kw)
        assert w.trigger.tolist() == [50]
        assert bool(err.getvalue()) is shown, kw


def test_messages_name_the_record_fs_and_its_unit():
    with pytest.raises(AeprocError, match=r"^fs must be finite and > 0 Hz, got 0\.0$"):
        threshold_hits(np.ones(4), fs=0.0, threshold_V=0.5)
    with pytest.raises(AeprocError, match=r"^rec must be 1-D, got shape \(2, 3\)$"):
        threshold_hits(np.zeros((2, 3)), fs=1.0, threshold_V=0.5, name="rec")
    x = np.ones(5)
    x[2] = np.nan
    for kw, nm in ((dict(), "x"), (dict(name="rec"), "rec")):
        with pytest.raises(AeprocError, match=rf"^{nm} holds a non-finite sample at index 2"):
            threshold_hits(x, fs=1.0, threshold_V=0.5, hdt_s=1, **kw)


def test_iter_threshold_hits_defaults_no_bar_and_the_name_x():
    import contextlib
    import io

    from aeproc.detection.hits import iter_threshold_hits

    x = np.zeros(100)
    x[50] = 1.0
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        parts = [p for _, p in iter_threshold_hits(x, fs=1.0, threshold_V=0.5, hdt_s=1)]
    assert HitWindows.concat(parts).trigger.tolist() == [50]
    assert err.getvalue() == ""  # no progress bar unless asked
    x[7] = np.nan
    with pytest.raises(AeprocError, match=r"^x holds a non-finite sample at index 7"):
        list(iter_threshold_hits(x, fs=1.0, threshold_V=0.5, hdt_s=1))


@pytest.mark.parametrize(("option", "value", "match"), [
    ("pdt_s", 1e-7, r"^pdt_s=1e-07 s is 0\.1 samples at fs=1e\+06 Hz; it must round to at "
                    r"least 1 sample\(s\)$"),
    ("max_duration_s", 1e-7, r"^max_duration_s=1e-07 s is 0\.1 samples at fs=1e\+06 Hz"),
    ("hlt_s", -1.0, r"^hlt_s must be finite and ≥ 0 s, got -1\.0$"),
    ("pretrigger_s", -1.0, r"^pretrigger_s must be finite and ≥ 0 s, got -1\.0$"),
])
def test_each_time_option_is_named_in_its_message(option, value, match):
    # a PDT or maximum duration shorter than one sample is refused (not taken as 0 samples)
    with pytest.raises(AeprocError, match=match):
        threshold_hits(np.ones(4), fs=1e6, threshold_V=0.5, **{option: value})


def test_iter_threshold_hits_yields_each_block_edge_once_and_the_bar_shows_the_record():
    import contextlib
    import io

    from aeproc.detection.hits import iter_threshold_hits

    x = np.zeros(100)
    x[[10, 95]] = 1.0
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        steps = list(iter_threshold_hits(x, fs=1.0, threshold_V=0.5, hdt_s=1, chunk_samples=30,
                                         progress=True, name="rec"))
    assert [hi for hi, _ in steps] == [30, 60, 90, 100]  # the record's end once, last
    assert HitWindows.concat([w for _, w in steps]).trigger.tolist() == [10, 95]
    # the bar is described by the record's name, out of the record's 100 samples (the
    # count shown depends on tqdm's refresh interval: not asserted)
    assert "threshold rec" in err.getvalue()
    assert "/100 [" in err.getvalue()


def test_hit_windows_fields_are_int64_whatever_they_are_given_as():
    # the class promises int64 arrays: floats and int32 are cast (values exact)
    w = HitWindows([0.0, 5.0], np.array([1, 6], dtype=np.int32), [2, 7], np.array([3.0, 8.0]))
    for f in ("start", "trigger", "peak", "end"):
        assert getattr(w, f).dtype == np.int64, f
    assert as_tuples(w) == [(0, 1, 2, 3), (5, 6, 7, 8)]


def test_find_peaks_takes_float_bounds_and_windows_past_the_record_end():
    # bounds given as floats or lists are sample indices all the same
    x = np.array([0.0, 1.0, 3.0, 2.0, 0.0, 5.0, 4.0])
    assert find_peaks(x, np.array([1.0, 5.0]), np.array([3.0, 6.0])).tolist() == [2, 5]
    assert find_peaks(x, [1, 5], [3, 6]).tolist() == [2, 5]
    # a window reaching past the record's end is read as x[trigger:end + 1] (NumPy's slice,
    # cut at the end): the sample after the record (100 in the parent array) is not read
    big = np.array([0.0, 1.0, 3.0, 2.0, 100.0])
    rec = big[:4]
    for end in (4, 9):
        assert find_peaks(rec, np.array([1]), np.array([end])).tolist() == [2]
        assert find_peaks(rec, np.array([1]), np.array([end]), n_pdt=3).tolist() == [2]


def test_find_peaks_of_a_source_read_hit_by_hit_stays_in_the_hit_and_widens_integers():
    # big-endian records are read hit by hit: the peak lies in x[trigger:end + 1] (the
    # larger sample after the end is not the hit's), and |−32768| of int16 is 32768, the
    # largest (abs in int16 would wrap to −32768)
    x = np.array([0.0, 1.0, 3.0, 2.0, 100.0], dtype=">f8")
    assert find_peaks(x, np.array([1]), np.array([3])).tolist() == [2]
    assert find_peaks(x, np.array([1]), np.array([3]), n_pdt=2).tolist() == [2]
    i = np.array([0, -32768, 5], dtype=">i2")
    assert find_peaks(i, np.array([0]), np.array([2])).tolist() == [1]
