"""Figures 7, 10 and 11 in memory that does not grow with the hits (issue 13).

Large catalogs are drawn through bounded subsets (:data:`aeproc.reporting.figures.MAX_STEMS`,
:data:`~aeproc.reporting.figures.MAX_CURVE_POINTS`); each subset is checked against the
per-hit drawing it replaces (naive loops over every hit), and small catalogs against the
former per-hit drawing, bit for bit.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import LineCollection
from obspy import Trace, UTCDateTime

from aeproc.analysis.stats import ccdf
from aeproc.reporting import figures as fg

T0 = UTCDateTime(2026, 1, 1)
RATE = 1e-5


def _catalog(rng, n, duration_s):
    onset = np.sort(rng.uniform(0, duration_s, n))
    return pd.DataFrame({"onset_ns": T0.ns + np.round(onset * 1e9).astype(np.int64),
                         "amplitude_V": rng.pareto(1.5, n) * 1e-3 + 1e-4,
                         "signal_strength_Vs": rng.pareto(1.2, n) * 1e-7 + 1e-8})


def _stress(rng, duration_s, fs=1620.0):
    t = np.arange(int(duration_s * fs)) / fs
    tr = Trace(4e4 + 500 * (t % 7.0) / 7.0 + rng.normal(0, 5, t.size),
               header={"sampling_rate": fs, "starttime": T0})
    tr.stats.aeproc = {"unit": "Pa"}
    return tr


# -- Fig. 7: stems ---------------------------------------------------------------------------


def _stem_subset_naive(x, y, lo, hi, n):
    """Per bin of [lo, hi] (ends clipped), the first hit with the bin's largest y: a loop."""
    width = (hi - lo) / n
    best: dict[int, int] = {}
    for i, (xi, yi) in enumerate(zip(x.tolist(), y.tolist(), strict=True)):
        k = min(max(int(np.floor((xi - lo) / width)), 0), n - 1)
        if k not in best or yi > y[best[k]]:
            best[k] = i
    return np.array(sorted(best.values()))


@pytest.mark.parametrize("n", [16, 200])
def test_stem_subset_is_the_largest_hit_of_each_bin(rng, n):
    x = rng.uniform(0, 50, 5000)
    y = np.round(rng.exponential(1.0, x.size), 1)  # rounded: ties inside bins
    got = np.sort(fg.stem_subset(x, y, 0.0, 50.0, n=n))
    np.testing.assert_array_equal(got, _stem_subset_naive(x, y, 0.0, 50.0, n))
    # what the panel shows is unchanged: per bin, the tallest stem drawn = the tallest hit
    k = np.clip(np.floor(x / (50.0 / n)).astype(int), 0, n - 1)
    for b in range(n):
        assert y[got][k[got] == b].max() == y[k == b].max()


def test_stem_subset_keeps_every_hit_of_a_small_panel(rng):
    x = rng.uniform(0, 1, 300)
    np.testing.assert_array_equal(fg.stem_subset(x, x, 0, 1, n=300), np.arange(300))


