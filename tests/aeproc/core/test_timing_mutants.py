"""Gaps found by mutation testing of ``aeproc/core/timing.py`` (docs/mutation.md).

The reference is ``fractions.Fraction`` arithmetic with Python's own rounding rules, written
here independently of the module: exact, so every comparison is ``==`` (no tolerance).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aeproc.core.errors import AeprocError
from aeproc.core.timing import (
    is_whole_ns_period,
    ns_to_samples,
    onset_ns_from,
    period_ns,
    sample_index,
    samples_to_ns,
)


def rounded(q: Fraction, rounding: str) -> int:
    if rounding == "floor":
        return math.floor(q)
    if rounding == "ceil":
        return math.ceil(q)
    return round(q)  # Fraction.__round__: half to even


# rates: whole-ns periods, 1/3-ns periods, a tie-producing 2 GHz, and binary values with
# huge denominators (3e6 + 0.1 is p / 2**k with p, 2**k > 2**31: the Python-int path)
RATES = [5e6, 3e6, 2e9, 4e9, 1.0, 3e6 + 0.1, 1e6 / 3.0]
ROUNDINGS = ["nearest", "floor", "ceil"]


@settings(max_examples=80, deadline=None)
@given(
    # |k| ≤ 1e9 at fs ≥ 1 Hz keeps every result within int64 (1e18 ns), the documented range
    k=st.lists(st.integers(-(10**9), 10**9), min_size=1, max_size=5),
    fs=st.sampled_from(RATES),
    rounding=st.sampled_from(ROUNDINGS),
)
def test_samples_and_ns_match_exact_fractions(k, fs, rounding):
    rate = Fraction(fs)
    want_ns = [rounded(Fraction(v) * 10**9 / rate, rounding) for v in k]
    want_k = [rounded(Fraction(v) * rate / 10**9, rounding) for v in k]
    assert samples_to_ns(np.array(k), fs, rounding=rounding).tolist() == want_ns
    assert [samples_to_ns(v, fs, rounding=rounding) for v in k] == want_ns
    assert ns_to_samples(np.array(k), fs, rounding=rounding).tolist() == want_k
    assert [ns_to_samples(v, fs, rounding=rounding) for v in k] == want_k


@pytest.mark.parametrize("array", [False, True])
def test_ties_round_to_even_and_exact_values_do_not_move(array):
    # fs = 2 GHz: sample k is at k/2 ns exactly: 0.5 → 0, 1.5 → 2, 2.5 → 2, -0.5 → 0
    k = [1, 3, 5, -1, -3, 4]
    f = (lambda v: samples_to_ns(np.array(v), 2e9).tolist()) if array else (
        lambda v: [samples_to_ns(x, 2e9) for x in v])
    assert f(k) == [0, 2, 2, 0, -2, 2]
    # ceil of an exact value is the value itself (r == 0), floor/ceil bracket a half
    assert samples_to_ns(4, 2e9, rounding="ceil") == 2
    assert samples_to_ns(3, 2e9, rounding="ceil") == 2
    assert samples_to_ns(3, 2e9, rounding="floor") == 1


def test_period_and_whole_ns():
    assert period_ns(5e6) == Fraction(200)
    assert is_whole_ns_period(5e6)
    assert period_ns(3e6) == Fraction(1000, 3)
    assert not is_whole_ns_period(3e6)
    assert is_whole_ns_period(3.90625e6)  # 256 ns


def test_sample_index_scalar_and_array_and_roundings():
    start = 1_700_000_000_000_000_100
    t = onset_ns_from(start, np.arange(0, 10**6, 997), fs=3e6)
    assert sample_index(start, t, fs=3e6).tolist() == list(range(0, 10**6, 997))
    # 3 MHz: sample 1 is at 333.33 ns; 100 ns lies between samples 0 and 1
    assert sample_index(start, start + 100, fs=3e6, rounding="ceil") == 1
    assert sample_index(start, start + 100, fs=3e6, rounding="floor") == 0
    assert sample_index(start, start + 100, fs=3e6) == 0
    assert sample_index(start, [start + 200], fs=3e6).tolist() == [1]


@pytest.mark.parametrize(("func", "what"), [(samples_to_ns, "sample indices"),
                                            (ns_to_samples, "durations in ns")])
def test_float_arrays_are_refused_by_name(func, what):
    with pytest.raises(AeprocError, match=rf"^{what} must be integers, got dtype float64$"):
        func(np.array([1.0, 2.0]), 5e6)


@pytest.mark.parametrize("fs", [0.0, -5e6, math.nan, math.inf])
def test_a_bad_rate_names_fs_and_hz(fs):
    with pytest.raises(AeprocError, match=r"^fs must be finite and > 0 Hz, got"):
        samples_to_ns(1, fs)


def test_an_array_whose_result_overflows_int64_is_refused_not_wrapped():
    # found while writing the reference above: 9.3e9 samples at 1 Hz is 9.3e18 ns > 2**63;
    # the scalar path gives the exact Python int, the array path used to wrap silently
    k = 9_300_000_000
    assert samples_to_ns(k, 1.0) == k * 10**9
    with pytest.raises(AeprocError, match=r"sample indices up to 9300000000 .* overflow int64"):
        samples_to_ns(np.array([0, k]), 1.0)
    assert samples_to_ns(np.array([-k // 1000]), 1.0).tolist() == [-k // 1000 * 10**9]


@pytest.mark.parametrize("func", [samples_to_ns, ns_to_samples])
def test_an_unknown_rounding_is_refused_not_taken_as_nearest(func):
    with pytest.raises(AeprocError, match=r"^Unknown rounding 'round', must be one of: "
                                          r"nearest, floor, ceil$"):
        func(np.array([1]), 3e6, rounding="round")
    with pytest.raises(AeprocError, match=r"Unknown rounding 'NEAREST'"):
        func(1, 3e6, rounding="NEAREST")


def test_overflow_guard_boundaries():
    # fs = 1 GHz: k samples are k ns exactly; 2**63 - 1 is the largest int64 and fits
    top = 2**63 - 1
    assert samples_to_ns(np.array([top, -top]), 1e9).tolist() == [top, -top]
    # fs = 500 MHz: 2 ns per sample; 2**62 samples are 2**63 ns: one past int64
    with pytest.raises(AeprocError, match=r"overflow int64"):
        samples_to_ns(np.array([2**62]), 5e8)
    assert samples_to_ns(np.array([2**62 - 1]), 5e8).tolist() == [2**63 - 2]


@pytest.mark.parametrize("fs", [2.0**40, (2**30 + 1) / 2**15])
def test_one_large_factor_does_not_overflow_the_int64_path(fs):
    # fs = 2**40 Hz: samples_to_ns scales by 1e9 / 2**40 (den ≥ 2**31, num < 2**31);
    # fs = (2**30 + 1)/2**15: by 1e9·2**15 / (2**30 + 1) (num ≈ 2**45 > 2**31); a remainder
    # times num then exceeds int64 unless the exact Python-int path is taken
    rate = Fraction(fs)
    k = [2**40 - 1, 2**39 + 12345, 3, -(2**40 - 7)]
    want = [round(Fraction(v) * 10**9 / rate) for v in k]
    assert samples_to_ns(np.array(k), fs).tolist() == want


def test_python_int_path_keeps_shape_and_dtype():
    fs = 3e6 + 0.1  # numerator and denominator > 2**31: the exact Python-int path
    k = np.array([[0, 1], [2, 10**9]])
    rate = Fraction(fs)
    got = samples_to_ns(k, fs)
    assert got.shape == (2, 2)
    assert got.dtype == np.int64
    assert got.ravel().tolist() == [round(Fraction(int(v)) * 10**9 / rate) for v in k.ravel()]
    empty = samples_to_ns(np.array([], dtype=np.int64), fs)
    assert empty.dtype == np.int64
    assert empty.shape == (0,)


def test_sample_index_of_an_array_honours_the_rounding():
    start = 10**18
    t = np.array([start + 100, start + 200])  # 3 MHz: samples at 0, 333.3, 666.7 ns
    assert sample_index(start, t, fs=3e6, rounding="ceil").tolist() == [1, 1]
    assert sample_index(start, t, fs=3e6, rounding="floor").tolist() == [0, 0]
    assert sample_index(start, t, fs=3e6).tolist() == [0, 1]


def test_default_rounding_is_nearest():
    # 3 MHz: 500 ns is 1.5 samples → 2 (half to even), 100 ns is 0.3 → 0
    assert ns_to_samples(500, 3e6) == 2
    assert ns_to_samples(np.array([100, 500, 1000]), 3e6).tolist() == [0, 2, 3]
    assert samples_to_ns(1, 3e6) == 333
