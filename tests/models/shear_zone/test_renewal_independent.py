"""``renewal`` against truths computed without the module's solver: the renewal-type
equations of H, E[A], E[A²] and U solved by a naive loop, a brute-force convolution series
of lattice thresholds that brackets H, a Monte Carlo of renewal processes, and the limit
theorems of renewal theory (elementary/second-order renewal theorem, the stationary age
distribution). Fast (each test well below a second) so that mutation runs can use them."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import special

from models.shear_zone.renewal import renewal


def _cdf(x, m, lam):
    return -np.expm1(-((np.maximum(x, 0.0) / lam) ** m))


def _naive_renewal_type(z: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``Z(x) = z(x) + ∫₀^x Z(x − s) dF(s)`` on a uniform grid by the Riemann–Stieltjes
    trapezoid rule, node by node (O(n²)): with ΔF_j = F_j − F_{j−1},
    Z_n = z_n + Σ_{j=1}^{n} ½ (Z_{n−j} + Z_{n−j+1}) ΔF_j, solved for Z_n (j = 1 holds Z_n).

    Every quantity of renewal theory solves such an equation (condition on the first break):
    H with z = F, E[A] with z = x (1 − F), E[A²] with z = x² (1 − F), U with
    z = (E/2) E[t²; t ≤ x]. The module instead solves for H and convolves kernels with dH."""
    n = F.size
    Z = np.zeros(n)
    Z[0] = z[0]
    dF = np.diff(F)  # dF[j − 1] = ΔF_j
    for k in range(1, n):
        j = np.arange(2, k + 1)
        rest = np.dot(0.5 * (Z[k - j] + Z[k - j + 1]), dF[j - 1])
        Z[k] = (z[k] + 0.5 * dF[0] * Z[k - 1] + rest) / (1.0 - 0.5 * dF[0])
    return Z


def _naive_at(eps: float, m: float, lam: float, E: float, nodes: int) -> dict:
    """H, E[A], std(A), U at ``eps`` from the renewal-type equations on [0, eps] with
    ``nodes`` cells (the grid ends at eps: no interpolation)."""
    x = np.linspace(0.0, eps, nodes + 1)
    F = _cdf(x, m, lam)
    a = 1.0 + 2.0 / m
    k2 = lam**2 * special.gamma(a) * special.gammainc(a, (x / lam) ** m)  # E[t²; t ≤ x]
    H = _naive_renewal_type(F, F)[-1]
    A = _naive_renewal_type(x * (1.0 - F), F)[-1]
    A2 = _naive_renewal_type(x * x * (1.0 - F), F)[-1]
    U = _naive_renewal_type(0.5 * E * k2, F)[-1]
    return {"cumulative_events": H, "mean_carried_strain": A,
            "carried_strain_std": np.sqrt(A2 - A * A), "cumulative_energy": U}


@pytest.mark.parametrize("m", [0.5, 0.8])
def test_heavy_tail_near_zero_against_the_renewal_type_equations(m):
    # m < 1, strains from 1e-6 λ to 0.05 λ (the default step is 0.0025 λ: most lie below or
    # between its first nodes), against the naive renewal-type equations on [0, ε] itself
    # (512 cells of ε/512: the error there is self-similar in ε/cell, measured against 1024
    # cells ≤ 3.3e-6 relative, so ≤ 5e-6 with the order 1 + m). Before the nested grids the
    # module was off by 1 % in H at 0.0013 λ, 20–180 % in the std. Measured now (relative,
    # m = 0.5): H ≤ 4.9e-6, E[A] ≤ 4.3e-6, U ≤ 9.5e-6, std ≤ 1.0e-4 (not extrapolated; the
    # largest midway between the nodes at the bottom of a nested grid) → 2e-5 for H, E[A], U
    # and 2e-4 for the std. The strains: 2e-8 λ (the deepest of the nested grids, 8 levels),
    # 1e-6 λ, 0.0013 λ (half a default step), 0.0199 λ (the top 0.5 % of the second level's
    # range, which its grid must cover), 64.5 steps of the first level (midway between two of
    # its nodes, where the closed-form first renewal's interpolation matters most), 0.05 λ.
    lam, E = 0.9, 2.0
    eps = lam * np.array([2e-8, 1e-6, 0.0013, 0.995 * 64 / 400 / 8, 64.5 / 3200, 0.05])
    p = renewal(m=m, lam=lam, E=E, strain=eps)
    for i, e in enumerate(eps):
        ref = _naive_at(e, m, lam, E, 512)
        for k, rtol in [("cumulative_events", 2e-5), ("mean_carried_strain", 2e-5),
                        ("cumulative_energy", 2e-5), ("carried_strain_std", 2e-4)]:
            assert getattr(p, k)[i] == pytest.approx(ref[k], rel=rtol), (k, e)
    # the window count is the same H as cumulative_events (they differed by ~1e-4: the window
    # used the fine grid's H, not the extrapolated one). 1e-14: the same evaluation, round-off.
    for a, b in [(0.0, eps[1]), (eps[0], eps[2]), (eps[1], eps[5]), (eps[3], eps[4])]:
        want = p.cumulative_events[eps == b][0] - (p.cumulative_events[eps == a][0] if a else 0)
        assert p.events_in_window((a, b)) == pytest.approx(want, abs=1e-14)


