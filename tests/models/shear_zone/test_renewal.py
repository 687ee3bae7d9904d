"""Renewal-theory predictions: closed forms (m = 1, stationary limits, one-renewal range),
the solver's convergence order and its own error estimate."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import special

from models.shear_zone.renewal import renewal, weibull_moment

EPS = np.linspace(0.0, 6.0, 61)


@pytest.mark.parametrize("lam", [1.0, 0.3])
def test_m1_closed_forms(lam):
    # Exponential thresholds: breaks form a Poisson process of rate 1/λ and the carried strain
    # at ε is min(Exp(λ), ε).
    E = 2.5
    p = renewal(m=1.0, lam=lam, E=E, strain=EPS * lam)
    x = EPS
    ex = np.exp(-x)
    # 5e-6: the default grid (λ/200) gives ~1e-6 (O(step²)); the Richardson estimate is checked
    # to be of the right size below.
    np.testing.assert_allclose(p.mean_carried_strain, lam * (1 - ex), atol=5e-6 * lam)
    np.testing.assert_allclose(p.mean_stress, E * lam * (1 - ex), atol=5e-6 * lam * E)
    # 2.5e-5 = step² (in units of λ) for the other quantities, all O(step²): measured 1.25e-5
    # (cumulative events), 8e-6 (energy rate), 6e-6 (energy, std), 2e-6 (event rate)
    step2 = (1 / 200) ** 2
    np.testing.assert_allclose(p.cumulative_events, x, atol=step2)
    np.testing.assert_allclose(p.event_rate, 1 / lam, atol=step2 / lam)
    np.testing.assert_allclose(p.energy_release_rate, E * lam * (1 - ex * (1 + x)),
                               atol=step2 * E * lam)
    np.testing.assert_allclose(p.cumulative_energy,
                               E * lam**2 * (x - 2 * (1 - ex) + x * ex), atol=step2 * E * lam**2)
    var = 2 * lam**2 * (1 - ex * (1 + x)) - (lam * (1 - ex)) ** 2
    np.testing.assert_allclose(p.carried_strain_std, np.sqrt(var), atol=step2 * lam)
    true_err = np.abs(p.mean_carried_strain - lam * (1 - ex)).max()
    # The Richardson estimate must be an honest size of the error: within a factor 3.
    assert true_err / 3 <= p.error_estimate["mean_carried_strain"] <= 3 * true_err + 1e-12


@pytest.mark.parametrize("m", [1.5, 2.0, 4.0])
def test_stationary_limits(m):
    # Stationary renewal process: age density (1 − F(a))/μ, so E[A^k] = E[t^(k+1)]/((k+1) μ);
    # event rate 1/μ; energy rate E E[t²]/(2μ). Weibull with m > 1 converges fast (ε = 12 λ).
    lam, E = 0.7, 1.3
    p = renewal(m=m, lam=lam, E=E, strain=[12 * lam])
    # Weibull moments E[t^k] = λ^k Γ(1 + k/m), written out (independent of
    # models.shear_zone.renewal)
    mu, m2, m3 = (lam**k * special.gamma(1 + k / m) for k in (1, 2, 3))
    for k, ref in zip((1, 2, 3), (mu, m2, m3), strict=True):
        assert weibull_moment(k, m=m, lam=lam) == pytest.approx(ref, rel=1e-14)  # round-off
    # 1e-5 relative: discretisation O(step²) ~ 1e-6 and residual transient < 1e-7 at 12 λ
    # (measured ≤ 1.1e-6 for every quantity below).
    np.testing.assert_allclose(p.mean_carried_strain[0], m2 / (2 * mu), rtol=1e-5)
    np.testing.assert_allclose(p.carried_strain_std[0],
                               np.sqrt(m3 / (3 * mu) - (m2 / (2 * mu)) ** 2), rtol=1e-5)
    np.testing.assert_allclose(p.event_rate[0], 1 / mu, rtol=1e-5)
    np.testing.assert_allclose(p.energy_release_rate[0], E * m2 / (2 * mu), rtol=1e-5)
    # 1e-14: a closed form evaluated twice (gamma functions), round-off only
    np.testing.assert_allclose(p.asymptotic_energy_release_rate, E * m2 / (2 * mu), rtol=1e-14)


def test_m2_asymptote_value():
    # The number for m = 2, λ = 1: E[t²]/(2E[t]) = 1/(2 Γ(3/2)) = 1/√π.
    p = renewal(m=2.0, lam=1.0, strain=[0.0])
    assert p.asymptotic_energy_release_rate == pytest.approx(1 / np.sqrt(np.pi), rel=1e-14)


def test_m50_single_renewal_range():
    # m = 50: thresholds lie in [0.75 λ, 1.1 λ] with overwhelming probability, so up to 1.4 λ
    # no fiber breaks twice: H = F and E[A] = ε − E[t; t ≤ ε] (incomplete gamma).
    lam, m = 1.0, 50.0
    eps = np.linspace(0, 1.4, 57)
    p = renewal(m=m, lam=lam, strain=eps)
    F = -np.expm1(-((eps / lam) ** m))
    k1 = lam * special.gamma(1 + 1 / m) * special.gammainc(1 + 1 / m, (eps / lam) ** m)
    # 1e-5: O(step²) with step = λ/10⁴ and a kernel of width ~λ/50; F(0.7)² ~ 1e-15 neglected.
    np.testing.assert_allclose(p.cumulative_events, F, atol=1e-5)
    np.testing.assert_allclose(p.mean_carried_strain, eps - k1, atol=1e-5)


def test_second_order_convergence():
    # Errors against a 16× finer solution shrink ~4× per halving of the step (second order).
    eps = np.linspace(0.0, 5.0, 11)
    ref = renewal(m=2.0, lam=1.0, strain=eps, step=1 / 3200).mean_carried_strain
    errs = [np.abs(renewal(m=2.0, lam=1.0, strain=eps, step=s).mean_carried_strain - ref).max()
            for s in (1 / 50, 1 / 100, 1 / 200)]
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 3.0) & (ratios < 5.0)), ratios  # 4 ± 1: second order


@pytest.mark.parametrize("m", [0.5, 2.0])
def test_threshold_pdf_normalised_and_m1_form(m):
    p = renewal(m=m, lam=1.0, strain=[6.0])
    for window in [(0.0, 0.5), (1.0, 2.0), (4.0, 5.0)]:
        # t = s² removes the t^(m−1) singularity of m < 1 at t = 0; trapezoids on pieces that
        # end at the jumps (s = √a, √b) of the density.
        cuts = np.unique(np.sqrt([0.0, *window, 60.0]))
        total = 0.0
        for lo, hi in itertools.pairwise(cuts):
            sg = np.linspace(lo + 1e-12, hi - 1e-12, 20001)  # one-sided limits at the jumps
            total += np.trapezoid(2 * sg * p.threshold_pdf(sg * sg, window=window), sg)
        # 1e-4: trapezoid error O(h²) ~ 1e-7 plus the open ends of each piece, on top of the
        # O(step²) renewal function.
        assert total == pytest.approx(1.0, abs=1e-4)
    # Energies: U = t²/2 maps the threshold density by dt/dU = 1/t.
    t = np.array([0.3, 1.2])
    u = 0.5 * t**2
    # 1e-12: a change of variables (one sqrt and one division), round-off only
    np.testing.assert_allclose(p.energy_pdf(u, window=(1, 2)),
                               p.threshold_pdf(t, window=(1, 2)) / t, rtol=1e-12)


def test_m1_threshold_pdf_closed_form():
    # Poisson: M(x) = 1 + x/λ for x ≥ 0, so g(t) = f(t) [M(b − t) − M(a − t)] is explicit.
    lam, a, b = 1.0, 1.0, 2.5
    p = renewal(m=1.0, lam=lam, strain=[3.0])
    t = np.linspace(0.05, 4, 40)

    def measure(x):
        return np.where(x >= 0, 1 + x / lam, 0.0)

    g = np.exp(-t / lam) / lam * (measure(b - t) - measure(a - t)) / ((b - a) / lam)
    # 1e-5 = 0.4 step² (default step λ/200): the renewal function is O(step²) accurate
    # (measured 5e-7 for the density, 3e-6 for the window count)
    np.testing.assert_allclose(p.threshold_pdf(t, window=(a, b)), g, atol=1e-5)
    assert p.events_in_window((a, b)) == pytest.approx((b - a) / lam, abs=1e-5)


def test_lambda_scaling():
    # Strain scales with λ: E[A](ε; λ) = λ E[A](ε/λ; 1), h(ε; λ) = h(ε/λ; 1)/λ.
    p1 = renewal(m=2.0, lam=1.0, strain=EPS)
    p3 = renewal(m=2.0, lam=3.0, strain=3 * EPS)
    # 1e-9: the grids are exact scalings (step ∝ λ), so only round-off differs.
    np.testing.assert_allclose(p3.mean_carried_strain, 3 * p1.mean_carried_strain, atol=1e-9)
    np.testing.assert_allclose(p3.event_rate, p1.event_rate / 3, atol=1e-9)


@pytest.mark.parametrize(("kw", "msg"), [
    ({"m": 0.0}, "m must be finite and > 0, got 0.0"),
    ({"m": -1}, "m must be finite and > 0, got -1"),
    ({"lam": 0}, "lam must be finite and > 0, got 0"),
    ({"E": -2.0}, "E must be finite and > 0, got -2.0"),
    ({"step": 0}, "step must be finite and > 0, got 0"),
    ({"strain": [-1.0, 1.0]}, r"strain must be ≥ 0, got -1.0"),
])
def test_bad_parameters(kw, msg):
    args = {"m": 2.0, "lam": 1.0, "strain": [1.0]} | kw
    with pytest.raises(ValueError, match=msg):
        renewal(**args)


def test_bad_window():
    p = renewal(m=2.0, lam=1.0, strain=[2.0])
    with pytest.raises(ValueError, match=r"window must satisfy 0 ≤ a < b ≤"):
        p.threshold_pdf([1.0], window=(1.0, 50.0))


@pytest.mark.parametrize("m", [0.5, 0.7])
def test_heavy_tail_near_zero_against_first_renewal_bounds(m):
    # m < 1: the threshold density t^(m−1) is singular at 0. Closed-form bounds, from H =
    # Σ_k F^{*k} with F^{*k} ≤ F^k and from 0 ≤ ε − A ≤ ε · 1{a break by ε}:
    #   F ≤ H ≤ F/(1 − F)   and   ε (1 − F(ε)) ≤ E[A(ε)] ≤ ε.
    # Linear interpolation of H from the grid used to give H(1e-4) = 0.0014 for F = 0.00995.
    eps = np.array([1e-6, 1e-5, 1e-4, 1e-3, 3e-3])
    p = renewal(m=m, lam=1.0, strain=eps)
    F = -np.expm1(-(eps**m))
    # Relative slack: below the first node (step = 0.0025) the remainder beyond the
    # closed-form first renewal is interpolated from the node, whose solver error scales
    # down by ε/step: measured ≤ 0.05 % of H and ≤ 1.8 % of ε for E[A] at ε = 1e-6 (m = 0.5).
    # Hence 1 % (H) and 5 % (E[A]).
    H = p.cumulative_events
    assert np.all((H >= 0.99 * F) & (H <= 1.01 * F / (1 - F))), (H, F)
    a = p.mean_carried_strain
    assert np.all((a >= 0.95 * eps * (1 - F)) & (a <= 1.05 * eps)), a
    # the event rate there is the first renewal's density f(ε) up to the F·f correction
    f = m * eps ** (m - 1) * np.exp(-(eps**m))
    np.testing.assert_allclose(p.event_rate, f, rtol=0.1)  # 10 %: h/f − 1 ~ 2F ≤ 0.1


@pytest.mark.parametrize("m", [0.5, 0.7])
def test_heavy_tail_error_estimate_is_honest(m):
    # error_estimate must not understate the true error (it used to assume second order and
    # understated 1.6–3×): true error against a 32× finer solve (whose own estimated error is
    # added) ≤ 1.2 × the estimate (20 %: the estimate is a 3-level extrapolation).
    eps = np.linspace(0.0, 3.0, 31)
    p = renewal(m=m, lam=1.0, strain=eps)
    ref = renewal(m=m, lam=1.0, strain=eps, step=p.step / 32)
    for k in ("mean_carried_strain", "mean_stress", "cumulative_energy",
              "energy_release_rate", "carried_strain_std"):
        true = np.max(np.abs(getattr(p, k) - getattr(ref, k)))
        assert true <= 1.2 * p.error_estimate[k] + ref.error_estimate[k], (k, true,
                                                                             p.error_estimate[k])


@pytest.mark.parametrize("m", [0.5, 0.7, 0.9])
def test_heavy_tail_default_step_accurate(m):
    # The default for m < 1 (step λ/400, closed-form first renewal, Richardson extrapolation
    # with the order 1 + m, nested grids near 0) against a reference that uses none of these:
    # the plain trapezoid solve at λ/12 800 (32× finer) read at its own nodes (no
    # interpolation), whose scheme is checked node for node against naive loops in
    # test_renewal_mutants.py; its own error, from its observed order 1 + m, is ≤ 3e-7 λ in
    # E[A] at m = 0.5. Strains on the default's nodes and between them over [0, 6 λ].
    from models.shear_zone.renewal import _solve, _Weibull

    lam, E = 1.3, 2.0
    h = lam / 12_800
    # fine-grid nodes: every 32nd is a default node, the others lie between default nodes
    idx = np.r_[np.arange(0, 76_801, 320), np.arange(17, 76_800, 791)]
    eps = idx * h
    p = renewal(m=m, lam=lam, E=E, strain=eps)
    assert p.step == lam / 400
    ref = _solve(_Weibull(m, lam), E, h, int(idx.max()) + 2)["mean_carried_strain"][idx]
    # 1e-5 λ E: the accuracy promised for the mean stress per fiber (docs/accuracy.md);
    # measured 9.7e-7 (m = 0.5), 4.8e-7 (0.7), 3.1e-7 (0.9) in units of λ E, the reference's
    # own error included (5.9e-6, 1.9e-6, 1.0e-6 before the nested grids near 0)
    err = np.abs(p.mean_stress - E * ref).max()
    assert err <= 1e-5 * lam * E, err
    # and the estimate does not understate it (the reference's ≤ 3e-7 λ E is allowed for)
    assert err <= p.error_estimate["mean_stress"] + 3e-7 * lam * E
