"""Tests of aeproc.analysis.stats: closed forms, coverage over seeds, the powerlaw package as
reference."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from aeproc.analysis.stats import (
    activity_vs_displacement,
    b_value,
    ccdf,
    ccdfs,
    compare_alternatives,
    fit_power_law,
    magnitude_of_completeness,
    magnitudes_from_dBAE,
    power_law_table,
)
from aeproc.core.errors import AeprocError


def _pareto(rng, n, alpha, xmin=1.0):
    return xmin * (1 - rng.random(n)) ** (-1 / (alpha - 1))


def _gr_magnitudes(rng, n, b, mc, dm):
    """Binned GR magnitudes: continuous exponential from mc − ΔM/2, rounded to ΔM."""
    m = mc - dm / 2 + rng.exponential(1 / (b * np.log(10)), n)
    return np.round(m / dm) * dm


# ---------------------------------------------------------------- CCDF


def test_ccdf_matches_naive_counts_with_ties(rng):
    x = np.round(rng.exponential(size=500), 1)  # many ties
    v, p = ccdf(x)
    naive = np.array([np.mean(x >= t) for t in v])
    np.testing.assert_allclose(p, naive, rtol=0, atol=1e-15)  # same counts, exact
    assert np.all(np.diff(v) > 0)


def test_ccdfs_by_channel_and_class(rng):
    cat = pd.DataFrame({"role": rng.choice(["lf", "hf"], 300),
                        "fiber_class": rng.choice(["strong", "weak"], 300),
                        "energy_V2s": rng.exponential(size=300)})
    out = ccdfs(cat, by=["role", "fiber_class"])
    for (role, cls), g in out.groupby(["role", "fiber_class"]):
        sub = cat[(cat.role == role) & (cat.fiber_class == cls)]
        v, p = ccdf(sub.energy_V2s)
        np.testing.assert_array_equal(g.energy_V2s, v)
        np.testing.assert_array_equal(g.ccdf, p)
        assert (g.n == len(sub)).all()


# ---------------------------------------------------------------- power law


def _naive_ks(tail_sorted, alpha, xmin):
    m = tail_sorted.size
    F = 1 - (tail_sorted / xmin) ** (1 - alpha)
    return max(np.max(np.arange(1, m + 1) / m - F), np.max(F - np.arange(m) / m))


def test_fit_equals_naive_scan_closed_form_and_powerlaw_package(rng):
    import powerlaw

    x = np.r_[_pareto(rng, 600, 2.5), rng.uniform(0.1, 1.0, 300)]
    fit = fit_power_law(x, min_tail=50)
    # naive reference: loop over candidate x_min, closed-form α, two-sided KS distance
    xs = np.sort(x)
    best = (np.inf, None, None)
    for x0 in np.unique(xs)[:-49]:
        tail = xs[xs >= x0]
        a = 1 + tail.size / np.log(tail / x0).sum()
        best = min(best, (_naive_ks(tail, a, x0), x0, a))
    # 1e-9 (D: exp vs power) and 1e-12 (α): the same arithmetic in another order
    assert fit.ks_D == pytest.approx(best[0], rel=1e-9)
    assert fit.xmin == best[1]
    assert fit.alpha == pytest.approx(best[2], rel=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = powerlaw.Fit(x, xmin=fit.xmin, verbose=0)
    assert fit.alpha == pytest.approx(ref.power_law.alpha, rel=1e-10)  # same MLE at this x_min
    assert fit.ks_D + 1e-12 >= ref.power_law.D  # powerlaw's one-sided D never exceeds the sup
    tail = x[x >= fit.xmin]
    assert fit.n_tail == tail.size
    assert fit.alpha == pytest.approx(1 + tail.size / np.log(tail / fit.xmin).sum(), rel=1e-12)
    # the coarse-to-fine x_min scan finds the same minimum here
    coarse = fit_power_law(x, xmin_candidates=40)
    assert coarse.xmin == fit.xmin


def test_alpha_coverage_over_seeds():
    alpha, n, hits = 2.2, 400, 0
    seeds = range(40)
    for s in seeds:
        fit = fit_power_law(_pareto(np.random.default_rng(s), n, alpha), xmin=1.0)
        hits += abs(fit.alpha - alpha) <= 1.96 * fit.alpha_se
    # nominal 95 %; with 40 seeds a correct SE gives < 34 hits with probability < 1 %
    assert hits / len(seeds) >= 0.85


def test_alpha_and_xmin_recovered_with_a_body():
    for s in range(4):
        rng = np.random.default_rng(100 + s)
        x = np.r_[_pareto(rng, 1500, 2.0, xmin=5.0), rng.uniform(0.5, 5.0, 1500)]
        fit = fit_power_law(x, xmin_candidates=200)
        assert abs(fit.alpha - 2.0) <= 3 * fit.alpha_se  # 3 SE: x_min estimated too
        assert fit.xmin >= 3.5  # never deep in the uniform body below 5 (which would bias α)


def test_bootstrap_p_value_rejects_only_the_wrong_model():
    for s in range(3):
        rng = np.random.default_rng(s)
        pl = fit_power_law(_pareto(rng, 300, 2.5), xmin=1.0, n_boot=100, rng=rng)
        # under H0 p ~ U(0, 1): these fixed seeds are each above 0.05 with probability 0.95
        assert pl.p_value > 0.05
    rng = np.random.default_rng(7)
    ex = fit_power_law(1.0 + rng.exponential(size=300), xmin=1.0, n_boot=100, rng=rng)
    assert ex.p_value < 0.01  # exponential data are far from a power law at n = 300
    ks = fit_power_law(_pareto(rng, 400, 2.5), xmin_candidates=20, n_boot=20, rng=rng)
    # with x_min scanned too the data are still a power law: p ~ U(0, 1) under H0, so this
    # fixed seed is above 0.05 with probability 0.95; and p is a fraction of the 20 draws
    assert ks.p_value > 0.05
    assert ks.n_boot == 20
    assert ks.p_value * 20 == pytest.approx(round(ks.p_value * 20), abs=1e-9)


def test_likelihood_ratio_picks_the_right_family(rng):
    import powerlaw

    ex = 1.0 + rng.exponential(scale=2.0, size=2000)
    res = compare_alternatives(ex, fit_power_law(ex, xmin=1.0)).set_index("alternative")
    assert res.loc["exponential", "favoured"] == "exponential"
    assert res.loc["exponential", "parameters"]["lambda"] == pytest.approx(0.5, rel=0.1)  # 4 SE
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = powerlaw.Fit(ex, xmin=1.0, verbose=0)
        R, _ = ref.distribution_compare("power_law", "exponential", normalized_ratio=True)
    lam = res.loc["exponential", "parameters"]["lambda"]
    assert lam == pytest.approx(1 / (ex.mean() - 1.0), rel=1e-14)  # closed-form MLE
    # 1e-2: powerlaw's λ comes from a numerical optimiser (|Δλ/λ| ~ 1e-4); R/(σ√n) of a
    # strongly favoured alternative is sensitive to it (measured 0.3 %)
    assert res.loc["exponential", "normalized_ratio"] == pytest.approx(R, rel=1e-2)

    ln = rng.lognormal(mean=0.0, sigma=0.7, size=4000)
    ln = ln[ln >= 1.0]
    res = compare_alternatives(ln, fit_power_law(ln, xmin=1.0)).set_index("alternative")
    assert res.loc["lognormal", "favoured"] == "lognormal"
    par = res.loc["lognormal", "parameters"]
    # truncated MLE of (μ, σ) from ~1800 values: SE ≈ 0.05; 0.15 allows 3 SE
    assert par["mu"] == pytest.approx(0.0, abs=0.15)
    assert par["sigma"] == pytest.approx(0.7, abs=0.15)

    pl = _pareto(rng, 3000, 2.5)
    res = compare_alternatives(pl, fit_power_law(pl, xmin=1.0)).set_index("alternative")
    assert res.loc["exponential", "favoured"] == "power_law"
    assert res.loc["lognormal", "favoured"] in ("power_law", "inconclusive")  # nested-ish limit


def test_power_law_table_reports_small_groups():
    rng = np.random.default_rng(3)
    cat = pd.DataFrame({"role": ["hf"] * 500 + ["lf"] * 10,
                        "energy_V2s": np.r_[_pareto(rng, 500, 2.0), _pareto(rng, 10, 2.0)]})
    t = power_law_table(cat, min_tail=50).set_index("role")
    # the hf row is the fit of the hf rows alone, and that fit finds the true α = 2 (3 SE)
    hf = fit_power_law(cat.energy_V2s[cat.role == "hf"].to_numpy(), min_tail=50)
    assert t.loc["hf", "alpha"] == hf.alpha
    assert t.loc["hf", "xmin"] == hf.xmin
    assert abs(t.loc["hf", "alpha"] - 2.0) <= 3 * t.loc["hf", "alpha_se"]
    assert np.isnan(t.loc["lf", "alpha"])
    assert t.loc["lf", "n"] == 10
    assert "min_tail=50" in t.loc["lf", "note"]


# ---------------------------------------------------------------- b-value


def test_magnitudes_from_dbae():
    # M = dB_AE / 20: one division, round-off only (1e-15)
    np.testing.assert_allclose(magnitudes_from_dBAE([20.0, 45.0, 100.0]), [1.0, 2.25, 5.0],
                               rtol=1e-15)


@pytest.mark.parametrize(("dm", "estimator"), [(0.05, "aki_utsu"), (0.05, "tinti_mulargia"),
                                               (0.2, "tinti_mulargia")])  # 1 dB and 4 dB bins
def test_b_value_coverage_over_seeds(dm, estimator):
    b, mc, n = 1.2, 2.0, 500
    est, hits = [], 0
    for s in range(40):
        m = _gr_magnitudes(np.random.default_rng(s), n, b, mc, dm)
        fit = b_value(m, bin_width=dm, mc=mc, estimator=estimator)
        est.append(fit.b)
        hits += abs(fit.b - b) <= 1.96 * fit.b_se_shi_bolt
        # for exponential magnitudes both uncertainties estimate b/√n: within 15 % at n = 500
        assert fit.b_se_shi_bolt == pytest.approx(fit.b_se_aki, rel=0.15)
    assert hits / 40 >= 0.85  # nominal 95 %; < 34/40 has probability < 1 % (binomial)
    # no binning bias: the mean of 40 estimates is within 3 of its standard errors
    # (b/√(40 n)) of the truth (without any correction ΔM = 0.2 would bias b by ~ +30 %)
    assert abs(np.mean(est) - b) <= 3 * b / np.sqrt(40 * n)


def test_aki_utsu_residual_bias_for_coarse_bins():
    # b ΔM = 0.24: Utsu's ΔM/2 shift is an approximation, the binned MLE is exact; 200 seeds
    # give means with SE 0.2 % so the measured −2.4 % bias is resolved
    dm, b = 0.2, 1.2
    ms = [_gr_magnitudes(np.random.default_rng(s), 500, b, 2.0, dm) for s in range(200)]
    utsu = np.mean([b_value(m, bin_width=dm, mc=2.0).b for m in ms])
    exact = np.mean([b_value(m, bin_width=dm, mc=2.0, estimator="tinti_mulargia").b for m in ms])
    assert abs(exact / b - 1) < 0.01
    assert -0.04 < utsu / b - 1 < -0.01


def test_magnitude_of_completeness():
    m = np.r_[np.full(5, 1.0), np.full(30, 1.05), np.full(20, 1.1), np.full(12, 1.15)]
    # the modal bin, read off the 0.05 grid: 1e-12 of round-off in the bin centre
    assert magnitude_of_completeness(m, bin_width=0.05) == pytest.approx(1.05, abs=1e-12)
    rng = np.random.default_rng(11)
    b, mc_true, dm = 1.0, 2.0, 0.05
    m = _gr_magnitudes(rng, 20000, b, 1.0, dm)
    detect = rng.random(m.size) < 1 / (1 + np.exp(-(m - (mc_true - 0.15)) / 0.05))  # roll-off
    m = m[detect]
    mc_gft = magnitude_of_completeness(m, bin_width=dm, method="gft", gft_level=0.95)
    assert mc_true - 0.15 <= mc_gft <= mc_true + 0.15
    fit = b_value(m, bin_width=dm, mc="gft", gft_level=0.95)
    assert abs(fit.b - b) <= 3 * fit.b_se_shi_bolt


# ---------------------------------------------------------------- activity


def test_activity_vs_displacement(rng):
    n = 400
    cat = pd.DataFrame({"role": rng.choice(["lf", "hf"], n), "onset_s": rng.uniform(0, 30, n),
                        "signal_strength_Vs": rng.exponential(1e-6, n)})
    rate = 3.3e-5
    out = activity_vs_displacement(cat, bin_width_m=1e-4, displacement_rate_m_per_s=rate)
    for role, g in out.groupby("role"):
        sub = cat[cat.role == role]
        edges = np.r_[g.bin_left_m.to_numpy(), g.bin_right_m.iloc[-1]]
        np.testing.assert_array_equal(g["count"], np.histogram(sub.onset_s * rate, edges)[0])
        # 1e-12: a sum of the same numbers in another order
        assert g.cumulative_energy.iloc[-1] == pytest.approx(sub.signal_strength_Vs.sum(),
                                                             rel=1e-12)
        np.testing.assert_allclose(g.rate_per_m, g["count"] / 1e-4, rtol=1e-12)
    cat["displacement_m"] = cat.onset_s * rate
    same = activity_vs_displacement(cat, bin_width_m=1e-4)
    np.testing.assert_array_equal(same["count"], out["count"])


def test_empty_and_bad_catalogs():
    empty = pd.DataFrame({"role": [], "energy_V2s": [], "displacement_m": []})
    with pytest.raises(AeprocError, match="catalog is empty"):
        ccdfs(empty)
    with pytest.raises(AeprocError, match="catalog is empty"):
        power_law_table(empty)
    with pytest.raises(AeprocError, match="catalog is empty"):
        activity_vs_displacement(empty, bin_width_m=1e-4, energy_column="energy_V2s")
    with pytest.raises(AeprocError, match="x is empty"):
        fit_power_law([])
    with pytest.raises(AeprocError, match="magnitudes is empty"):
        b_value([], bin_width=0.05)
    with pytest.raises(AeprocError, match=r"holds 1 value\(s\) ≤ 0"):
        fit_power_law([1.0, 2.0, -1.0])
    with pytest.raises(AeprocError, match="needs rng"):
        fit_power_law(np.arange(1.0, 100.0), xmin=1.0, n_boot=10)
    with pytest.raises(AeprocError, match="lacks column"):
        ccdfs(pd.DataFrame({"x": [1.0]}))
    with pytest.raises(AeprocError, match="only 1 magnitude"):
        b_value([1.0, 2.0], bin_width=0.05, mc=1.5)
    with pytest.raises(AeprocError, match=r"not on the magnitude grid of bin_width=0\.3"):
        b_value(np.arange(0, 3, 0.3), bin_width=0.3, mc=1.0)
    with pytest.raises(AeprocError, match="needs bin_width > 0"):
        b_value([1.0, 2.0], bin_width=0.0)


def test_bootstrap_progress_ticks_once_per_sample_and_changes_nothing():
    # Progress is a side channel: one tick per bootstrap sample (n_boot in all), whether given
    # explicitly or through the context the pipeline sets, and the p-value is bit-identical
    # with and without it (the ticks never touch the Generator).
    from aeproc.analysis._progress import ticking

    x = (1 - np.random.default_rng(3).random(400)) ** (-1 / 1.5)
    plain = fit_power_law(x, min_tail=20, n_boot=25, rng=np.random.default_rng(9))
    ticks = []
    given = fit_power_law(x, min_tail=20, n_boot=25, rng=np.random.default_rng(9),
                          progress=ticks.append)
    assert ticks == [1] * 25
    from_context = []
    with ticking(from_context.append):
        ctx = fit_power_law(x, min_tail=20, n_boot=25, rng=np.random.default_rng(9))
    assert from_context == [1] * 25
    assert given == plain == ctx  # frozen dataclasses: every field equal, p-value included


def test_the_xmin_scan_does_not_depend_on_its_memory_bound():
    # _alpha_ks computes the candidates' KS distances in chunks bounded by max_elements
    # (so a 10^6-hit catalog does not hold 64 x 10^6 temporaries); each candidate's row is
    # independent and max() exact: every bound gives the same bits, down to one row at once
    from aeproc.analysis.stats import _alpha_ks

    xs = np.sort(np.random.default_rng(7).pareto(1.5, 3000) + 1.0)
    cand = np.arange(0, 2950, 3)
    ref = _alpha_ks(xs, cand)
    for bound in (1, xs.size, 7 * xs.size + 5, 1 << 30):
        got = _alpha_ks(xs, cand, max_elements=bound)
        assert np.array_equal(got[0], ref[0])
        assert np.array_equal(got[1], ref[1])
