"""The branch-and-bound x_min scan (aeproc.analysis._stats_kernels, stats._argmin_ks) against
the full NumPy scan (stats._alpha_ks over every candidate, first minimum by np.argmin).

Tolerances: the fit's (α, x_min, n_tail, D) must equal the full scan's exactly, because the
scan re-evaluates its finalists with _alpha_ks on the same arrays (the same bits); the
compiled distances themselves may differ from NumPy's by the round-off of exp (numba's libm
exp against NumPy's, ~1 ulp: ≤ ~2e-16 in F, hence in D): 1e-14 allows 50× that."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aeproc.analysis import _stats_kernels, stats
from aeproc.analysis.stats import _alpha_ks, _argmin_ks, _fit, _log_suffix, fit_power_law
from aeproc.core.errors import AeprocError

ROUND_OFF = 1e-14  # |D_numba − D_numpy|: exp round-off (see the module docstring)


def _candidates(xs, min_tail):
    n = xs.size
    first = np.flatnonzero(np.r_[True, xs[1:] > xs[:-1]])
    # a tail needs two distinct values (on one repeated value α̂ = ∞, D = NaN)
    return first[(n - first >= min_tail) & (xs[first] < xs[-1])]


def _reference(xs, min_tail):
    """The full NumPy scan: every candidate over its whole tail, np.argmin's first minimum."""
    cand = _candidates(xs, min_tail)
    if cand.size == 0:
        return None
    a, D = _alpha_ks(xs, cand)
    k = int(np.argmin(D))
    return float(a[k]), float(xs[cand[k]]), int(xs.size - cand[k]), float(D[k])


def _sample(family, n, seed):
    rng = np.random.default_rng(seed)
    if family == "power_law":
        return (1 - rng.random(n)) ** (-1 / 1.5)
    if family == "lognormal":
        return rng.lognormal(0.0, 1.5, n)
    if family == "mixture":  # power-law tail above 1, uniform body below
        k = n // 2
        return np.r_[(1 - rng.random(n - k)) ** (-1 / 1.2), rng.uniform(0.05, 1.0, k)]
    if family == "ties":  # heavy ties: a power law rounded to 2 significant digits
        x = (1 - rng.random(n)) ** (-1 / 1.5)
        scale = 10.0 ** (np.floor(np.log10(x)) - 1)
        return np.round(x / scale) * scale
    return rng.integers(1, 8, n).astype(np.float64) + 0.5  # few distinct values (no log 1 = 0)


def _scan(xs, min_tail):
    """``_fit``'s scan, or None where it refuses the data (no candidate tail)."""
    try:
        return _fit(xs, None, min_tail, None)
    except AeprocError as err:
        if "no x_min" not in str(err):
            raise
        return None


def _same(got, ref):
    # exact, bit for bit (None: no candidate on both sides)
    if ref is None or got is None:
        assert got is None, (got, ref)
        assert ref is None, (got, ref)
        return
    assert len(got) == len(ref)
    for g, r in zip(got, ref, strict=True):
        assert g == r, (got, ref)


@settings(max_examples=80, deadline=None)
@given(family=st.sampled_from(["power_law", "lognormal", "mixture", "ties", "integers"]),
       n=st.integers(2, 2500), tail_frac=st.floats(0.0, 1.0), seed=st.integers(0, 2**32 - 1))
def test_fit_equals_the_full_numpy_scan(family, n, tail_frac, seed):
    xs = np.sort(_sample(family, n, seed))
    min_tail = max(2, min(n, round(2 + tail_frac * (n - 2))))
    _same(_scan(xs, min_tail), _reference(xs, min_tail))


@pytest.mark.parametrize("family", ["power_law", "lognormal", "mixture", "ties", "integers"])
@pytest.mark.parametrize("n", [2, 3, 51, 1000, 6000])
def test_fit_equals_the_full_numpy_scan_over_seeds(family, n):
    for seed in range(3):
        xs = np.sort(_sample(family, n, seed))
        for min_tail in {2, min(50, n), n}:  # every start, the default, a single candidate
            _same(_scan(xs, min_tail), _reference(xs, min_tail))


def test_exactly_equal_minima_give_the_first():
    # D = 0.375 exactly at the first and the third candidate (x_min = 1 and 2): the full
    # scan's np.argmin takes the first; so must the branch and bound
    xs = np.array([1.0] * 6 + [2.0] * 2 + [4.0] * 3 + [5.0] * 3 + [6.0, 7.0])
    cand = _candidates(xs, 2)
    _, dist = _alpha_ks(xs, cand)
    assert np.sum(dist == dist.min()) == 2  # the data do hold a tie (else the test is void)
    ref = _reference(xs, 2)
    assert ref[1] == 1.0
    _same(_fit(xs, None, 2, None), ref)


def test_a_tail_of_one_repeated_value_is_not_a_candidate():
    # the top value 1.0 repeated 60 times: a tail of it alone has α̂ = 1 + 60/0 = ∞ and
    # D = NaN, where np.argmin (the old scan) picked the first NaN. It is no candidate now:
    # the fit is the full scan over the other starts, which all hold two distinct values.
    xs = np.r_[np.linspace(0.2, 0.9, 40), np.ones(60)]
    got = _fit(xs, None, 50, None)
    first = np.flatnonzero(np.r_[True, xs[1:] > xs[:-1]])
    cand = first[(xs.size - first >= 50)][:-1]  # drop the start at the repeated value
    a, D = _alpha_ks(xs, cand)
    k = int(np.argmin(D))
    assert got == (float(a[k]), float(xs[cand[k]]), int(xs.size - cand[k]), float(D[k]))
    assert np.isfinite(got[0])
    assert got[1] < 1.0
    with pytest.raises(AeprocError, match=r"xmin=1\.0 leaves a tail of one repeated value "
                       r"\(1\.0, 60 times\)"):
        fit_power_law(xs, xmin=1.0)
    with pytest.raises(AeprocError, match="60 values leave no x_min with ≥ min_tail=50 "
                       "values, of at least two distinct values"):
        _fit(np.ones(60), None, 50, None)


