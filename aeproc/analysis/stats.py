# ruff: noqa: N802, N815  (unit suffixes such as _dBAE, _m are the project convention)
"""Energy statistics: CCDFs, power-law fits with x_min and goodness of fit, alternatives,
Gutenberg–Richter b-values, and activity versus displacement.

Why not the ``powerlaw`` package for the fits
---------------------------------------------
``powerlaw`` 2.0 gives the same continuous MLE and KS-minimising x_min as this module (a test
checks they agree on a sample), but (i) one ``Fit`` of 4 000 values takes ~0.6 s, so the
semi-parametric bootstrap p-value (hundreds of refits, which ``powerlaw`` does not offer)
would take minutes; here the x_min scan is a compiled branch and bound (α from suffix
sums in O(1), each candidate dropped as soon as part of its tail is farther from its fit
than the best so far: ~1 s at 10⁶ values instead of hours, the same result as the full
scan, bit for bit) and the bootstrap takes an explicit :class:`numpy.random.Generator`;
(ii) its truncated log-normal fit can run off to μ ≈ −100, σ ≈ 9 on power-law data (an
optimiser without bounds); (iii) its exponential λ comes from a numerical optimiser
(relative error ~1e-4) where the MLE has a closed form. The models here are continuous
(AE energies are continuous).

Conventions
-----------
- Power law on the tail x ≥ x_min: ``p(x) = (α−1)/x_min · (x/x_min)^−α``; α̂ = 1 + n/Σ ln(x/x_min),
  standard error (α̂−1)/√n (Clauset, Shalizi & Newman 2009, Eq. 3.2 and 3.3).
- x_min minimises the KS distance between the tail and its fitted power law, over every
  distinct value leaving at least ``min_tail`` points (Clauset et al. Sect. 3.3). The KS
  distance is the true supremum, taken on both sides of each step of the empirical CDF;
  Clauset's ``plfit.m`` and ``powerlaw`` each evaluate one side only, so their D is slightly
  smaller and their x_min can differ where D(x_min) is flat (α at a given x_min is identical).
- Goodness of fit: ``p`` = fraction of ``n_boot`` semi-parametric bootstrap samples (tail
  drawn from the fit with probability n_tail/n, body resampled from the data below x_min,
  x_min re-selected on each) whose KS distance ≥ the data's. p < 0.1 rejects the power law.
- Alternatives (exponential, log-normal) are fitted on the same tail by maximum likelihood,
  truncated at x_min, and compared with Vuong's normalised log-likelihood ratio
  R/(σ√n); two-sided p = erfc(|R|/(σ√(2n))). Positive R favours the power law.
- Magnitudes of AE hits: ``M = amplitude_dBAE / 20`` = log10(A / 1 µV), the amplitude analogue
  of Richter's log-amplitude magnitude used in AE b-value studies. b-values follow
  Aki (1965) with Utsu's binning correction: b = log10(e) / (M̄ − (M_c − ΔM/2)), or the exact
  MLE of binned magnitudes (Tinti & Mulargia 1987): b = log10(1 + ΔM/(M̄ − M_c)) / ΔM, which
  removes Utsu's residual bias for coarse bins (−2.4 % at b ΔM = 0.24); uncertainty of
  Shi & Bolt (1982): σ_b = ln(10) b² √(Σ(M−M̄)²/(n(n−1))), and Aki's b/√n.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd

from aeproc.analysis import _progress
from aeproc.core.errors import AeprocError
from models._checks import choice, finite_array, in_range, positive, positive_int

__all__ = [
    "BValueFit",
    "PowerLawFit",
    "activity_vs_displacement",
    "b_value",
    "ccdf",
    "ccdfs",
    "compare_alternatives",
    "fit_power_law",
    "magnitude_of_completeness",
    "magnitudes_from_dBAE",
    "power_law_table",
]


def _values(x: Any, name: str = "x", *, positive_only: bool = False) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).ravel()
    if a.size == 0:
        raise AeprocError(f"{name} is empty: no events to analyse (empty catalog or group?)")
    a = finite_array(name, a)
    if positive_only and np.any(a <= 0):
        raise AeprocError(
            f"{name} holds {int((a <= 0).sum())} value(s) ≤ 0 (smallest {a.min()!r}); power-law "
            "fits need x > 0: filter the catalog first"
        )
    return a


def _groups(catalog: pd.DataFrame, column: str, by: str | Sequence[str] | None):
    if not isinstance(catalog, pd.DataFrame):
        raise AeprocError(f"catalog must be a pandas DataFrame, got {type(catalog).__name__}")
    if len(catalog) == 0:
        raise AeprocError("the catalog is empty: nothing to compute statistics on")
    keys = [] if by is None else [by] if isinstance(by, str) else list(by)
    missing = [c for c in [column, *keys] if c not in catalog.columns]
    if missing:
        raise AeprocError(f"catalog lacks column(s) {missing}; it has {list(catalog.columns)}")
    if not keys:
        return keys, [((), catalog)]
    return keys, [(k if isinstance(k, tuple) else (k,), g)
                  for k, g in catalog.groupby(keys, sort=True, observed=True)]


# --------------------------------------------------------------------------- CCDF


def ccdf(x: Any) -> tuple[np.ndarray, np.ndarray]:
    """Empirical complementary CDF ``P(X ≥ x)`` at each distinct value (ties counted once).

    Examples
    --------
    >>> v, p = ccdf([3.0, 1.0, 2.0, 2.0])
    >>> v.tolist(), p.tolist()
    ([1.0, 2.0, 3.0], [1.0, 0.75, 0.25])
    """
    a = _values(x)
    v, counts = np.unique(a, return_counts=True)
    above = a.size - np.r_[0, np.cumsum(counts)[:-1]]
    return v, above / a.size


def ccdfs(
    catalog: pd.DataFrame, *, column: str = "energy_V2s", by: str | Sequence[str] | None = "role"
) -> pd.DataFrame:
    """CCDFs of ``column`` per group (e.g. by ``"role"``, ``"trace_id"``, ``"fiber_class"``).

    Returns a long DataFrame: the group keys, ``column`` (distinct values), ``ccdf`` and
    ``n`` (events in the group).
    """
    keys, groups = _groups(catalog, column, by)
    parts = []
    for key, g in groups:
        v, p = ccdf(g[column].to_numpy())
        part = pd.DataFrame({column: v, "ccdf": p, "n": len(g)})
        for name, val in zip(keys, key, strict=True):
            part.insert(keys.index(name), name, val)
        parts.append(part)
    return pd.concat(parts, ignore_index=True)


# --------------------------------------------------------------------------- power law


@dataclass(frozen=True)
class PowerLawFit:
    """A continuous power law fitted to the tail x ≥ ``xmin``.

    Attributes: ``alpha``, ``alpha_se`` ((α−1)/√n_tail), ``xmin``, ``n_tail``, ``n``,
    ``ks_D`` (KS distance of the tail to the fit), ``p_value`` (bootstrap goodness of fit;
    NaN when ``n_boot == 0``), ``n_boot``, ``xmin_method`` (``"ks"`` or ``"fixed"``).
    """

    alpha: float
    alpha_se: float
    xmin: float
    n_tail: int
    n: int
    ks_D: float
    p_value: float
    n_boot: int
    xmin_method: str

    def ccdf(self, x: Any) -> np.ndarray:
        """Model ``P(X ≥ x)`` of the whole sample: ``(n_tail/n)(x/xmin)^(1−α)`` for x ≥ xmin."""
        x = np.asarray(x, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            p = self.n_tail / self.n * (x / self.xmin) ** (1 - self.alpha)
        return np.where(x >= self.xmin, p, np.nan)


def _log_suffix(xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``log xs`` and its suffix sums ``S[i] = Σ_{j ≥ i} log xs[j]`` (``S[n] = 0``)."""
    lx = np.log(xs)
    suffix = np.empty(lx.size + 1)
    suffix[-1] = 0.0
    np.cumsum(lx[::-1], out=suffix[-2::-1])  # written in place, reversed: the same additions
    return lx, suffix