@pytest.mark.parametrize("m", [0.5, 0.8])
def test_heavy_tail_error_estimate_near_zero_is_honest(m):
    # The estimate used to be 200× below the error between the first nodes (the solves at h,
    # 2h, 4h agree there). Against the renewal-type equations on [0, ε] (512 cells, their error
    # ≤ 5e-6 relative, allowed for): error ≤ 2 × estimate + the reference's error. Measured
    # against a 16 384-cell solve: error / estimate 0.2–1.1.
    lam, E = 0.9, 2.0
    eps = lam * np.array([1e-6, 3e-5, 0.0013])
    p = renewal(m=m, lam=lam, E=E, strain=eps)
    refs = [_naive_at(e, m, lam, E, 512) for e in eps]
    for k in ("cumulative_events", "mean_carried_strain", "cumulative_energy"):
        ref = np.array([r[k] for r in refs])
        err = np.abs(getattr(p, k) - ref)
        assert np.all(err <= 2 * p.error_estimate[k] + 5e-6 * ref), (k, err, p.error_estimate[k])


def _lattice_renewal_function(m: float, lam: float, d: float, n: int, *, up: bool) -> np.ndarray:
    """``Σ_k P(S_k ≤ j d)`` for j = 0 … n when every threshold is rounded up (``up``) or down
    to the lattice d ℤ: brute-force convolution powers of the lattice distribution (exact
    cell masses from the cdf). Rounding up makes every partial sum larger, so this is a lower
    bound of H(j d); rounding down (an atom F(d) at 0) an upper bound."""
    edges = _cdf(np.arange(n + 2) * d, m, lam)
    cells = np.diff(edges)  # P((i − 1) d < t ≤ i d) → i d if up, (i − 1) d if down
    p = np.r_[0.0, cells[:n]] if up else cells[: n + 1]
    total, power = np.zeros(n + 1), np.r_[1.0, np.zeros(n)]
    for _ in range(10_000):
        power = np.convolve(power, p)[: n + 1]
        cdf_k = np.cumsum(power)
        total += cdf_k
        if cdf_k[-1] < 1e-13:
            return total
    raise AssertionError("convolution series did not converge")


@pytest.mark.parametrize("m", [0.5, 2.0])
def test_renewal_function_between_lattice_brackets(m):
    # H(ε) for ε ≤ 3 λ between the renewal functions of the thresholds rounded down and up to
    # a lattice of λ/400 (brute-force convolution series, no renewal equation solved). The
    # module's own error (≤ 1e-5) is far inside the brackets' width (~1e-3).
    lam, d, n = 1.2, 1.2 / 400, 1200
    lo = _lattice_renewal_function(m, lam, d, n, up=True)
    hi = _lattice_renewal_function(m, lam, d, n, up=False)
    x = np.arange(n + 1) * d
    p = renewal(m=m, lam=lam, strain=x)
    assert np.all(lo <= hi)
    assert np.all(p.cumulative_events >= lo - 1e-9)
    assert np.all(p.cumulative_events <= hi + 1e-9)
    # and the brackets are narrow enough to mean something: ≤ 2 % of H at 3 λ
    assert hi[-1] - lo[-1] <= 0.02 * p.cumulative_events[-1]