def _old_stress_line(stress, origin_ns, rate, zoom=None):
    """The former Fig. 7 stress line: x of every sample from Trace.times(), then the envelope."""
    xs = fg._x_of_ns(stress.stats.starttime.ns + np.round(stress.times() * 1e9).astype(np.int64),
                     origin_ns, rate)
    sel = slice(None) if zoom is None else (xs >= zoom[0]) & (xs <= zoom[1])
    x, y = xs[sel], stress.data[sel] / 1e3
    n = fg._MAX_LINE_POINTS
    if y.size <= n:
        return x, y
    k = int(np.ceil(y.size / (n // 2)))
    m = y.size // k * k
    yb = y[:m].reshape(-1, k)
    return (np.repeat(x[:m].reshape(-1, k)[:, 0], 2),
            np.column_stack([yb.min(axis=1), yb.max(axis=1)]).ravel())


def test_fig7_draws_a_bounded_number_of_stems_and_the_same_stress_line(rng):
    dur = 120.0
    stress = _stress(rng, dur)
    cats = {"lf": _catalog(rng, 50, dur), "hf": _catalog(rng, 3 * fg.MAX_STEMS, dur)}
    zoom = (0.3, 0.45)  # mm: x = t * RATE * 1e3, i.e. 30–45 s
    fig = fg.fig_stress_events(stress, cats, displacement_rate_m_per_s=RATE, zoom=zoom)
    ax = np.asarray(fig.axes).reshape(3, 2)
    # the stress lines: the former whole-trace computation's values, bit for bit
    for col, z in ((0, None), (1, zoom)):
        line = ax[0, col].get_lines()[0]
        want_x, want_y = _old_stress_line(stress, int(T0.ns), RATE, z)
        np.testing.assert_array_equal(line.get_xdata(), want_x)
        np.testing.assert_array_equal(line.get_ydata(), want_y)
    # HF, full record: one stem per bin at most; LF (50 hits): every hit
    hf_full = next(c for c in ax[2, 0].collections if isinstance(c, LineCollection))
    lf_full = next(c for c in ax[1, 0].collections if isinstance(c, LineCollection))
    assert 0.5 * fg.MAX_STEMS < len(hf_full.get_segments()) <= fg.MAX_STEMS
    assert len(lf_full.get_segments()) == 50
    # the tallest stem and the panel's scale are those of all the hits
    tops = [seg[:, 1].max() for seg in hf_full.get_segments()]
    assert max(tops) == cats["hf"]["amplitude_V"].max()
    assert ax[2, 0].get_title(loc="left").endswith(f"{3 * fg.MAX_STEMS} hits")


# -- Fig. 10: CCDF points ----------------------------------------------------------------


def _staircase(x, p, at):
    """The "pre" step curve through (x, p) evaluated at ``at``: p of the first x ≥ at."""
    k = np.searchsorted(x, at, side="left")
    return p[np.minimum(k, x.size - 1)]


@pytest.mark.parametrize("n_values", [5000, 200_000])
def test_ccdf_subset_stays_within_the_stated_ratio_of_the_full_curve(rng, n_values):
    v, p = ccdf(rng.pareto(1.3, n_values) + 1.0)
    n = fg.MAX_CURVE_POINTS
    keep = fg.ccdf_subset(p)
    assert keep.size <= n + 1
    assert keep[0] == 0
    np.testing.assert_array_equal(keep[-(n // 4):], np.arange(v.size - n // 4, v.size))
    # at every distinct value (where the full staircase changes), the drawn staircase is
    # within the ratio of two levels (the bound the docstring states) of the true P(X ≥ x)
    bound = (v.size / (n // 4)) ** (1 / (n - n // 4 - 1))
    drawn = _staircase(v[keep], p[keep], v)
    ratio = p / drawn
    assert ratio.min() >= 1.0 - 1e-12  # drawn never above the truth ("pre": next kept point)
    assert ratio.max() <= bound * (1 + 1e-12)


def test_fig10_draws_every_point_of_a_small_ccdf_and_few_of_a_large_one(rng):
    small = pd.DataFrame({"signal_strength_Vs": rng.pareto(1.5, 800) + 1.0})
    large = pd.DataFrame({"signal_strength_Vs": rng.pareto(1.5, 60_000) + 1.0})
    fig = fg.fig_energy_distributions({"lf": small, "hf": large})
    lf, hf = fig.axes[0].get_lines()[:2]
    v, p = ccdf(small["signal_strength_Vs"].to_numpy())
    np.testing.assert_array_equal(lf.get_xdata(), v)  # the former per-value curve
    np.testing.assert_array_equal(lf.get_ydata(), p)
    assert len(hf.get_xdata()) <= fg.MAX_CURVE_POINTS + 1
    assert hf.get_label().startswith("HF AE (60000 hits)")


# -- Fig. 11: cumulative energy ----------------------------------------------------------


def test_cumulative_energy_at_the_bin_edges_is_the_energy_before_them(rng):
    x = rng.uniform(0, 10, 20_000)
    e = rng.pareto(1.2, x.size)
    n = 64
    cx, cum = fg.cumulative_energy(x, e, 10.0, n=n)
    assert cx.size == cum.size == n + 1
    assert cx[0] == 0.0
    assert cx[-1] == 10.0
    # naive reference: the sum of the energies of the hits left of each inner edge (the
    # last edge takes all); np.histogram sums in another order: rel. 1e-12 is round-off
    naive = np.array([e[x < c].sum() for c in cx[:-1]] + [e.sum()])
    np.testing.assert_allclose(cum, naive, rtol=1e-12, atol=0)


def test_cumulative_energy_of_few_hits_is_the_per_hit_curve(rng):
    x = rng.uniform(0, 10, 500)
    e = rng.pareto(1.2, x.size)
    cx, cum = fg.cumulative_energy(x, e, 10.0)
    o = np.argsort(x)
    np.testing.assert_array_equal(cx, np.r_[0.0, x[o]])  # the former curve, bit for bit
    np.testing.assert_array_equal(cum, np.r_[0.0, np.cumsum(e[o])])


def test_fig11_draws_a_bounded_curve_for_a_large_class(rng):
    cats = {"lf": _catalog(rng, 40, 600.0), "hf": _catalog(rng, 50_000, 600.0)}
    fig = fg.fig_energy_release(cats, displacement_rate_m_per_s=RATE, origin_ns=int(T0.ns),
                                end_ns=int(T0.ns) + 600 * 10**9)
    lf, hf = fig.axes[1].get_lines()[:2]
    assert len(lf.get_xdata()) == 41
    assert len(hf.get_xdata()) == fg.MAX_CURVE_POINTS + 1
    assert hf.get_ydata()[0] == 0.0
    assert hf.get_ydata()[-1] == pytest.approx(1.0, rel=1e-12)