def _alpha_ks(xs: np.ndarray, cand: np.ndarray, *, chunk: int = 64,
              max_elements: int = 1 << 22,
              logs: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, ...]:
    """α̂ and KS distance for tails starting at sorted indices ``cand`` of sorted ``xs``.

    The reference: every candidate over its whole tail, O(n) each. At most
    ``max_elements`` candidate × sample elements are computed at once (~200 MB of
    temporaries whatever the catalog's size); each candidate's row is independent and its
    maximum exact, so the result does not depend on ``chunk`` or ``max_elements``.
    ``logs``: :func:`_log_suffix` of ``xs`` when the caller has it.
    """
    n = xs.size
    chunk = max(1, min(int(chunk), int(max_elements) // max(n, 1)))
    lx, suffix = _log_suffix(xs) if logs is None else logs
    m = n - cand
    with np.errstate(divide="ignore"):
        alpha = 1 + m / (suffix[cand] - m * lx[cand])
    D = np.empty(cand.size)
    for lo in range(0, cand.size, chunk):
        c = cand[lo : lo + chunk]
        j0 = int(c.min())
        j = np.arange(j0, n)
        rank = j[None, :] - c[:, None]  # 0-based position in each tail (<0: not in the tail)
        mm = (n - c)[:, None].astype(np.float64)
        a = alpha[lo : lo + chunk, None]
        with np.errstate(over="ignore", invalid="ignore"):
            F = 1 - np.exp((1 - a) * (lx[None, j] - lx[c][:, None]))
        d = np.maximum(np.abs((rank + 1) / mm - F), np.abs(rank / mm - F))
        D[lo : lo + chunk] = np.where(rank >= 0, d, 0.0).max(axis=1)
    return alpha, D


#: candidates whose compiled KS distance lies within this of the smallest are re-evaluated
#: by :func:`_alpha_ks` (numba's and NumPy's ``exp`` differ by ~1 ulp: ~1e-16 in D)
_KS_MARGIN = 1e-10
#: candidates of the first, coarse pass of :func:`_argmin_ks` (evenly spaced in rank)
_KS_GRID = 64


def _argmin_ks(
    xs: np.ndarray, cand: np.ndarray, *, cap: float | None = None
) -> tuple[int, float, float] | None:
    """(k, α̂, D) of the first minimum of ``_alpha_ks(xs, cand)``'s D, the same bits.

    Branch and bound (:func:`aeproc.analysis._stats_kernels.scan`): a coarse grid of
    candidates first, then the rest, interval by interval from the grid's best, each dropped
    as soon as part of its tail shows a larger distance than the best so far; the
    candidates left within ``_KS_MARGIN`` of the smallest are re-evaluated with
    :func:`_alpha_ks`, whose first minimum is returned. With ``cap`` (the caller only
    compares the minimum with ``cap``): ``None`` when every distance exceeds
    ``cap + _KS_MARGIN``; the compiled minimum (to round-off) when it is below
    ``cap − _KS_MARGIN``; else as without ``cap``, or a candidate whose distance exceeds it.
    """
    from aeproc.analysis import _stats_kernels

    n = xs.size
    lx, suffix = _log_suffix(xs)
    cand = np.ascontiguousarray(cand, dtype=np.int64)
    dist = np.empty(cand.size)
    done = np.zeros(cand.size, dtype=np.bool_)
    d_star = np.inf if cap is None else float(cap)
    pos = np.unique(np.round(np.linspace(0, cand.size - 1, min(_KS_GRID, cand.size)))
                    .astype(np.int64))
    d_star, hint = _stats_kernels.scan(lx, suffix, cand, pos, d_star, _KS_MARGIN, dist, done, n)
    # the rest, interval by interval of the grid (lowest distance at either end first),
    # each from its better end: D* falls early, so most candidates drop after a few points
    left, right = dist[pos[:-1]], dist[pos[1:]]
    order = np.empty(cand.size - pos.size, dtype=np.int64)  # every candidate off the grid
    at = 0
    for i in np.argsort(np.minimum(left, right), kind="stable"):
        lo, hi = pos[i] + 1, pos[i + 1]
        if hi > lo:
            order[at : at + hi - lo] = (np.arange(lo, hi) if left[i] <= right[i]
                                        else np.arange(hi - 1, lo - 1, -1))
            at += hi - lo
    if order.size:
        _stats_kernels.scan(lx, suffix, cand, order, d_star, _KS_MARGIN, dist, done, hint)
    if not done.any():
        return None  # every distance exceeds cap + margin
    d_min = dist[done].min()
    if cap is not None and d_min + _KS_MARGIN < cap:
        # below the cap beyond round-off: the compiled distance answers the caller
        k = int(np.flatnonzero(done & (dist == d_min))[0])
        mk = n - cand[k]  # α̂ as _alpha_ks computes it (the same operations: the same bits)
        return k, float(1 + mk / (suffix[cand[k]] - mk * lx[cand[k]])), float(d_min)
    near = np.flatnonzero(done & (dist <= d_min + _KS_MARGIN))
    a, Dn = _alpha_ks(xs, cand[near], logs=(lx, suffix))
    q = int(np.argmin(Dn))
    return int(near[q]), float(a[q]), float(Dn[q])


def _fit(
    xs: np.ndarray, xmin: float | None, min_tail: int, n_cand: int | None,
    cap: float | None = None,
) -> tuple[float, float, int, float]:
    """(alpha, xmin, n_tail, D) for sorted ``xs``; scan x_min when ``xmin`` is None.

    ``cap`` (scan only): a bound the caller compares D with (the bootstrap). The result's
    D is then on the same side of ``cap`` as the exact one, but exact only within
    ``_KS_MARGIN`` of it (below: the compiled D; above: any D > ``cap``, or
    ``(nan, nan, 0, inf)`` when the scan dropped every candidate).
    """
    n = xs.size
    if xmin is not None:
        i = int(np.searchsorted(xs, xmin, side="left"))
        if n - i < 2:
            raise AeprocError(f"xmin={xmin!r} leaves {n - i} value(s) in the tail; need ≥ 2")
        if xs[i] == xs[-1]:
            raise AeprocError(f"xmin={xmin!r} leaves a tail of one repeated value "
                              f"({float(xs[-1])!r}, {n - i} times): no power law fits it; "
                              "choose an xmin below it")
        a, D = _alpha_ks(xs, np.array([i]))
        return float(a[0]), float(xmin), n - i, float(D[0])
    first = np.flatnonzero(np.r_[True, xs[1:] > xs[:-1]])  # first index of each distinct value
    # a tail must hold two distinct values: on one repeated value α̂ = ∞ and D is NaN
    cand = first[(n - first >= min_tail) & (xs[first] < xs[-1])]
    del first  # (n int64s fewer while the scan runs)
    if cand.size == 0:
        raise AeprocError(f"{n} values leave no x_min with ≥ min_tail={min_tail} values, of "
                          "at least two distinct values, in the tail")
    if n_cand is not None and cand.size > n_cand:
        # coarse grid evenly spaced in rank, then every candidate between the best one's
        # neighbours on that grid
        pos = np.unique(np.round(np.linspace(0, cand.size - 1, n_cand)).astype(np.int64))
        q = _argmin_ks(xs, cand[pos])[0]
        lo, hi = pos[max(q - 1, 0)], pos[min(q + 1, pos.size - 1)]
        cand = cand[lo : hi + 1]
    best = _argmin_ks(xs, cand, cap=cap)
    if best is None:
        return np.nan, np.nan, 0, np.inf
    k, a, D = best
    return a, float(xs[cand[k]]), int(n - cand[k]), D


def fit_power_law(
    x: Any,
    *,
    xmin: float | Literal["ks"] = "ks",
    min_tail: int = 50,
    xmin_candidates: int | None = None,
    n_boot: int = 0,
    rng: np.random.Generator | None = None,
    progress: Callable[[int], None] | None = None,
) -> PowerLawFit:
    """Maximum-likelihood power law with KS-selected x_min and a bootstrap p-value.

    Parameters
    ----------
    x : array_like
        Values > 0 (e.g. ``energy_V2s`` of one channel).
    xmin : float or "ks"
        A fixed lower bound, or ``"ks"`` to choose it by minimising the KS distance.
    min_tail : int
        Fewest values a candidate x_min may leave in the tail (``"ks"`` only).
    xmin_candidates : int, optional
        ``None`` (default, exact) tries every distinct value, by branch and bound (most
        candidates are dropped after a few points of their tail: ~0.5 s at 10⁶ values,
        with the result of the full O(n²) scan); an integer k tries k values evenly spaced
        in rank, then every value between the best one's grid neighbours: no faster any
        more, and it can miss the minimum (``benchmarks/bench_stats.py``). The bootstrap
        refits use the same setting.
    n_boot : int
        Bootstrap samples for the goodness-of-fit p-value (0: skip). Its standard error is
        about √(p(1−p)/n_boot); Clauset et al. advise ≥ 2 500 for ±0.01.
    rng : numpy.random.Generator
        Required when ``n_boot > 0``.
    progress : callable, optional
        Called with 1 after each bootstrap sample (``n_boot`` calls; default: the callback
        of the current context, ``aeproc.analysis._progress.ticking``, which
        :func:`aeproc.pipeline.process` sets). The random numbers do not depend on it.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> x = (1 - rng.random(5000)) ** (-1 / 1.5)     # α = 2.5 above x_min = 1
    >>> fit = fit_power_law(x, xmin=1.0)
    >>> abs(fit.alpha - 2.5) < 3 * fit.alpha_se
    True
    """
    xs = np.sort(_values(x, positive_only=True))
    min_tail = positive_int("min_tail", min_tail, minimum=2)
    n_boot = positive_int("n_boot", n_boot, minimum=0)
    fixed = None if xmin == "ks" else positive("xmin", xmin)
    n_cand = None if xmin_candidates is None else positive_int("xmin_candidates", xmin_candidates,
                                                                minimum=3)
    alpha, x0, n_tail, D = _fit(xs, fixed, min_tail, n_cand)
    p = np.nan
    if n_boot:
        if not isinstance(rng, np.random.Generator):
            raise AeprocError("n_boot > 0 needs rng=numpy.random.default_rng(seed)")
        body = xs[xs < x0]
        n_b = xs.size if fixed is None else n_tail
        exceed = 0
        done = _progress.current() if progress is None else progress
        for _ in range(n_boot):
            k = rng.binomial(n_b, n_tail / n_b) if fixed is None else n_b
            tail = x0 * (1 - rng.random(k)) ** (-1 / (alpha - 1))
            sample = np.sort(np.r_[rng.choice(body, n_b - k) if n_b > k else [], tail])
            # cap: only whether its D reaches the data's matters
            exceed += _fit(sample, fixed, min(min_tail, sample.size), n_cand,
                           cap=D if np.isfinite(D) else None)[3] >= D
            if done is not None:
                done(1)
        p = exceed / n_boot
    return PowerLawFit(alpha, (alpha - 1) / math.sqrt(n_tail), x0, n_tail, xs.size, D, p,
                       n_boot, "ks" if fixed is None else "fixed")


def _loglik_alternative(tail: np.ndarray, xmin: float, name: str) -> tuple[np.ndarray, dict]:
    """Pointwise log-likelihood of the MLE ``name`` distribution truncated at ``xmin``."""
    from scipy import optimize
    from scipy.special import log_ndtr

    if name == "exponential":
        lam = 1 / (tail.mean() - xmin)
        return np.log(lam) - lam * (tail - xmin), {"lambda": lam}
    lx = np.log(tail)
    l0 = math.log(xmin)

    def ll(theta: np.ndarray) -> np.ndarray:
        mu, sig = theta[0], math.exp(theta[1])
        z = (lx - mu) / sig
        norm = math.log(sig * math.sqrt(2 * math.pi))
        return -0.5 * z * z - norm - lx - log_ndtr(-(l0 - mu) / sig)

    # bounded: on power-law data the likelihood keeps rising towards μ → −∞, σ → ∞
    start = np.array([lx.mean(), math.log(max(lx.std(), 1e-3))])
    bounds = [(l0 - 50 * (lx.std() + 1), lx.max()), (math.log(1e-4), math.log(50))]
    res = optimize.minimize(lambda t: -ll(t).sum(), start, method="L-BFGS-B", bounds=bounds)
    return ll(res.x), {"mu": float(res.x[0]), "sigma": float(math.exp(res.x[1]))}


def compare_alternatives(
    x: Any,
    fit: PowerLawFit,
    *,
    alternatives: Sequence[str] = ("exponential", "lognormal"),
    significance: float = 0.1,
) -> pd.DataFrame:
    """Vuong likelihood-ratio tests of the power law against alternatives on its tail.

    Returns one row per alternative: ``alternative``, ``parameters`` (dict of the MLE),
    ``log_likelihood_ratio`` R (power law − alternative), ``normalized_ratio`` R/(σ√n),
    ``p_value`` (two-sided) and ``favoured`` (``"power_law"``, the alternative, or
    ``"inconclusive"`` when p ≥ ``significance``).
    """
    from scipy.special import erfc

    xs = _values(x, positive_only=True)
    tail = xs[xs >= fit.xmin]
    sig = in_range("significance", significance, 0, 1, closed="neither")
    ll_pl = np.log(fit.alpha - 1) - np.log(fit.xmin) - fit.alpha * np.log(tail / fit.xmin)
    rows = []
    for name in alternatives:
        choice("alternative", name, ("exponential", "lognormal"))
        ll_alt, params = _loglik_alternative(tail, fit.xmin, name)
        d = ll_pl - ll_alt
        R, s = float(d.sum()), float(d.std())
        z = R / (s * math.sqrt(d.size)) if s > 0 else 0.0
        p = float(erfc(abs(z) / math.sqrt(2)))
        fav = "inconclusive" if p >= sig else ("power_law" if R > 0 else name)
        rows.append({"alternative": name, "parameters": params, "log_likelihood_ratio": R,
                     "normalized_ratio": z, "p_value": p, "favoured": fav})
    return pd.DataFrame(rows)


def power_law_table(
    catalog: pd.DataFrame,
    *,
    column: str = "energy_V2s",
    by: str | Sequence[str] | None = "role",
    **kwargs: Any,
) -> pd.DataFrame:
    """:func:`fit_power_law` per group: one row with the group keys and the fit's fields.

    Groups too small to fit get NaNs and the reason in ``note`` instead of failing.
    """
    keys, groups = _groups(catalog, column, by)
    rows = []
    for key, g in groups:
        row = dict(zip(keys, key, strict=True))
        try:
            row.update(vars(fit_power_law(g[column].to_numpy(), **kwargs)), note="")
        except AeprocError as exc:
            row.update(alpha=np.nan, alpha_se=np.nan, xmin=np.nan, n_tail=0, n=len(g),
                       ks_D=np.nan, p_value=np.nan, note=str(exc))
        rows.append(row)
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- b-value


def magnitudes_from_dBAE(amplitude_dBAE: Any) -> np.ndarray:
    """AE magnitudes ``M = amplitude_dBAE / 20`` (= log10(A/1 µV)).

    Examples
    --------
    >>> magnitudes_from_dBAE([40.0, 60.0]).tolist()
    [2.0, 3.0]
    """
    return np.asarray(amplitude_dBAE, dtype=np.float64) / 20.0


@dataclass(frozen=True)
class BValueFit:
    """Gutenberg–Richter fit ``log10 N(≥M) = a − b M`` for M ≥ ``mc``.

    ``b_se_aki`` = b/√n; ``b_se_shi_bolt`` = ln10 · b² · √(Σ(M−M̄)²/(n(n−1))); ``a_value`` =
    log10 n + b·mc; ``mc_method`` is ``"maxc"``, ``"gft"`` or ``"fixed"``.
    """

    b: float
    b_se_aki: float
    b_se_shi_bolt: float
    a_value: float
    mc: float
    n: int
    bin_width: float
    mc_method: str


def _binned(m: Any, bin_width: float) -> tuple[np.ndarray, float]:
    dm = positive("bin_width", bin_width, allow_zero=True)
    mags = _values(m, "magnitudes")
    return (np.round(mags / dm) * dm if dm > 0 else mags), dm


def _aki(
    mags: np.ndarray, mc: float, dm: float, estimator: str = "aki_utsu"
) -> tuple[float, int, float]:
    sel = mags[mags >= mc - 1e-9 * max(dm, 1.0)]
    if sel.size < 2:
        raise AeprocError(f"only {sel.size} magnitude(s) ≥ mc={mc:g}; a b-value needs ≥ 2")
    mean = float(sel.mean())
    denom = mean - (mc - dm / 2)
    if denom <= 0:
        raise AeprocError(f"all magnitudes ≥ mc={mc:g} sit in one bin: b is unbounded")
    ss = float(np.sum((sel - mean) ** 2))
    if estimator == "tinti_mulargia" and dm > 0:
        return math.log10(1 + dm / (mean - mc)) / dm, sel.size, ss
    return math.log10(math.e) / denom, sel.size, ss


def magnitude_of_completeness(
    magnitudes: Any,
    *,
    bin_width: float,
    method: Literal["maxc", "gft"] = "maxc",
    maxc_correction: float = 0.0,
    gft_level: float = 0.9,
    min_events: int = 50,
) -> float:
    """Magnitude of completeness M_c.

    ``"maxc"``: the most populated magnitude bin plus ``maxc_correction`` (Woessner & Wiemer
    2005 advise +0.2 on earthquake scales, as maxc underestimates a gradual roll-off).
    ``"gft"`` (Wiemer & Wyss 2000): the smallest M_c whose fitted GR law explains the
    cumulative counts above it with residual ``R = 100 − 100 Σ|B_i−S_i|/ΣB_i ≥ 100·gft_level``;
    if none reaches it, the M_c with the best R. Magnitudes are binned to ``bin_width`` > 0.
    """
    mags, dm = _binned(magnitudes, bin_width)
    if dm == 0:
        raise AeprocError("magnitude_of_completeness needs bin_width > 0 (magnitude bins)")
    choice("method", method, ("maxc", "gft"))
    k = np.round(mags / dm).astype(np.int64)
    bins, counts = np.unique(k, return_counts=True)
    if method == "maxc":
        return round(float(bins[np.argmax(counts)] * dm + maxc_correction), 12)
    level = in_range("gft_level", gft_level, 0, 1, closed="right")
    min_events = positive_int("min_events", min_events, minimum=2)
    best, best_r = None, -np.inf
    for kc in bins:
        mc = round(float(kc * dm), 12)
        sel = bins >= kc
        n_c = int(counts[sel].sum())
        if n_c < min_events or sel.sum() < 2:
            break
        b, n, _ = _aki(mags, mc, dm)
        cum_obs = np.cumsum(counts[sel][::-1])[::-1]
        cum_fit = n * 10 ** (-b * (bins[sel] * dm - mc))
        r = 100 - 100 * np.abs(cum_obs - cum_fit).sum() / cum_obs.sum()
        if r >= 100 * level:
            return float(mc)
        if r > best_r:
            best, best_r = float(mc), r
    if best is None:
        raise AeprocError(f"fewer than min_events={min_events} magnitudes: cannot choose M_c")
    return best


def b_value(
    magnitudes: Any,
    *,
    bin_width: float,
    mc: float | Literal["maxc", "gft"] = "maxc",
    estimator: Literal["aki_utsu", "tinti_mulargia"] = "aki_utsu",
    maxc_correction: float = 0.0,
    gft_level: float = 0.9,
) -> BValueFit:
    """Aki–Utsu maximum-likelihood b-value above M_c with Shi & Bolt uncertainty.

    Parameters
    ----------
    magnitudes : array_like
        E.g. :func:`magnitudes_from_dBAE` of a catalog's ``amplitude_dBAE``.
    bin_width : float
        Magnitude resolution ΔM (amplitudes in whole dB: 0.05); magnitudes are rounded to it.
        0 treats them as continuous (no Utsu correction; ``mc`` must then be a number).
    mc : float or {"maxc", "gft"}
        Magnitude of completeness, or the method to estimate it
        (:func:`magnitude_of_completeness`).
    estimator : {"aki_utsu", "tinti_mulargia"}
        Aki's MLE with Utsu's ΔM/2 correction (the AE-literature standard), or the exact MLE
        of binned magnitudes; they agree to 0.2 % for b ΔM ≤ 0.06 (1 dB bins), Aki–Utsu is
        biased low by ~2 % at b ΔM ≈ 0.25.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> m = 2.0 + rng.exponential(1 / np.log(10), 2000)       # b = 1 above M = 2
    >>> fit = b_value(m, bin_width=0.0, mc=2.0)
    >>> abs(fit.b - 1.0) < 3 * fit.b_se_shi_bolt
    True
    """
    mags, dm = _binned(magnitudes, bin_width)
    if isinstance(mc, str):
        choice("mc", mc, ("maxc", "gft"))
        method = mc
        mc_val = magnitude_of_completeness(mags, bin_width=dm, method=mc,
                                           maxc_correction=maxc_correction, gft_level=gft_level)
    else:
        method, mc_val = "fixed", float(mc)
        if dm > 0 and abs(mc_val / dm - round(mc_val / dm)) > 1e-6:
            raise AeprocError(
                f"mc={mc!r} is not on the magnitude grid of bin_width={dm!r} (M_c is the lowest "
                f"complete bin, e.g. {dm * round(mc_val / dm):g})"
            )
    choice("estimator", estimator, ("aki_utsu", "tinti_mulargia"))
    b, n, ss = _aki(mags, mc_val, dm, estimator)
    se_sb = math.log(10) * b * b * math.sqrt(ss / (n * (n - 1)))
    return BValueFit(b, b / math.sqrt(n), se_sb, math.log10(n) + b * mc_val, mc_val, n, dm, method)


# --------------------------------------------------------------------------- activity


def activity_vs_displacement(
    catalog: pd.DataFrame,
    *,
    bin_width_m: float | None = None,
    edges_m: Any = None,
    energy_column: str = "signal_strength_Vs",
    by: str | Sequence[str] | None = "role",
    displacement_rate_m_per_s: float | None = None,
) -> pd.DataFrame:
    """Event counts, rates and (cumulative) energy per displacement bin, per group.

    Displacement comes from the catalog's ``displacement_m``, or from ``onset_s ×
    displacement_rate_m_per_s`` when the rate is given. The same bins serve every group:
    ``edges_m`` explicitly, or ``bin_width_m`` from 0 to the largest displacement.

    Returns a long DataFrame: group keys, ``bin_left_m``, ``bin_right_m``, ``bin_center_m``,
    ``count``, ``rate_per_m`` (count / width), ``energy`` (sum of ``energy_column`` in the
    bin), ``energy_rate_per_m`` and ``cumulative_energy``, ``cumulative_count``.
    """
    keys, groups = _groups(catalog, energy_column, by)
    if displacement_rate_m_per_s is not None:
        rate = positive("displacement_rate_m_per_s", displacement_rate_m_per_s)
        if "onset_s" not in catalog.columns:
            raise AeprocError("catalog lacks onset_s needed with displacement_rate_m_per_s")
        disp_all = catalog["onset_s"].to_numpy(dtype=np.float64) * rate
    elif "displacement_m" in catalog.columns:
        disp_all = catalog["displacement_m"].to_numpy(dtype=np.float64)
    else:
        raise AeprocError("catalog has no displacement_m: pass displacement_rate_m_per_s")
    disp_all = finite_array("displacement_m", disp_all)
    if edges_m is not None:
        edges = finite_array("edges_m", edges_m, ndim=1)
        if edges.size < 2 or np.any(np.diff(edges) <= 0):
            raise AeprocError("edges_m must hold ≥ 2 strictly increasing displacements")
    elif bin_width_m is not None:
        w = positive("bin_width_m", bin_width_m)
        edges = np.arange(0.0, disp_all.max() + w, w)
        edges = edges if edges.size >= 2 else np.array([0.0, w])
    else:
        raise AeprocError("give bin_width_m or edges_m for the displacement bins")
    disp = pd.Series(disp_all, index=catalog.index)
    parts = []
    for key, g in groups:
        d = disp.loc[g.index].to_numpy()
        e = g[energy_column].to_numpy(dtype=np.float64)
        count, _ = np.histogram(d, edges)
        energy, _ = np.histogram(d, edges, weights=e)
        width = np.diff(edges)
        part = pd.DataFrame({
            "bin_left_m": edges[:-1], "bin_right_m": edges[1:],
            "bin_center_m": 0.5 * (edges[:-1] + edges[1:]), "count": count,
            "rate_per_m": count / width, "energy": energy, "energy_rate_per_m": energy / width,
            "cumulative_energy": np.cumsum(energy), "cumulative_count": np.cumsum(count),
        })
        for i, (name, val) in enumerate(zip(keys, key, strict=True)):
            part.insert(i, name, val)
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    out.attrs["energy_column"] = energy_column
    return out