@pytest.mark.parametrize("m", [0.5, 2.0])
def test_against_a_monte_carlo_of_renewal_processes(m):
    # 40 000 fibers, each a renewal process of Weibull thresholds drawn with an explicit
    # Generator; H, E[A], std(A), U at four strains. 5 standard errors of the sample means
    # (the sample std's standard error from the fourth moment) plus the module's own error.
    rng = np.random.default_rng(20261225)
    lam, E, nfib, kmax = 0.8, 1.7, 40_000, 80
    eps = lam * np.array([0.01, 0.3, 1.0, 3.0])
    t = lam * rng.weibull(m, size=(nfib, kmax))
    s = np.cumsum(t, axis=1)
    assert np.all(s[:, -1] > eps[-1])  # enough thresholds drawn: the sums are exact
    p = renewal(m=m, lam=lam, E=E, strain=eps)
    for i, e in enumerate(eps):
        broken = s <= e
        count = broken.sum(axis=1)
        last = np.where(count > 0, np.take_along_axis(s, np.maximum(count - 1, 0)[:, None],
                                                      axis=1)[:, 0], 0.0)
        age = e - last
        energy = (0.5 * E * t**2 * broken).sum(axis=1)
        for k, sample in [("cumulative_events", count), ("mean_carried_strain", age),
                          ("cumulative_energy", energy)]:
            se = sample.std() / np.sqrt(nfib)
            assert abs(getattr(p, k)[i] - sample.mean()) <= 5 * se + 1e-5, (k, e)
        c = age - age.mean()
        se_std = np.sqrt(np.mean(c**4) - np.mean(c**2) ** 2) / (2 * age.std() * np.sqrt(nfib))
        assert abs(p.carried_strain_std[i] - age.std()) <= 5 * se_std + 1e-5, e
    # thresholds of the breaks in a window: events_in_window and the threshold density's mass
    # in bins against the counts (5 binomial standard errors per bin)
    a, b = lam * 0.3, lam * 1.0
    inwin = (s > a) & (s <= b)
    assert p.events_in_window((a, b)) == pytest.approx(inwin.sum() / nfib,
                                                       abs=5 * inwin.sum(axis=1).std()
                                                       / np.sqrt(nfib))
    edges = lam * np.array([0.0, 0.05, 0.2, 0.5, 1.0])
    counts = np.histogram(t[inwin], bins=edges)[0] / inwin.sum()
    for lo_, hi_, c_ in zip(edges[:-1], edges[1:], counts, strict=True):
        u = np.linspace(np.sqrt(lo_), np.sqrt(hi_), 2001)  # t = u²: no t^(m−1) singularity
        mass = np.trapezoid(2 * u * p.threshold_pdf(u * u, window=(a, b)), u)
        assert mass == pytest.approx(c_, abs=5 * np.sqrt(c_ * (1 - c_) / inwin.sum()) + 1e-3)


@pytest.mark.parametrize("m", [0.9, 2.0])
def test_long_strain_limits(m):
    # Second-order renewal theorem: H(ε) − ε/μ → E[t²]/(2μ²) − 1; stationary age: E[A] →
    # E[t²]/(2μ), Var A → E[t³]/(3μ) − (E[t²]/(2μ))²; h → 1/μ; dU/dε → E E[t²]/(2μ).
    # Moments λ^k Γ(1 + k/m) written out here. At ε = 30 λ the transient is below 1e-8 for
    # m = 0.9 (1 − F(30 λ) = e^{−21}); the tolerances are the discretisation: 1e-5 relative for
    # m = 2 (step λ/400, O(step²) ~ 1e-6), 1e-4 for m = 0.9 (rates not extrapolated,
    # measured 3e-6 … 2.7e-5).
    lam, E = 0.6, 1.4
    mu, k2, k3 = (lam**k * special.gamma(1 + k / m) for k in (1, 2, 3))
    e = 30 * lam
    p = renewal(m=m, lam=lam, E=E, strain=[e])
    rtol = 1e-5 if m >= 1 else 1e-4
    assert p.cumulative_events[0] - e / mu == pytest.approx(k2 / (2 * mu**2) - 1, rel=rtol)
    assert p.mean_carried_strain[0] == pytest.approx(k2 / (2 * mu), rel=rtol)
    assert p.carried_strain_std[0] == pytest.approx(np.sqrt(k3 / (3 * mu) - (k2 / (2 * mu)) ** 2),
                                                    rel=rtol)
    assert p.event_rate[0] == pytest.approx(1 / mu, rel=rtol)
    assert p.energy_release_rate[0] == pytest.approx(E * k2 / (2 * mu), rel=rtol)


