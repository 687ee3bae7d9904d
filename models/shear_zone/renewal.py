"""Renewal-theory predictions for the annealed fiber bundle as ``N → ∞`` (docs/errata.md, FBM).

Fibers share no load, so each is an independent renewal process in strain whose
inter-renewal "times" are its Weibull(m, λ) thresholds; the carried strain of a fiber
is the *age* ``A(ε)`` of its process. With ``F``/``f`` the threshold cdf/pdf, ``H`` the
renewal function (expected breaks per fiber up to ε) and ``M = 1{≥0} + H`` the renewal
measure including the start,

    H(ε)        = F(ε) + ∫₀^ε H(ε − s) dF(s)              (renewal equation)
    τ(ε)/(N E)  = E[A(ε)] = ∫ (ε−u)(1 − F(ε−u)) dM(u)     (mean carried strain)
    U(ε)/N      = (E/2) ∫ K₂(ε − u) dM(u),  K₂(x) = E[t²; t ≤ x]
    h = dH/dε,  u = dU/dε,  u → E E[t²] / (2 E[t])  for ε → ∞,

and the thresholds of the breaks inside a strain window ``[a, b]`` have the density
``g(t) = f(t) [M(b − t) − M(a − t)]`` (per fiber; ``∫g = H(b) − H(a)``), which gives the
distribution of released energies ``U = E t²/2`` there (Fig. 3 insets).

Numerics: the renewal equation is solved on a uniform grid of spacing ``step`` by the
Riemann–Stieltjes trapezoid rule (Xie 1989), implicit in the newest value, with the
history convolution done blockwise by FFT; the other quantities are midpoint
Riemann–Stieltjes convolutions of ``dH`` with kernels known in closed form (incomplete
gamma functions). All are second order in ``step`` for m ≥ 1; rates are central
differences of the cumulative quantities. The solve is repeated with ``2·step`` and
the Richardson estimate ``|q(step) − q(2 step)|/3`` is returned as ``error_estimate``.
For m < 1 the first renewal is taken in closed form, the rest converges as
``step^(1+m)``, and the cumulative quantities (``E[A]``, ``H``, ``U``) are Richardson
extrapolated with that order from the solves at ``step`` and ``2·step`` (default step
λ/400: ``E[A]`` within 6e-6 of a converged solve at m = 0.5 over ε ≤ 6 λ, before 1.5e-4);
their ``error_estimate`` comes from the extrapolations at ``step``, ``2·step``, ``4·step``
with the observed order. Strains below 64 steps are taken from nested grids 8, 64, …
times finer (:class:`_HeavyTail`: the error there is self-similar in ε/step, so one grid's
extrapolation and estimate do not see it), and ``events_in_window`` and the window
densities use the same ``H`` as ``cumulative_events``.
For m = 1 everything is closed form (Poisson): ``h = 1/λ``, ``E[A] = λ(1 − e^{−ε/λ})``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import special

from models._checks import finite_array, positive


def _fftconvolve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``scipy.signal.fftconvolve``, imported on first use (importing scipy.signal costs
    1-4 s of start-up, paid by every worker and command that imports this module)."""
    from scipy.signal import fftconvolve

    return fftconvolve(a, b)

__all__ = ["RenewalPrediction", "renewal", "weibull_moment"]

_BLOCK = 1024


def weibull_moment(k: float, *, m: float, lam: float) -> float:
    """``E[t^k]`` of Weibull(m, λ): ``λ^k Γ(1 + k/m)``."""
    return float(lam**k * special.gamma(1.0 + k / m))


