"""Speed and accuracy of aeproc.analysis.stats fidelity knobs.

Tables:

1. ``fit_power_law(xmin_candidates=...)``: time and the difference in α and x_min from the
   exact scan over every distinct value (``None``, the compiled branch and bound), measured
   in the same run, with the old exact scan (``_alpha_ks`` over every candidate, the NumPy
   reference) and the ``powerlaw`` package's ``Fit`` as baselines.
2. the bootstrap p-value (``n_boot`` refits) with each scan.
3. ``b_value(estimator=...)``: mean bias of the Aki–Utsu and exact binned (Tinti–Mulargia)
   estimators against the true b, by magnitude bin width, over many synthetic catalogs.

Usage::

    .venv/bin/python benchmarks/bench_stats.py [--quick]
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aeproc.analysis.stats import _alpha_ks, b_value, fit_power_law
from benchmarks._common import timed as _timed


def _old_exact(x: np.ndarray) -> tuple[float, float]:
    """(α, x_min) of the exact scan before the compiled branch and bound: ``_alpha_ks`` (the
    reference, O(n²)) over every candidate, first minimum."""
    xs = np.sort(x)
    first = np.flatnonzero(np.r_[True, xs[1:] > xs[:-1]])
    cand = first[xs.size - first >= 50]
    a, D = _alpha_ks(xs, cand)
    k = int(np.argmin(D))
    return float(a[k]), float(xs[cand[k]])


def _sample(rng, n: int) -> np.ndarray:
    return np.r_[(1 - rng.random(n // 2)) ** (-1 / 1.5), rng.uniform(0.05, 1.0, n // 2)]


def table_xmin(quick: bool, rng) -> str:
    import powerlaw

    fit_power_law(_sample(rng, 200))  # compile (or load) the kernel outside the timings
    load0 = _load()
    rows = ["| n | scan | time s | speed-up over the old exact | |Δα| | Δx_min rank |",
            "|---:|---|---:|---:|---:|---:|"]
    sizes = (1000, 4000, 16000) if quick else (1000, 4000, 16000, 100_000, 1_000_000)
    old_limit = 16000 if quick else 100_000  # the old exact scan beyond: hours (n²)
    t_old16 = None
    for n in sizes:
        x = _sample(rng, n)
        xs = np.sort(x)
        t_ex, ex = _timed(lambda x=x: fit_power_law(x))
        rank = int(np.searchsorted(xs, ex.xmin))
        if n <= old_limit:
            t_old, (a_old, x_old) = _timed(lambda x=x: _old_exact(x), repeat=1)
            t_old16 = (t_old, n)
            _OLD_S[n] = t_old
            rows.append(f"| {n} | old exact (NumPy, every tail in full) | {t_old:.3f} | 1 | "
                        f"{abs(a_old - ex.alpha):.1e} | "
                        f"{int(np.searchsorted(xs, x_old)) - rank} |")
            ref = f"{t_old / t_ex:.0f}"
        else:
            t_est = t_old16[0] * (n / t_old16[1]) ** 2
            rows.append(f"| {n} | old exact | not run (~{t_est:.0f} s from n²) | | | |")
            ref = f"~{t_est / t_ex:.0f}"
        rows.append(f"| {n} | **exact (default, branch and bound)** | {t_ex:.4f} | {ref} | 0 | 0 |")
        for k in (400, 100):
            t, f = _timed(lambda x=x, k=k: fit_power_law(x, xmin_candidates=k))
            dr = int(np.searchsorted(xs, f.xmin)) - rank
            rows.append(f"| {n} | xmin_candidates={k} | {t:.4f} | | "
                        f"{abs(f.alpha - ex.alpha):.1e} | {dr} |")
        if n <= 4000:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t_pl, pf = _timed(lambda x=x: powerlaw.Fit(x, verbose=0), repeat=1)
            rows.append(f"| {n} | powerlaw.Fit | {t_pl:.3f} | | "
                        f"{abs(pf.power_law.alpha - ex.alpha):.1e} | "
                        f"{int(np.searchsorted(xs, pf.xmin)) - rank} |")
    return ("Half power law (α = 2.5 above 1), half uniform body, min_tail = 50. Δ: against "
            "the exact scan. The old exact scan and the new one give the same bits (tested: "
            "tests/aeproc/analysis/test_stats_kernels.py); the new one re-evaluates its few "
            "finalists with the old code, so |Δα| = 0 and Δx_min = 0 are exact equalities. "
            f"Times: the best of 3 (the old exact: 1). Load average (1/5/15 min) at the start: "
            f"{load0}, at the end: {_load()}.\n\n" + "\n".join(rows))


#: time of one old exact fit by n (``table_xmin``), to estimate the old bootstrap's
_OLD_S: dict[int, float] = {}


def table_bootstrap(quick: bool, rng) -> str:
    n, n_boot = (16000, 50) if quick else (100_000, 200)
    x = _sample(rng, n)
    rows = ["| n | n_boot | scan | time s | p |", "|---:|---:|---|---:|---:|"]
    load0 = _load()
    if n in _OLD_S:
        rows.append(f"| {n} | {n_boot} | old exact | not run (~{(1 + n_boot) * _OLD_S[n]:.0f} s: "
                    f"{1 + n_boot} fits of {_OLD_S[n]:.1f} s) | the exact row's |")
    for k in (None, 400, 100):
        t, f = _timed(lambda k=k: fit_power_law(x, xmin_candidates=k, n_boot=n_boot,
                                                rng=np.random.default_rng(1)), repeat=1)
        name = "exact (default)" if k is None else f"xmin_candidates={k}"
        rows.append(f"| {n} | {n_boot} | {name} | {t:.2f} | {f.p_value:.3f} |")
    return (f"fit_power_law(n_boot={n_boot}): the data's fit and {n_boot} refits, the same "
            f"Generator seed for each row. Load average at the start: {load0}, at the end: "
            f"{_load()}.\n\n"
            + "\n".join(rows))


def _load() -> str:
    return " / ".join(f"{v:.1f}" for v in os.getloadavg())


def table_bvalue(quick: bool) -> str:
    b, n, n_cat = 1.2, 500, (100 if quick else 400)
    rows = ["| ΔM (dB bin) | b·ΔM | Aki–Utsu bias | exact binned bias | SE of the mean |",
            "|---:|---:|---:|---:|---:|"]
    for dm in (0.05, 0.1, 0.2, 0.3):
        est = {"aki_utsu": [], "tinti_mulargia": []}
        for s in range(n_cat):
            r = np.random.default_rng(s)
            mc = dm * round(2.0 / dm)  # M_c on the bin grid
            m = np.round((mc - dm / 2 + r.exponential(1 / (b * np.log(10)), n)) / dm) * dm
            for k in est:
                est[k].append(b_value(m, bin_width=dm, mc=mc, estimator=k).b)
        bias = {k: 100 * (np.mean(v) / b - 1) for k, v in est.items()}
        se = 100 * np.std(est["tinti_mulargia"]) / np.sqrt(n_cat) / b
        rows.append(f"| {dm} ({20 * dm:.0f} dB) | {b * dm:.2f} | {bias['aki_utsu']:+.2f} % | "
                    f"{bias['tinti_mulargia']:+.2f} % | {se:.2f} % |")
    return (f"b = {b}, {n} magnitudes above M_c per catalog, {n_cat} catalogs.\n\n"
            + "\n".join(rows))


def main(quick: bool = False) -> str:
    """Run the statistics benchmarks and return the markdown section."""
    rng = np.random.default_rng(3)
    text = "\n\n".join([
        "## stats",
        "### fit_power_law: x_min scan",
        table_xmin(quick, rng),
        "### fit_power_law: bootstrap p-value",
        table_bootstrap(quick, rng),
        "### b_value: estimator against bin width",
        table_bvalue(quick),
        "Recommendation: the exact x_min scan (default) at every size: it is the full scan, "
        "bit for bit, and within ~3x of xmin_candidates' time, which can miss the minimum "
        "by thousands of ranks; xmin_candidates is only for settings written before. "
        "Use the exact "
        "binned b estimator when b·ΔM > 0.1 (bins coarser than ~2 dB at b ≈ 1).",
    ])
    print(text)
    return text


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
