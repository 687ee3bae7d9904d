"""Gaps found by mutation testing of ``models/shear_zone/renewal.py`` (docs/mutation.md).

Each test compares against a truth computed here: a naive O(n²) loop of the trapezoid
scheme the solver implements, a naive loop of the midpoint Riemann–Stieltjes sum,
scipy's Weibull distribution and numerical quadrature, closed forms, or a converged
plain solve."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from models.shear_zone.renewal import (
    _BLOCK,
    _solve,
    _solve_renewal_function,
    _stieltjes,
    _Weibull,
    renewal,
)
from tests.models.shear_zone.test_renewal_independent import _naive_renewal_type


def _naive_renewal_function(F: np.ndarray) -> np.ndarray:
    """The renewal equation H(ε) = F(ε) + ∫₀^ε H(ε − s) dF(s) by the Riemann–Stieltjes
    trapezoid rule, written out node by node (the renewal-type equation with z = F)."""
    return _naive_renewal_type(F, F)


@pytest.mark.parametrize("m", [0.6, 2.0])
def test_renewal_function_equals_the_naive_trapezoid_loop_across_blocks(m):
    # n = 2.3 blocks of the blockwise FFT history (block boundaries at 1024, 2048), m < 1 and
    # m > 1. 1e-12 relative + 1e-14 absolute: the FFT history sums the same terms, round-off only
    # (measured ≤ 3e-15).
    n = 2 * _BLOCK + 300
    x = np.arange(n) * (6.0 / n)
    F = -np.expm1(-(x**m))
    H = _solve_renewal_function(F)
    np.testing.assert_allclose(H, _naive_renewal_function(F), rtol=1e-12, atol=1e-14)
    # one node: nothing to solve (H = 0); two and three nodes are solved like the rest
    np.testing.assert_array_equal(_solve_renewal_function(np.zeros(1)), [0.0])
    for k in (2, 3):
        np.testing.assert_allclose(_solve_renewal_function(F[:k]), _naive_renewal_function(F[:k]),
                                   rtol=1e-14)
        assert _solve_renewal_function(F[:k])[-1] > 0
    assert H[0] == 0.0


def test_renewal_function_of_a_poisson_grid_is_linear():
    # Exponential thresholds: H(ε) = ε/λ exactly; the trapezoid rule with dF from the exact cdf
    # gives it to O(step²) = 1e-6 at step 1e-3 (λ = 1), over 3 blocks. 2e-5: measured 1.2e-6·ε.
    x = np.arange(3 * _BLOCK + 5) * 1e-3
    H = _solve_renewal_function(-np.expm1(-x))
    np.testing.assert_allclose(H, x, atol=2e-5)


def test_stieltjes_sum_equals_the_naive_loop():
    # K(ε_n) + Σ_{j=1}^{n} K((n − j + ½) step) dH_j, written as a double loop. 1e-12: the FFT
    # convolution sums the same products, round-off only.
    rng = np.random.default_rng(7)
    step, n = 0.013, 57
    dH = rng.uniform(0.0, 0.1, n)

    def kernel(y):
        return np.cos(y) + y**2

    ref = np.array([kernel(k * step) + sum(kernel((k - j + 0.5) * step) * dH[j - 1]
                                           for j in range(1, k + 1)) for k in range(n + 1)])
    np.testing.assert_allclose(_stieltjes(kernel, dH, step), ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(_stieltjes(kernel, np.zeros(0), step), [kernel(0.0)])


@pytest.mark.parametrize("m", [0.5, 1.0, 2.0])
def test_weibull_helpers_against_scipy_and_quadrature(m):
    lam = 1.7
    w = _Weibull(m, lam)
    x = np.array([-1.0, 0.0, 0.3, 1.0, 2.5, 7.0])
    ref = stats.weibull_min(m, scale=lam)
    # 1e-13: two implementations of the same closed forms, round-off only
    np.testing.assert_allclose(w.cdf(x), np.where(x > 0, ref.cdf(x), 0.0), rtol=1e-13,
                               atol=1e-16)
    # the density is 0 at and below 0 (the point t = 0 carries no mass; for m < 1 the density
    # is singular there)
    with np.errstate(divide="ignore"):  # scipy's pdf at 0 for m < 1 (not used: x > 0 only)
        want = np.where(x > 0, ref.pdf(x), 0.0)
    np.testing.assert_allclose(w.pdf(x), want, rtol=1e-13)
    # E[t^k; t ≤ x] by quadrature of t^k f(t); 1e-9: quad's tolerance
    for k in (1.0, 2.0):
        for xi in x:
            q = integrate.quad(lambda t, k=k: t**k * ref.pdf(t), 0.0, max(xi, 0.0),
                               epsabs=1e-13, epsrel=1e-12)[0] if xi > 0 else 0.0
            assert w.partial_moment(k, xi) == pytest.approx(q, rel=1e-9, abs=1e-13)


@pytest.mark.parametrize(("m", "lam", "want"), [
    (1.0, 1.0, 1.0 / 200.0), (2.5, 0.4, 0.4 / 500.0), (0.5, 2.0, 2.0 / 400.0),
    (0.999, 1.0, 1.0 / 400.0),
])
def test_default_step(m, lam, want):
    # The documented default: λ / (200 m) for m ≥ 1, λ / 400 for m < 1 (exact arithmetic on
    # the same operands: equality up to one rounding, 1e-15).
    p = renewal(m=m, lam=lam, strain=[0.5 * lam])
    assert p.step == pytest.approx(want, rel=1e-15)
    # an explicit step is used as given
    assert renewal(m=m, lam=lam, strain=[0.5 * lam], step=0.01).step == 0.01


@pytest.mark.parametrize("m", [1.5, 3.0])
def test_error_estimate_is_the_richardson_difference_of_two_solves(m):
    # For m ≥ 1 the estimate is max |q(step) − q(2 step)| / 3 at the requested strains, with
    # q(2 step) an independent solve at twice the step (the solver is causal: a node's value
    # does not depend on how far the grid goes; the strains lie on the coarse nodes, away from
    # the grid's end where the one-sided rate differs). 1e-9 relative: round-off only.
    lam, E, step = 1.2, 3.5, 0.004
    eps = 2 * step * np.arange(5, 400, 37)
    p = renewal(m=m, lam=lam, E=E, strain=eps, step=step)
    c = renewal(m=m, lam=lam, E=E, strain=eps, step=2 * step)
    keys = ("mean_carried_strain", "carried_strain_std", "cumulative_events", "event_rate",
            "cumulative_energy", "energy_release_rate")
    assert set(p.error_estimate) == {*keys, "mean_stress"}
    for k in keys:
        ref = np.max(np.abs(getattr(p, k) - getattr(c, k))) / 3.0
        assert ref > 0, k
        assert p.error_estimate[k] == pytest.approx(ref, rel=1e-9), k
    assert p.error_estimate["mean_stress"] == pytest.approx(
        E * p.error_estimate["mean_carried_strain"], rel=1e-14)
    # the coarse grid must reach one coarse step beyond every strain (central rates there, as
    # in the independent coarse solve): the largest strain at an odd number of steps, 25, where
    # n = 27 nodes become 28; and strains within two steps of 0, where the coarse grid has 3
    # nodes (its rate still second order at the ends). The rates: the others do not use the
    # grid's ends.
    for pts in (step * np.array([10.0, 16.0, 25.0]), np.array([0.0])):
        p = renewal(m=m, lam=lam, E=E, strain=pts, step=step)
        c = renewal(m=m, lam=lam, E=E, strain=pts, step=2 * step)
        for k in ("event_rate", "energy_release_rate"):
            ref = np.max(np.abs(getattr(p, k) - getattr(c, k))) / 3.0
            assert p.error_estimate[k] == pytest.approx(ref, rel=1e-9, abs=1e-15), (k, pts)
    # no strains: no error (also for m < 1, whose estimate has its own code)
    for mm in (m, 0.6):
        empty = renewal(m=mm, lam=lam, E=E, strain=[], step=step)
        assert empty.mean_carried_strain.shape == (0,)
        assert all(v == 0.0 for v in empty.error_estimate.values())


@pytest.mark.parametrize("m", [0.5, 1.0, 2.0])
def test_events_in_window_is_the_difference_of_the_renewal_function(m):
    # H(b) − H(a) from the cumulative events at the same strains, a = 0 included (M(0) = 1 +
    # H(0) = 1: the start counts once on both sides). 1e-12: the same values (m ≥ 1: the grid
    # interpolated; m < 1: the same extrapolated evaluation, which the window count used not
    # to share: they differed by ~1e-4), round-off only.
    lam = 1.0
    pts = np.array([0.0, 0.37, 1.0, 2.05, 3.0])
    p = renewal(m=m, lam=lam, strain=pts)
    tol = 1e-12
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            got = p.events_in_window((pts[i], pts[j]))
            want = p.cumulative_events[j] - p.cumulative_events[i]
            assert got == pytest.approx(want, abs=tol), (pts[i], pts[j])


def test_window_bounds_and_message():
    # The solved strain range is the grid the renewal function was solved on: its last node
    # (size − 1) · step (the stored grid and step). Windows up to it are answered; the answer
    # there is the closed form H(b) = b/λ of m = 1 (1e-5: O(step²), measured 3e-6).
    p = renewal(m=1.0, lam=1.0, strain=[2.0])
    end = (p._grid_renewal.size - 1) * p.step
    assert 2.0 <= end < 2.1  # the grid covers the requested strains, a few nodes beyond
    assert p.events_in_window((0.0, end)) == pytest.approx(end, abs=1e-5)
    assert p.events_in_window((0.0, 2.0)) == pytest.approx(2.0, abs=1e-5)
    with pytest.raises(ValueError, match=r"^window must satisfy") as info:
        p.threshold_pdf([1.0], window=(1.0, 50.0))
    assert str(info.value) == (f"window must satisfy 0 ≤ a < b ≤ {end:g} (the solved strain "
                               "range), got (1.0, 50.0)")
    # a < 0, a = b, a > b and b past the end are refused
    for bad in [(-1e-9, 1.0), (1.0, 1.0), (1.5, 1.0), (0.0, end * (1 + 1e-9)),
                (0.0, end + p.step)]:
        with pytest.raises(ValueError, match=r"^window must satisfy 0 ≤ a < b ≤ "):
            p.events_in_window(bad)


def test_non_finite_arguments_are_named():
    p = renewal(m=2.0, lam=1.0, strain=[2.0])
    with pytest.raises(ValueError, match=r"^t holds a non-finite value at flat index 1: nan$"):
        p.threshold_pdf([0.5, np.nan], window=(0.0, 1.0))
    with pytest.raises(ValueError, match=r"^energy holds a non-finite value at flat index 0: "
                                         r"inf$"):
        p.energy_pdf([np.inf], window=(0.0, 1.0))
    with pytest.raises(ValueError, match=r"^strain holds a non-finite value at flat index 0"):
        renewal(m=2.0, lam=1.0, strain=[np.nan])


@pytest.mark.parametrize("m", [1.0, 2.0])
def test_energy_pdf_with_modulus(m):
    # U = E t²/2: P(U ≤ u) = P(T ≤ √(2u/E)), so the energy cdf from integrating energy_pdf
    # equals the threshold cdf from integrating threshold_pdf at t(u). E = 2.5 (E = 1 hides
    # E · t versus t). Both integrals by the trapezoid rule on 20 001 points; 2e-4: their
    # O(h²) error near the jump of g at t = a (measured 4e-5). Only for m = 2: for m = 1 the
    # energy density is ∝ 1/√U at 0 and the trapezoid rule loses the mass there.
    E, window = 2.5, (1.0, 2.0)
    p = renewal(m=m, lam=1.0, E=E, strain=[3.0])
    if m == 2.0:
        t_max = 2.2
        u = np.linspace(0.0, 0.5 * E * t_max**2, 20001)
        t = np.linspace(0.0, t_max, 20001)
        cu = integrate.cumulative_trapezoid(p.energy_pdf(u, window=window), u, initial=0.0)
        ct = integrate.cumulative_trapezoid(p.threshold_pdf(t, window=window), t, initial=0.0)
        np.testing.assert_allclose(cu, np.interp(np.sqrt(2 * u / E), t, ct), atol=2e-4)
    # and pointwise: the change of variables dt/dU = 1/(E t); 1e-12 round-off
    ti = np.array([0.4, 1.3, 1.9])
    np.testing.assert_allclose(p.energy_pdf(0.5 * E * ti**2, window=window),
                               p.threshold_pdf(ti, window=window) / (E * ti), rtol=1e-12)
    # no energy at or below 0
    np.testing.assert_array_equal(p.energy_pdf([-1.0, 0.0], window=window), [0.0, 0.0])


def test_threshold_pdf_is_zero_off_the_support():
    # No threshold ≤ 0, and none above b: f(t) [M(b − t) − M(a − t)] = 0 for t > b.
    p = renewal(m=1.0, lam=1.0, strain=[3.0])
    g = p.threshold_pdf([-0.5, 0.0, 2.6, 4.0], window=(1.0, 2.5))
    np.testing.assert_array_equal(g, [0.0, 0.0, 0.0, 0.0])


def test_stress_and_energy_aliases_scale_with_modulus():
    # mean_stress = E · E[A]; the per-fiber aliases are the same arrays. E = 3 vs E = 1:
    # the strains do not depend on E; energies scale by E. 1e-12: round-off.
    eps = np.linspace(0.0, 4.0, 9)
    p1 = renewal(m=2.0, lam=1.0, E=1.0, strain=eps)
    p3 = renewal(m=2.0, lam=1.0, E=3.0, strain=eps)
    np.testing.assert_allclose(p3.mean_carried_strain, p1.mean_carried_strain, rtol=1e-12)
    np.testing.assert_allclose(p3.mean_stress, 3.0 * p1.mean_carried_strain, rtol=1e-12)
    np.testing.assert_allclose(p3.cumulative_energy, 3.0 * p1.cumulative_energy, rtol=1e-12)
    np.testing.assert_allclose(p3.energy_release_rate, 3.0 * p1.energy_release_rate,
                               rtol=1e-12)
    np.testing.assert_array_equal(p3.stress_per_fiber, p3.mean_stress)
    np.testing.assert_array_equal(p3.energy_release_rate_per_fiber, p3.energy_release_rate)
    assert (p3.m, p3.lam, p3.E) == (2.0, 1.0, 3.0)
    np.testing.assert_array_equal(p3.strain, eps)


def _plain(eps, w, E, h):
    """The plain trapezoid solve on a fine grid of spacing h, linearly interpolated to eps:
    independent of the closed-form first renewal and of the extrapolation (``_at_strains``,
    ``_extrapolated``) that the default uses for m < 1."""
    n = int(np.ceil(eps.max() / h)) + 2
    sol = _solve(w, E, h, n)
    x = np.arange(n + 1) * h
    return {k: np.interp(eps, x, sol[k]) for k in sol}


@pytest.mark.parametrize("m", [0.5, 0.8])
def test_heavy_tail_default_against_a_converged_plain_solve(m):
    # The m < 1 default (step λ/400, extrapolated) against the plain trapezoid solve at
    # λ/6400 (16× finer, not extrapolated; its own error ≤ 1e-6 from order 1 + m), over
    # [0.05 λ, 2.5 λ] at nodes and between them (ε = 0: the fine grid's one-sided rate of the
    # singular h is not a reference), the last strain off the coarse grids (n rounded
    # up to a multiple of 8 so that the solves at 2, 4, 8 steps reach it). E = 2, λ = 0.9.
    # (Below ~0.05 λ: test_renewal_independent.py.)
    # Tolerances, measured (m = 0.5 / 0.8) against the reference: E[A] 7.7e-7 / 1.5e-7 → 3e-6 λ;
    # H 1.3e-6 / 3.9e-7 → 5e-6; U 2.6e-7 / 2.1e-7 → 1e-6 E λ²; std 2.4e-6 / 1.7e-6 → 1e-5 λ;
    # the rates (not extrapolated; the event rate is singular at ε = 0, the energy rate's end is
    # one-sided): 7e-3, 3.4e-5 → 1e-2 of the largest value.
    lam, E = 0.9, 2.0
    eps = lam * np.r_[np.linspace(0.05, 2.5, 50), [1.0071, 2.4993]]
    p = renewal(m=m, lam=lam, E=E, strain=eps)
    h = lam / 6400
    w = _Weibull(m, lam)
    ref = _plain(eps, w, E, h)
    for k, tol in [("mean_carried_strain", 3e-6 * lam), ("cumulative_events", 5e-6),
                   ("cumulative_energy", 1e-6 * E * lam**2), ("carried_strain_std", 1e-5 * lam),
                   ("event_rate", 1e-2 * np.abs(ref["event_rate"]).max()),
                   ("energy_release_rate", 1e-2 * np.abs(ref["energy_release_rate"]).max())]:
        err = np.abs(getattr(p, k) - ref[k]).max()
        assert err <= tol, (k, err)
        # the estimate is of the right size: measured estimate / error 0.70–2.96 over both m
        # and all quantities; accepted 0.4–6
        assert 0.4 * err <= p.error_estimate[k] <= 6 * err, (k, err, p.error_estimate[k])
    np.testing.assert_allclose(p.mean_stress, E * p.mean_carried_strain, rtol=1e-14)


@pytest.mark.parametrize("m", [0.5, 0.8])
def test_heavy_tail_below_the_first_nodes_against_a_fine_plain_solve(m):
    # Strains between the first nodes of the default grid (step λ/400 = 0.0025 λ), where the
    # closed-form first renewal carries the result, against the plain solve at λ/51 200 (its
    # own relative error there, from the solve at λ/25 600: ≤ 1.3e-4). Measured relative
    # errors (m = 0.5 / 0.8): E[A] < 0.05 / 1.6e-3, H < 0.05 / 1e-3, U ≤ 0.1 / < 0.05, the
    # energy rate ≤ 0.1 / < 0.05 → 0.25 for all. (The std, and tighter bounds against a
    # reference on the strain's own scale: test_renewal_independent.py.)
    lam, E = 0.9, 2.0
    eps = lam * np.array([0.0005, 0.0013, 0.0031, 0.0071, 0.013])
    p = renewal(m=m, lam=lam, E=E, strain=eps)
    w = _Weibull(m, lam)
    h = lam / 51_200
    ref = _plain(eps, w, E, h)
    for k in ("mean_carried_strain", "cumulative_events", "cumulative_energy",
              "energy_release_rate"):
        np.testing.assert_allclose(getattr(p, k), ref[k], rtol=0.25, err_msg=k)


def test_rates_at_zero_strain():
    # At ε = 0 the rates are the one-sided limits: m = 1, h(0) = f(0) = 1/λ; m = 2, h(0) =
    # f(0) = 0 and the energy rate (E/2) ε² f = 0. A first-order one-sided difference of
    # H ≈ (ε/λ)² would give step/λ² = 5e-3 (m = 2); the second-order one is exact for a
    # parabola: 1e-6 for m = 2.
    lam = 0.8
    p1 = renewal(m=1.0, lam=lam, strain=[0.0, 1.0])
    assert p1.event_rate[0] == pytest.approx(1 / lam, abs=1e-5)  # O(step²): measured 2.6e-6
    p2 = renewal(m=2.0, lam=lam, strain=[0.0, 1.0])
    assert abs(p2.event_rate[0]) <= 1e-6
    assert abs(p2.energy_release_rate[0]) <= 1e-6


def test_threshold_density_at_zero_warns_nothing():
    # For m < 1 the Weibull density t^(m−1) is infinite at t = 0, where the module returns 0
    # (no mass at a point): that must not emit a RuntimeWarning (division by zero in
    # 0^(m−1)) on the user's console. Warnings as errors.
    import warnings

    w = _Weibull(0.5, 1.0)
    p = renewal(m=0.5, lam=1.0, strain=[2.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(w.pdf([0.0, -1.0]), [0.0, 0.0])
        assert p.threshold_pdf([0.0], window=(0.5, 1.0))[0] == 0.0