@pytest.mark.parametrize("where", ["spread", "std_order_clipped", "energy_order_clipped",
                                   "coarse_grid_end"])
def test_heavy_tail_error_estimate_is_the_observed_order_formula(where):
    # m < 1: the estimate of step h is |q(h) − q(2h)| / (2^p − 1) with the observed order
    # p = log2(|q(2h) − q(4h)| / |q(h) − q(2h)|) clipped to [0.25, 2] (maxima over the
    # strains), where q(s) is what renewal returns at step s (extrapolated for E[A], H, U; the
    # plain solve otherwise): here from three independent calls. Strains ≥ 0.7 λ, above the
    # nested grids of all three steps (64 · 4h = 0.64 λ). 1e-6 relative: the three calls solve
    # the same grids over different lengths (causal solver), round-off only. Cases: strains
    # spread over [0.7 λ, 3 λ]; single strains where the error changes sign between the steps
    # so that the observed order is below the clip (std at 2.416 λ: log2 = −5.8; energy at
    # 0.715 λ: −4.0); the largest strain at 268 h, where n = 270 nodes must be padded to a
    # multiple of 8 for the solve at 8h to reach it (m = 0.3 there: observed orders of the
    # cumulative quantities 1.6–1.8, below the upper clip 2, so that the solves at 4h and 8h
    # count). The rates only for the spread strains: a
    # strain within a coarse step of a grid's end takes the one-sided rate of that end, and the
    # three calls' grids end at different places.
    lam, E, h = 1.1, 1.6, 1.1 / 400
    m = 0.3 if where == "coarse_grid_end" else 0.6
    eps = {"spread": lam * np.linspace(0.7, 3.0, 12), "std_order_clipped": [2.416 * lam],
           "energy_order_clipped": [0.715 * lam],
           "coarse_grid_end": h * np.array([256.0, 261.5, 268.0])}[where]
    q1, q2, q4 = (renewal(m=m, lam=lam, E=E, strain=eps, step=s) for s in (h, 2 * h, 4 * h))
    keys = ("mean_carried_strain", "carried_strain_std", "cumulative_events",
            "cumulative_energy")
    if where == "spread":
        keys += ("event_rate", "energy_release_rate")
    for k in keys:
        d1 = np.abs(getattr(q1, k) - getattr(q2, k)).max()
        d2 = np.abs(getattr(q2, k) - getattr(q4, k)).max()
        p = np.clip(np.log2(d2 / d1), 0.25, 2.0)
        assert q1.error_estimate[k] == pytest.approx(d1 / (2**p - 1), rel=1e-6), k
    assert q1.error_estimate["mean_stress"] == pytest.approx(
        E * q1.error_estimate["mean_carried_strain"], rel=1e-14)


def test_heavy_tail_nested_grids_are_solved_only_as_deep_as_needed():
    # Cost bound (module docstring): the nested grids of m < 1 are solved when a strain needs
    # them, one per factor 8 below 64 default steps, at most 8 deep; ε = 0 needs none (every
    # cumulative quantity is 0 there on any grid).
    lam = 1.0
    step = lam / 400
    assert len(renewal(m=0.5, lam=lam, strain=[0.0, 64 * step, 3.0])._heavy_tail.levels) == 1
    # 64 step / 8² ≤ 1.5 step < 64 step / 8: two nested grids
    assert len(renewal(m=0.5, lam=lam, strain=[0.0, 1.5 * step])._heavy_tail.levels) == 3
    assert len(renewal(m=0.5, lam=lam, strain=[1e-15])._heavy_tail.levels) == 9
    # the window densities share them (and add only what they need)
    p = renewal(m=0.5, lam=lam, strain=[1.0])
    p.threshold_pdf([0.5, 0.8], window=(0.2, 1.0))  # M(b − t) at 0.5 λ, 0.2 λ ≥ 64 step
    assert len(p._heavy_tail.levels) == 1
    p.threshold_pdf([0.9], window=(0.2, 1.0))  # M at 0.1 λ: one nested grid
    assert len(p._heavy_tail.levels) == 2