class _Weibull:
    def __init__(self, m: float, lam: float):
        self.m, self.lam = m, lam

    def cdf(self, x):
        return -np.expm1(-((np.maximum(x, 0.0) / self.lam) ** self.m))

    def pdf(self, x):
        x = np.asarray(x, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.maximum(x, 0.0) / self.lam
            out = self.m / self.lam * z ** (self.m - 1.0) * np.exp(-(z**self.m))
        return np.where(x > 0, out, 0.0)

    def partial_moment(self, k: float, x):
        """``E[t^k; t ≤ x]``."""
        a = 1.0 + k / self.m
        z = (np.maximum(x, 0.0) / self.lam) ** self.m
        return self.lam**k * special.gamma(a) * special.gammainc(a, z)


def _solve_renewal_function(F: np.ndarray) -> np.ndarray:
    """Renewal function on the grid from ``F`` on the grid (``F[0] = 0``)."""
    n = F.size
    H = np.zeros(n)
    if n < 2:
        return H
    dF = np.diff(F, prepend=0.0)  # dF[j] = F_j − F_{j−1}, dF[0] = 0
    c = 0.5 * dF[1]
    denom = 1.0 - c
    hbar = np.zeros(n)  # hbar[i] = (H_i + H_{i+1}) / 2
    for a in range(1, n, _BLOCK):
        b = min(a + _BLOCK, n)
        # History: Σ_{i=0}^{a−2} hbar_i dF_{n−i} for all n in [a, b), by one FFT.
        hist = _fftconvolve(hbar[: a - 1], dF[:b])[a:b] if a >= 2 else np.zeros(b - a)
        for nn in range(a, b):
            # In-block part: i from a−1 to nn−2.
            lo = a - 1
            s = hist[nn - a]
            if nn - 2 >= lo:
                s += np.dot(hbar[lo : nn - 1], dF[nn - lo : 1 : -1][: nn - 1 - lo])
            H[nn] = (F[nn] + c * H[nn - 1] + s) / denom
            hbar[nn - 1] = 0.5 * (H[nn - 1] + H[nn])
    return H


def _stieltjes(kernel, dH: np.ndarray, step: float) -> np.ndarray:
    """``K(ε_n) + Σ_{j=1}^n K((n − j + ½) step) dH_j`` for n = 0 … len(dH)."""
    n = dH.size
    x = np.arange(n + 1) * step
    half = kernel((np.arange(n) + 0.5) * step)
    conv = _fftconvolve(dH, half)[:n] if n else np.zeros(0)
    return kernel(x) + np.concatenate([[0.0], conv])


def _rate(q: np.ndarray, step: float) -> np.ndarray:
    return np.gradient(q, step, edge_order=2) if q.size > 2 else np.gradient(q, step)


@dataclass(frozen=True, eq=False)
class RenewalPrediction:
    """Renewal-theory (N → ∞) predictions on the requested strains, per fiber.

    Attributes
    ----------
    strain : ndarray
        The requested strains.
    mean_carried_strain : ndarray
        ``E[A(ε)] = τ(ε)/(N E)``.
    mean_stress : ndarray
        ``τ(ε)/N = E · E[A(ε)]``, stress per fiber (unit of E); also
        :attr:`stress_per_fiber`. ``FBMResult.stress`` is the bundle total ``τ``, so
        compare with ``FBMResult.stress_per_fiber``.
    carried_strain_std : ndarray
        Standard deviation of one fiber's carried strain (the bundle's mean stress
        fluctuates by ``E · std / √N``).
    cumulative_events, event_rate : ndarray
        ``H(ε)`` and ``h(ε) = dH/dε``, breaks per fiber (per unit strain).
    cumulative_energy, energy_release_rate : ndarray
        ``U(ε)/N`` and ``dU/dε / N`` (energy per fiber, per unit strain); also
        :attr:`energy_release_rate_per_fiber`, the counterpart of
        ``FBMResult.energy_release_rate_per_fiber`` (``FBMResult.energy_release_rate`` is
        the bundle total).
    asymptotic_energy_release_rate : float
        ``E E[t²] / (2 E[t])``, the ε → ∞ limit of ``energy_release_rate``.
    error_estimate : dict
        Richardson estimate of the absolute discretisation error of each array above.
    step : float
        Grid spacing used.
    """

    m: float
    lam: float
    E: float
    strain: np.ndarray
    mean_carried_strain: np.ndarray
    mean_stress: np.ndarray
    carried_strain_std: np.ndarray
    cumulative_events: np.ndarray
    event_rate: np.ndarray
    cumulative_energy: np.ndarray
    energy_release_rate: np.ndarray
    asymptotic_energy_release_rate: float
    error_estimate: dict
    step: float
    _grid_renewal: np.ndarray = field(repr=False)
    _heavy_tail: _HeavyTail | None = field(default=None, repr=False)

    @property
    def stress_per_fiber(self) -> np.ndarray:
        """:attr:`mean_stress` under the name of its simulated counterpart
        :meth:`models.shear_zone.fbm.FBMResult.stress_per_fiber` (``FBMResult.stress`` is the
        bundle total, N times larger)."""
        return self.mean_stress

    @property
    def energy_release_rate_per_fiber(self) -> np.ndarray:
        """:attr:`energy_release_rate` under the name of its simulated counterpart
        :meth:`models.shear_zone.fbm.FBMResult.energy_release_rate_per_fiber`."""
        return self.energy_release_rate

    def _measure(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self._heavy_tail is not None:  # m < 1: the same H as cumulative_events
            H = self._heavy_tail.events(np.maximum(x, 0.0))
        else:
            H = np.interp(x, np.arange(self._grid_renewal.size) * self.step, self._grid_renewal)
        return np.where(x >= 0, 1.0 + H, 0.0)

    def _window(self, window: Any) -> tuple[float, float]:
        a, b = (float(v) for v in window)
        end = (self._grid_renewal.size - 1) * self.step
        if not (0 <= a < b <= end * (1 + 1e-12)):
            raise ValueError(f"window must satisfy 0 ≤ a < b ≤ {end:g} (the solved strain "
                             f"range), got {window!r}")
        return a, b

    def events_in_window(self, window: Any) -> float:
        """Expected breaks per fiber with ``a < strain ≤ b``, ``H(b) − H(a)``."""
        a, b = self._window(window)
        return float(self._measure(np.array([b]))[0] - self._measure(np.array([a]))[0])

    def threshold_pdf(self, t: Any, *, window: Any) -> np.ndarray:
        """Density of the thresholds of breaks in ``window = (a, b)``, normalised to 1.

        ``g(t) = f(t) [M(b − t) − M(a − t)] / (H(b) − H(a))`` (module docstring).
        """
        a, b = self._window(window)
        t = finite_array("t", t)
        w = _Weibull(self.m, self.lam)
        g = w.pdf(t) * (self._measure(b - t) - self._measure(a - t))
        return g / self.events_in_window((a, b))

    def energy_pdf(self, energy: Any, *, window: Any) -> np.ndarray:
        """Density of released energies ``U = E t²/2`` of breaks in ``window``, normalised."""
        u = finite_array("energy", energy)
        out = np.zeros(u.shape)
        pos = u > 0
        t = np.sqrt(2.0 * u[pos] / self.E)
        out[pos] = self.threshold_pdf(t, window=window) / (self.E * t)
        return out


def _solve(w: _Weibull, E: float, step: float, n: int) -> dict:
    x = np.arange(n + 1) * step
    H = _solve_renewal_function(w.cdf(x))
    dH = np.diff(H)
    mean_a = _stieltjes(lambda y: y * (1.0 - w.cdf(y)), dH, step)
    mean_a2 = _stieltjes(lambda y: y * y * (1.0 - w.cdf(y)), dH, step)
    energy = 0.5 * E * _stieltjes(lambda y: w.partial_moment(2.0, y), dH, step)
    return {
        "H": H, "mean_carried_strain": mean_a, "mean_a2": mean_a2,
        "carried_strain_std": np.sqrt(np.maximum(mean_a2 - mean_a**2, 0.0)),
        "cumulative_events": H, "event_rate": _rate(H, step),
        "cumulative_energy": energy, "energy_release_rate": _rate(energy, step),
    }


def _at_strains(eps: np.ndarray, sol: dict, w: _Weibull, E: float, step: float) -> dict:
    """The quantities at ``eps`` for m < 1, where the first renewal's density ``t^{m−1}``
    is singular at 0: each cumulative quantity is its first-renewal closed form (``F``,
    ``ε(1 − F)``, ``ε²(1 − F)``, ``(E/2) E[t²; t ≤ ε]``) plus a remainder that is
    interpolated from the grid, and each rate is the closed-form derivative (``f``,
    ``(E/2) ε² f``) plus the grid derivative of the remainder. Linear interpolation of
    the whole (``√ε``-like for m = 0.5) between 0 and the first node was off by ~7×."""
    x = np.arange(sol["H"].size) * step
    first = {"cumulative_events": w.cdf,
             "mean_carried_strain": lambda y: y * (1.0 - w.cdf(y)),
             "mean_a2": lambda y: y * y * (1.0 - w.cdf(y)),
             "cumulative_energy": lambda y: 0.5 * E * w.partial_moment(2.0, y)}
    out, rest = {}, {}
    for k, fn in first.items():
        rest[k] = sol[k] - fn(x)
        out[k] = np.interp(eps, x, rest[k]) + fn(eps)
    out["event_rate"] = np.interp(eps, x, _rate(rest["cumulative_events"], step)) + w.pdf(eps)
    out["energy_release_rate"] = (np.interp(eps, x, _rate(rest["cumulative_energy"], step))
                                  + 0.5 * E * eps * eps * w.pdf(eps))
    out["carried_strain_std"] = np.sqrt(np.maximum(
        out.pop("mean_a2") - out["mean_carried_strain"] ** 2, 0.0))
    return out


#: Cumulative quantities extrapolated for m < 1. Not the rates (their error sits next to the
#: singularity at ε = 0, where the expansion in step^(1+m) does not hold) nor the standard
#: deviation (√(E[A²] − E[A]²) of two nearly equal moments below the first nodes: measured
#: 3× worse extrapolated at m = 0.5).
_CUMULATIVE = ("mean_carried_strain", "cumulative_events", "cumulative_energy")


def _extrapolated(q1: dict, q2: dict, order: float) -> dict:
    """Richardson extrapolation of the cumulative quantities of the solutions at steps h
    (``q1``) and 2h (``q2``) whose leading error is ``C h^order``; the rest is ``q1``'s."""
    out = dict(q1)
    for k in _CUMULATIVE:
        out[k] = q1[k] + (q1[k] - q2[k]) / (2.0**order - 1.0)
    return out


def _observed_order_error(q1: dict, q2: dict, q4: dict) -> dict:
    """Error of ``q1`` (step h) from the solutions at h, 2h and 4h with the observed
    order ``p = log2(|q2 − q4| / |q1 − q2|)`` (clipped to [0.25, 2]): ``|q1 − q2| /
    (2^p − 1)``. For m < 1 the order is below the nominal 2 (measured 1–1.6)."""
    err = {}
    for k in _KEYS:
        d1 = float(np.max(np.abs(q1[k] - q2[k]), initial=0.0))
        d2 = float(np.max(np.abs(q2[k] - q4[k]), initial=0.0))
        p = float(np.clip(np.log2(d2 / d1), 0.25, 2.0)) if d1 > 0 and d2 > 0 else 2.0
        err[k] = d1 / (2.0**p - 1.0)
    return err


_KEYS = ("mean_carried_strain", "carried_strain_std", "cumulative_events", "event_rate",
         "cumulative_energy", "energy_release_rate")

#: m < 1: strains below _LEVEL_NODES steps of a grid are taken from a nested grid _LEVEL_RATIO
#: times finer, at most _MAX_LEVELS deep: down to 64 step / 8^8 = 1e-8 λ for the default step
#: (below that from the deepest grid, whose relative error in H − F ~ ε^{2m} is then O(1) but
#: its absolute error < 1e-8 for m ≥ 0.5); each level costs ~20 ms, solved when first needed.
_LEVEL_NODES, _LEVEL_RATIO, _MAX_LEVELS = 64, 8, 8


class _HeavyTail:
    """The m < 1 solution: closed-form first renewal (:func:`_at_strains`), Richardson
    extrapolation of the cumulative quantities with the order 1 + m from the solves at h and
    2h, error estimate from h, 2h, 4h (and 8h) with the observed order, on nested grids.

    Near ε = 0 the grid's error is self-similar: at ε = j·h the relative error of the part
    beyond the first renewal depends on j, not on h (36 % of ``H − F`` at the first node for
    m = 0.5: the trapezoid rule puts half of a cell's mass of the singular ``dF`` at either
    end), so the solves at h, 2h, 4h agree there and neither the extrapolation nor the error
    estimate sees it (one grid: ``H`` off by 1 % at 0.0013 λ with an estimate 200× smaller,
    the std by 20–180 %). Level ``k ≥ 1`` solves [0, (8·_LEVEL_NODES + 8) h_k] with
    ``h_k = h / 8^k`` and answers the strains in [_LEVEL_NODES h_k, _LEVEL_NODES h_{k−1});
    level 0 (the full grid of ``n`` steps) the strains from _LEVEL_NODES h up and ε = 0 (where
    the cumulative quantities are 0 on every grid). Levels are solved when first needed."""

    def __init__(self, w: _Weibull, E: float, step: float, n: int):
        self.w, self.E, self.step = w, E, step
        self.levels = [self._solves(step, n + (-n) % 8)]
        self._remainders: dict[int, np.ndarray] = {}

    def _solves(self, h: float, n: int) -> tuple[float, list]:
        return h, [_solve(self.w, self.E, j * h, n // j) for j in (1, 2, 4, 8)]

    def level_of(self, x: np.ndarray) -> np.ndarray:
        """Index of the level that answers each strain."""
        lev = np.zeros(x.shape, dtype=int)
        for k in range(1, _MAX_LEVELS + 1):
            below = (x > 0) & (x < _LEVEL_NODES * self.step / _LEVEL_RATIO ** (k - 1))
            if not below.any():
                break
            lev[below] = k
        return lev

    def _ensure(self, lev: np.ndarray) -> None:
        while len(self.levels) <= lev.max(initial=0):
            self.levels.append(self._solves(self.step / _LEVEL_RATIO ** len(self.levels),
                                            8 * _LEVEL_NODES + 8))

    def _level_at(self, k: int, x: np.ndarray) -> tuple[dict, dict]:
        h, sols = self.levels[k]
        q = [_at_strains(x, s, self.w, self.E, j * h)
             for s, j in zip(sols, (1, 2, 4, 8), strict=True)]
        # cumulative quantities: the error C h^(1+m) removed from the solves at h and 2h
        # (measured order 1.3, 1.5, 1.7 at m = 0.3, 0.5, 0.7), what remains estimated from
        # the extrapolations at h, 2h and 4h; the others: the solve at h, estimated likewise
        r = [_extrapolated(q[i], q[i + 1], 1.0 + self.w.m) for i in range(3)]
        err = _observed_order_error(*r)
        raw = _observed_order_error(*q[:3])
        err.update({key: raw[key] for key in _KEYS if key not in _CUMULATIVE})
        return r[0], err

    def at(self, x: np.ndarray) -> tuple[dict, dict]:
        """The quantities at ``x`` and their error estimate (the largest over the levels)."""
        lev = self.level_of(x)
        self._ensure(lev)
        out = {k: np.zeros(x.shape) for k in _KEYS}
        err = dict.fromkeys(_KEYS, 0.0)
        for k in range(len(self.levels)):
            sel = lev == k
            if k > 0 and not sel.any():
                continue
            q, e = self._level_at(k, x[sel])
            for key in _KEYS:
                out[key][sel] = q[key]
                err[key] = max(err[key], e[key])
        return out, err

    def events(self, x: np.ndarray) -> np.ndarray:
        """``cumulative_events`` at ``x`` as :meth:`at` gives it, cheaply: F plus the
        extrapolated remainder at the level's nodes, interpolated (linear interpolation on
        the coarse grid is linear on the fine one, so this is the same up to round-off)."""
        lev = self.level_of(x)
        self._ensure(lev)
        H = np.zeros(x.shape)
        for k in np.unique(lev):
            nodes = np.arange(self.levels[k][1][0]["H"].size) * self.levels[k][0]
            if k not in self._remainders:
                self._remainders[k] = (self._level_at(k, nodes)[0]["cumulative_events"]
                                       - self.w.cdf(nodes))
            sel = lev == k
            H[sel] = self.w.cdf(x[sel]) + np.interp(x[sel], nodes, self._remainders[k])
        return H


def renewal(*, m: float, lam: float, E: float = 1.0, strain: Any,
            step: float | None = None) -> RenewalPrediction:
    """Renewal-theory predictions of the annealed bundle for N → ∞.

    Parameters
    ----------
    m, lam : float
        Weibull modulus and scale (strain) of the thresholds, > 0.
    E : float
        Fiber modulus (stress per unit strain per fiber), > 0.
    strain : array_like
        Strains (≥ 0) at which to return the predictions.
    step : float, optional
        Grid spacing of the solver (fidelity knob; error ∝ step² for m ≥ 1). Default
        ``λ / (200 m)`` for m ≥ 1 (below 1e-5 absolute in ``mean_carried_strain`` for
        m = 2) and ``λ / 400`` for m < 1 (extrapolated, below 1e-5 λ in
        ``mean_carried_strain`` for 0.5 ≤ m < 1 over ε ≤ 6 λ; near 0, down to 1e-8 λ,
        relative ≤ 1e-5 in H, E[A], U and ≤ 2e-4 in the std; ~0.07 s).

    Returns
    -------
    RenewalPrediction

    Examples
    --------
    >>> p = renewal(m=1.0, lam=1.0, strain=[0.5, 2.0])
    >>> np.allclose(p.mean_carried_strain, 1 - np.exp(-np.array([0.5, 2.0])), atol=1e-5)
    True
    >>> round(p.asymptotic_energy_release_rate, 6)  # E[t²]/(2E[t]) = 2/2
    1.0
    """
    m, lam, E = positive("m", m), positive("lam", lam), positive("E", E)
    eps = finite_array("strain", strain)
    if eps.size and eps.min() < 0:
        raise ValueError(f"strain must be ≥ 0, got {float(eps.min())!r}")
    if step is None:
        step = lam / (200.0 * m) if m >= 1.0 else lam / 400.0
    else:
        step = positive("step", step)
    end = float(eps.max()) if eps.size else 0.0
    n = max(int(np.ceil(end / step)) + 2, 4)
    n += n % 2  # so that the coarse grid (2·step) hits the same end point
    w = _Weibull(m, lam)
    heavy = None
    if m < 1.0:  # singular density at 0: closed-form first renewal, extrapolation, levels
        heavy = _HeavyTail(w, E, step, n)
        out, err = heavy.at(eps)
        fine = heavy.levels[0][1][0]
    else:
        fine = _solve(w, E, step, n)
        coarse = _solve(w, E, 2.0 * step, n // 2)
        x_f, x_c = np.arange(n + 1) * step, np.arange(n // 2 + 1) * 2.0 * step
        out = {k: np.interp(eps, x_f, fine[k]) for k in _KEYS}
        err = {k: float(np.max(np.abs(np.interp(eps, x_c, coarse[k]) - out[k]),
                               initial=0.0)) / 3.0 for k in _KEYS}
    err["mean_stress"] = E * err["mean_carried_strain"]
    return RenewalPrediction(
        m=m, lam=lam, E=E, strain=eps, mean_stress=E * out["mean_carried_strain"],
        asymptotic_energy_release_rate=0.5 * E * weibull_moment(2, m=m, lam=lam)
        / weibull_moment(1, m=m, lam=lam),
        error_estimate=err, step=step, _grid_renewal=fine["H"], _heavy_tail=heavy, **out,
    )