def _kernel(xs, cand, margin):
    lx, suffix = _log_suffix(xs)
    D = np.empty(cand.size)
    done = np.zeros(cand.size, dtype=np.bool_)
    _stats_kernels.scan(lx, suffix, cand, np.arange(cand.size), np.inf, margin, D, done,
                        xs.size)
    return D, done


@pytest.mark.parametrize("family", ["power_law", "lognormal", "mixture", "ties", "integers"])
def test_kernel_distances_equal_numpy_to_round_off(family):
    xs = np.sort(_sample(family, 3000, 11))
    cand = _candidates(xs, 20)
    _, ref = _alpha_ks(xs, cand)
    # margin = ∞: nothing is dropped, every candidate gets its exact D (the bisection skips
    # only intervals whose monotone bound cannot raise the maximum)
    D, done = _kernel(xs, cand, np.inf)
    assert done.all()
    np.testing.assert_allclose(D, ref, rtol=0, atol=ROUND_OFF)
    # the real margin: complete candidates exact; dropped ones hold a lower bound of their
    # D (a point of their tail) above the smallest D + margin (so none was the minimum)
    D, done = _kernel(xs, cand, stats._KS_MARGIN)
    np.testing.assert_allclose(D[done], ref[done], rtol=0, atol=ROUND_OFF)
    assert np.all(D[~done] <= ref[~done] + ROUND_OFF)
    assert np.all(D[~done] > ref.min() + stats._KS_MARGIN - ROUND_OFF)
    assert (~done).sum() >= 0.5 * cand.size  # the bound drops at least half the candidates


def test_cap_returns_none_only_above_the_minimum():
    xs = np.sort(_sample("mixture", 4000, 5))
    cand = _candidates(xs, 50)
    a, D = _alpha_ks(xs, cand)
    k = int(np.argmin(D))
    assert _argmin_ks(xs, cand, cap=D[k] * (1 - 1e-6)) is None  # every D exceeds the cap
    # the minimum within the margin of the cap: found exactly (the NumPy re-evaluation)
    assert _argmin_ks(xs, cand, cap=D[k]) == (k, a[k], D[k])
    # well below the cap: the compiled minimum, the same candidate and α (here: no near
    # tie), D to round-off
    for cap in (2 * D[k], np.inf):
        got = _argmin_ks(xs, cand, cap=cap)
        assert got[:2] == (k, a[k])
        assert got[2] == pytest.approx(D[k], rel=0, abs=ROUND_OFF)


def _old_grid_fit(xs, min_tail, n_cand):
    """The coarse-to-fine scan as written before the kernel, on _alpha_ks alone."""
    cand = _candidates(xs, min_tail)
    if cand.size > n_cand:
        pos = np.unique(np.round(np.linspace(0, cand.size - 1, n_cand)).astype(np.int64))
        _, Dc = _alpha_ks(xs, cand[pos])
        q = int(np.argmin(Dc))
        cand = cand[pos[max(q - 1, 0)] : pos[min(q + 1, pos.size - 1)] + 1]
    a, D = _alpha_ks(xs, cand)
    k = int(np.argmin(D))
    return float(a[k]), float(xs[cand[k]]), int(xs.size - cand[k]), float(D[k])


@pytest.mark.parametrize("family", ["power_law", "mixture", "ties"])
@pytest.mark.parametrize("n_cand", [3, 30, 400])
def test_xmin_candidates_unchanged(family, n_cand):
    xs = np.sort(_sample(family, 5000, 2))
    _same(_fit(xs, None, 50, n_cand), _old_grid_fit(xs, 50, n_cand))


@pytest.mark.parametrize("n_cand", [None, 30])
def test_bootstrap_cap_changes_no_p_value(monkeypatch, n_cand):
    # the bootstrap refits pass cap = the data's D (only whether a refit's D reaches it
    # counts); without the cap every refit finds its minimum: the p-values must be equal,
    # and the random numbers drawn the same
    x = _sample("mixture", 1500, 8)
    kw = dict(xmin_candidates=n_cand, n_boot=40)
    with_cap = fit_power_law(x, **kw, rng=np.random.default_rng(4))
    fit = stats._fit
    monkeypatch.setattr(stats, "_fit", lambda *a, cap=None: fit(*a))
    without = fit_power_law(x, **kw, rng=np.random.default_rng(4))
    assert with_cap == without
    assert 0 < with_cap.p_value < 1  # some refits on each side of D (else the cap is untested)


@pytest.mark.parametrize("n", [1, 2, 3, 1000, 100_001])
def test_log_suffix_is_the_reversed_cumulative_sum(n):
    # the suffix sums are written in place into a reversed view: the same additions, in the
    # same order, as the reversed cumsum of the reversed logs (bit for bit)
    xs = np.sort(np.random.default_rng(n).pareto(1.5, n) + 1.0)
    lx, suffix = _log_suffix(xs)
    assert np.array_equal(lx, np.log(xs))
    assert np.array_equal(suffix, np.r_[np.cumsum(np.log(xs)[::-1])[::-1], 0.0])
