"""Gaps found by mutation testing of ``models/shear_zone/fbm.py`` and ``_fbm_core.py``
(docs/mutation.md): every result against a naive, independent reference written here.

The literal procedure (``simulate_literal``) shares ``_fbm_core`` (parameters, ``⌈qN⌉``,
the event table, the thresholds, the result) with the event-driven simulation, so a change
there moves both alike; these tests compare with references that share nothing.
"""

from __future__ import annotations

import itertools
import math
import re
from fractions import Fraction

import numpy as np
import pytest

from models.shear_zone import _fbm_core, _fbm_kernels, fbm

# --------------------------------------------------------------------------- naive reference


def _naive_side(N):
    """Smallest s with s² ≥ N, by counting."""
    s = 0
    while s * s < N:
        s += 1
    return s


def _naive(table, *, E, eps_max, rule, q=0.1, f=0.9):
    """The paper's steps 1–4 one break at a time: the next break is the smallest restart +
    threshold (lowest fiber first at equal strain), classified against the current
    thresholds, then the fiber restarts with its next draw."""
    N = table.shape[0]
    n_top = max(1, math.ceil(Fraction(str(q)) * N))  # ⌈qN⌉ in exact rational arithmetic
    k = np.zeros(N, dtype=int)
    reset = np.zeros(N)
    thr = table[:, 0].copy()
    rows = []
    while True:
        nxt = reset + thr
        i = int(np.argmin(nxt))  # the first minimum: the lowest fiber at equal strain
        if nxt[i] > eps_max:
            break
        t = thr[i]
        # quantile: fewer than ⌈qN⌉ current thresholds exceed t; range: t > f · t_max
        quantile = int(np.sum(thr > t)) < n_top
        strong = quantile if rule == "quantile" else bool(t > f * thr.max())
        side = _naive_side(N)
        rows.append((nxt[i], i, i % side, i // side, t, 0.5 * E * t**2, strong))
        reset[i] = nxt[i]
        k[i] += 1
        thr[i] = table[i, k[i]]
    ev = np.array(rows, dtype=fbm.EVENT_DTYPE)
    return ev, reset, thr


def _discrete(rng, N, n):
    # thresholds from {0.25, 0.5, 0.75}: sums are exact in binary, so strains tie exactly
    return rng.integers(1, 4, size=(N, n)) / 4.0


def _assert_events_equal(got, ref):
    assert got.dtype == fbm.EVENT_DTYPE
    assert got.size == ref.size
    for name in ("strain", "fiber", "ix", "iy", "threshold", "strong"):
        np.testing.assert_array_equal(got[name], ref[name], err_msg=name)
    # E t²/2: (0.5 E) t t against 0.5 E t**2, one rounding apart at most
    np.testing.assert_allclose(got["energy"], ref["energy"], rtol=4e-16, atol=0)


def _trapezoid_work(ev, N, E, eps_max):
    """∫₀^ε_max τ dε of τ = E (N ε − Σ_{breaks ≤ ε} t), piece by piece: τ rises with slope
    E N between breaks and drops by E t at each."""
    work, a, tau = 0.0, 0.0, 0.0
    for s, t in zip(np.append(ev["strain"], eps_max), np.append(ev["threshold"], 0.0),
                    strict=True):
        work += (2 * tau + E * N * (s - a)) / 2 * (s - a)
        tau += E * N * (s - a) - E * t
        a = s
    return work


CASES = [  # N, q, f, chunk_events
    (1, 0.1, 0.9, None),
    (3, 0.3, 0.5, 1),
    (9, 1.0, 0.7, 2),  # a square: side 3; q = 1: every break strong
    (10, 0.3, 0.9, None),  # 0.3 · 10 = 3.0000000000000004 in floats: ⌈qN⌉ = 3
    (10, 0.05, 0.6, 3),  # qN = 0.5: ⌈qN⌉ = 1
    (37, 0.2, 0.8, 1),
]


@pytest.mark.parametrize("rule", ["quantile", "range"])
@pytest.mark.parametrize(("N", "q", "f", "chunk"), CASES)
def test_simulate_equals_the_naive_procedure(rule, N, q, f, chunk, rng):
    # Exact: the same comparisons on the same thresholds (discrete, so strains are exact
    # sums and tie often); only the energy may differ by one rounding (above).
    E, eps_max = 2.5, 3.0
    table = _discrete(rng, N, 40)
    cls = fbm.Classification(rule, strong_fraction=q, range_factor=f)
    ref, reset, thr = _naive(table, E=E, eps_max=eps_max, rule=rule, q=q, f=f)
    assert ref.size > 0
    res = fbm.simulate(N, m=2.0, lam=1.0, eps_max=eps_max, E=E, thresholds=table,
                       classification=cls, chunk_events=chunk)
    _assert_events_equal(res.events, ref)
    np.testing.assert_array_equal(res.reset_strain, reset)
    np.testing.assert_array_equal(res.threshold, thr)
    np.testing.assert_array_equal(res.carried_strain, eps_max - reset)
    assert (res.N, res.m, res.lam, res.E, res.eps_max) == (N, 2.0, 1.0, E, eps_max)
    assert (res.rule, res.strong_fraction, res.range_factor) == (rule, q, f)
    assert res.classification == cls
    assert res.side == _naive_side(N)
    assert res.n_events == ref.size
    assert res.n_strong == int(np.count_nonzero(ref["strong"]))
    if rule == "quantile" and q == 1.0:
        assert res.n_strong == res.n_events
    # sums of ≤ 10³ terms of exact quarters·2.5: rtol 1e-12 allows any summation order
    assert res.released_energy == pytest.approx(float(np.sum(ref["energy"])), rel=1e-12)
    assert res.work == pytest.approx(_trapezoid_work(ref, N, E, eps_max), rel=1e-12)
    stored = float(np.sum(0.5 * E * (eps_max - reset) ** 2))
    assert res.stored_energy == pytest.approx(stored, rel=1e-12)
    # energy balance: work = released + stored (conservation, independent of the above)
    assert res.work == pytest.approx(res.released_energy + res.stored_energy, rel=1e-12)
    chunks = list(fbm.iter_events(N, m=2.0, lam=1.0, eps_max=eps_max, E=E, thresholds=table,
                                  classification=cls, chunk_events=chunk))
    _assert_events_equal(np.concatenate(chunks), ref)


@pytest.mark.parametrize("rule", ["quantile", "range"])
def test_continuous_thresholds_and_a_callable_equal_the_naive_procedure(rule, rng):
    # Weibull thresholds (no ties): the table and a callable of it give the naive events.
    N, E, eps_max = 50, 0.7, 4.0
    table = rng.weibull(2.0, size=(N, 60))
    calls = []

    def draw(fiber, k):
        calls.append(k.size)
        return table[fiber, k]

    ref, reset, thr = _naive(table, E=E, eps_max=eps_max, rule=rule)
    for th in (table, draw):
        res = fbm.simulate(N, m=2.0, lam=1.0, eps_max=eps_max, E=E, thresholds=th,
                           classification=fbm.Classification(rule), chunk_events=5)
        _assert_events_equal(res.events, ref)
        np.testing.assert_array_equal(res.reset_strain, reset)
        np.testing.assert_array_equal(res.threshold, thr)
    # the callable's table starts at 4 columns and doubles: N · 4, N · 4, N · 8, ... values
    assert calls[:2] == [4 * N, 4 * N]


def test_a_single_fiber_breaks_at_the_sums_of_its_thresholds():
    # Closed form: fiber 0's k-th break is at t_0 + … + t_{k−1}; it is always strong (it
    # is the only fiber, ⌈qN⌉ = 1); energy E t²/2.
    t = np.array([[0.5, 0.25, 1.0, 0.75, 0.5, 2.0]])
    res = fbm.simulate(1, m=1.0, lam=1.0, eps_max=2.5, E=4.0, thresholds=t)
    ev = res.events
    np.testing.assert_array_equal(ev["strain"], [0.5, 0.75, 1.75, 2.5])
    np.testing.assert_array_equal(ev["threshold"], [0.5, 0.25, 1.0, 0.75])
    np.testing.assert_array_equal(ev["energy"], 2.0 * ev["threshold"] ** 2)
    assert ev["strong"].all()
    np.testing.assert_array_equal(res.reset_strain, [2.5])  # the break at ε_max is kept
    np.testing.assert_array_equal(res.threshold, [0.5])


# --------------------------------------------------------------------------- reductions


def _naive_stress(ev, grid, N, E):
    return np.array([E * (N * g - ev["threshold"][ev["strain"] <= g].sum()) for g in grid])


def _naive_bins(ev, edges, sel):
    out = np.zeros(edges.size - 1)
    for i in range(edges.size - 1):
        hi = ev["strain"] <= edges[i + 1] if i == edges.size - 2 else ev["strain"] < edges[i + 1]
        out[i] = ev["energy"][(ev["strain"] >= edges[i]) & hi & sel].sum()
    return out


@pytest.mark.parametrize("rule", ["quantile", "range"])
def test_stress_and_energy_bins_equal_naive_sums_kept_and_streamed(rule, rng):
    # The grid is unsorted, holds event strains exactly (right-continuous: the drop has
    # happened there), 0, ε_max and repeated points; the edges fall on event strains, leave
    # empty bins, and the last edge (ε_max) holds breaks (last bin closed). rtol 1e-12:
    # the sums are the same terms in another order.
    N, E, eps_max = 20, 1.5, 3.0
    table = _discrete(rng, N, 40)
    cls = fbm.Classification(rule, strong_fraction=0.25)
    ref, _, _ = _naive(table, E=E, eps_max=eps_max, rule=rule, q=0.25)
    assert np.any(ref["strain"] == eps_max)
    grid = np.array([1.5, 0.0, 0.25, 3.0, 0.75, 0.75, 2.125, 0.5, 1.0, 2.75, 0.1])
    edges = np.array([0.0, 0.25, 0.3, 0.4, 1.0, 1.75, 2.0, 3.0])
    kw = {"m": 2.0, "lam": 1.0, "eps_max": eps_max, "E": E, "thresholds": table,
          "classification": cls, "chunk_events": 4}
    kept = fbm.simulate(N, **kw)
    lean = fbm.simulate(N, outputs=fbm.Outputs(keep_events=False, strain_grid=grid,
                                               energy_edges=edges), **kw)
    both = fbm.simulate(N, outputs=fbm.Outputs(strain_grid=grid, energy_edges=edges), **kw)
    assert lean.events is None
    assert lean.n_events == ref.size
    assert lean.n_strong == int(np.count_nonzero(ref["strong"]))
    _assert_events_equal(both.events, ref)
    stress = _naive_stress(ref, grid, N, E)
    strong = ref["strong"]
    bins = {"all": _naive_bins(ref, edges, np.ones(ref.size, bool)),
            "strong": _naive_bins(ref, edges, strong), "weak": _naive_bins(ref, edges, ~strong)}
    assert bins["strong"].sum() > 0
    assert bins["weak"].sum() > 0
    for res in (kept, lean, both):
        np.testing.assert_allclose(res.stress(grid), stress, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.stress_per_fiber(grid), stress / N, rtol=1e-12,
                                   atol=1e-12)
        assert res.released_energy == pytest.approx(float(ref["energy"].sum()), rel=1e-12)
        assert res.work == pytest.approx(_trapezoid_work(ref, N, E, eps_max), rel=1e-12)
        for fc, b in bins.items():
            np.testing.assert_allclose(res.energy_per_bin(edges, fiber_class=fc), b,
                                       rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(res.energy_release_rate(edges, fiber_class=fc),
                                       b / np.diff(edges), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(
                res.energy_release_rate_per_fiber(edges, fiber_class=fc),
                b / np.diff(edges) / N, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.energy_per_bin(edges), bins["all"], rtol=1e-12,
                                   atol=1e-12)  # the default class is "all"
    np.testing.assert_array_equal(lean.strain_grid, grid)
    np.testing.assert_array_equal(lean.energy_edges, edges)
    assert lean.stress_on_grid.shape == grid.shape
    assert lean.energy_on_bins.shape == (2, edges.size - 1)
    # the streamed arrays are copies: changing what was returned leaves the result alone
    lean.stress(grid)[:] = -1.0
    lean.energy_per_bin(edges)[:] = -1.0
    lean.energy_per_bin(edges, fiber_class="strong")[:] = -1.0
    np.testing.assert_allclose(lean.stress(grid), stress, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lean.energy_per_bin(edges), bins["all"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lean.energy_per_bin(edges, fiber_class="strong"),
                               bins["strong"], rtol=1e-12, atol=1e-12)


def test_empty_run_has_zero_reductions():
    # No fiber reaches its threshold: no events, τ = E N ε, work = E N ε²/2 = stored.
    table = np.full((4, 2), 10.0)
    grid, edges = np.array([0.5, 1.0]), np.array([0.0, 0.5, 1.0])
    for out in (fbm.Outputs(strain_grid=grid, energy_edges=edges),
                fbm.Outputs(keep_events=False, strain_grid=grid, energy_edges=edges)):
        res = fbm.simulate(4, m=2.0, lam=1.0, eps_max=1.0, E=3.0, thresholds=table,
                           outputs=out)
        assert res.n_events == 0
        assert res.n_strong == 0
        assert res.released_energy == 0.0
        if out.keep_events:
            assert res.events.dtype == fbm.EVENT_DTYPE
            assert res.events.size == 0
        np.testing.assert_array_equal(res.stress(grid), 3.0 * 4 * grid)  # exact products
        np.testing.assert_array_equal(res.energy_per_bin(edges), [0.0, 0.0])
        assert res.work == pytest.approx(0.5 * 3.0 * 4 * 1.0**2, rel=1e-15)
        assert res.stored_energy == pytest.approx(res.work, rel=1e-15)


def test_segment_sums_and_bins_against_loops(rng):
    x = rng.normal(size=30)
    pos = np.array([0, 0, 3, 3, 3, 10, 29, 30])
    want = [x[a:b].sum() for a, b in itertools.pairwise(pos)]
    np.testing.assert_allclose(_fbm_core._segment_sums(x, pos), want, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(_fbm_core._segment_sums(x, np.array([0, 0, 0])), [0.0, 0.0])
    s = np.array([0.0, 1.0, 1.0, 2.0, 3.0, 3.0])
    e = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(_fbm_core._bin_edges(s, e), [1, 3, 6])


# --------------------------------------------------------------------------- small pieces


def test_lattice_side_is_the_smallest_square_side():
    for N in [*range(1, 300), 10**12, 10**12 + 1, (2**31 - 1) ** 2, (2**31 - 1) ** 2 - 1]:
        s = fbm.lattice_side(N)
        assert s * s >= N, N  # exact integers: no tolerance
        assert (s - 1) ** 2 < N, N


def test_aligned_rows_start_on_a_cache_line():
    for rows in (1, 3, 17, 1000):
        a = fbm._aligned((rows, 4))
        assert a.shape == (rows, 4)
        assert a.dtype == np.float64
        assert a.ctypes.data % 64 == 0
        assert a.flags.c_contiguous
    assert fbm._aligned((5, 4), align=128).ctypes.data % 128 == 0


def test_n_top_is_the_ceiling_of_q_n():
    for N in range(1, 60):
        for q in (0.01, 0.1, 0.3, 0.7, 1.0):
            p = fbm._params(N, 2.0, 1.0, 1.0, 1.0, fbm.Classification(strong_fraction=q))
            assert p.n_top == max(1, math.ceil(Fraction(str(q)) * N)), (N, q)
            assert p.side == _naive_side(N)


def test_default_chunk_events_and_classification():
    # the result does not depend on chunk_events: the default equals a tiny and a huge one
    kw = {"m": 2.0, "lam": 1.0, "eps_max": 2.0}
    a = fbm.simulate(300, rng=3, **kw).events
    for c in (1, 10**9):
        np.testing.assert_array_equal(fbm.simulate(300, rng=3, chunk_events=c, **kw).events, a)
    res = fbm.simulate(30, rng=3, **kw)
    assert res.classification == fbm.Classification("quantile", 0.1, 0.9)
    assert fbm.Classification() == fbm.Classification("quantile", 0.1, 0.9)
    out = fbm.Outputs()
    assert out.keep_events is True
    assert out.strain_grid is None
    assert out.energy_edges is None
    assert fbm.Outputs(keep_events=np.bool_(False)).keep_events is False
    # boundaries the classification accepts
    assert fbm.Classification(strong_fraction=1.0).strong_fraction == 1.0
    assert fbm.Classification("range", range_factor=1e-9).range_factor == 1e-9


# --------------------------------------------------------------------------- messages


def _raises(msg, func, *a, **kw):
    with pytest.raises(ValueError, match="^" + re.escape(msg) + "$"):
        func(*a, **kw)


def test_messages_name_the_option_and_the_value():
    kw = {"m": 2.0, "lam": 1.0, "eps_max": 1.0}
    _raises("keep_events must be True or False, got 1", fbm.Outputs, keep_events=1)
    _raises("thresholds must have N = 3 rows (one per fiber), got shape (2, 4)",
            fbm.simulate, 3, thresholds=np.ones((2, 4)), **kw)
    bad = np.ones((3, 4))
    bad[1, 2] = -1.0
    _raises("thresholds must be finite and > 0, got -1.0 for fiber 1, draw 2",
            fbm.simulate, 3, thresholds=bad, **kw)
    bad[1, 2], bad[2, 0] = 1.0, np.inf
    _raises("thresholds holds a non-finite value at flat index 8: inf", fbm.simulate, 3,
            thresholds=bad, **kw)
    _raises("thresholds callable returned shape (1,), expected (12,)",
            fbm.simulate, 3, thresholds=lambda f, k: np.ones(1), **kw)
    _raises("thresholds must be finite and > 0, got 0.0 for fiber 2, draw 1",
            fbm.simulate, 3, thresholds=lambda f, k: np.where((f == 2) & (k == 1), 0.0, 5.0),
            **kw)
    short = np.array([[10.0, 10.0], [0.1, 0.1]])
    for func in (fbm.simulate, fbm.simulate_literal):
        _raises("thresholds has 2 draws per fiber but fiber 1 needs draw 2; pass more columns "
                "or a smaller eps_max", func, 2, thresholds=short, **kw)
    _raises("chunk_events must be an integer ≥ 1, got 0", fbm.simulate, 3, rng=0,
            chunk_events=0, **kw)
    _raises("outputs must be of type Outputs, got 1", fbm.simulate, 3, rng=0, outputs=1, **kw)
    _raises("edges must be ≥ 2 strictly increasing values, got array([1., 1.])",
            fbm.Outputs, energy_edges=[1.0, 1.0])
    _raises("edges must be 1-D, got shape (1, 2)", fbm.Outputs, energy_edges=[[1.0, 2.0]])
    _raises("strain_grid must be 1-D, got shape (1, 2)", fbm.Outputs, strain_grid=[[1.0, 2.0]])
    lean = fbm.simulate(3, rng=0, outputs=fbm.Outputs(keep_events=False, strain_grid=[0.5],
                                                      energy_edges=[0.0, 1.0]), **kw)
    for what, call in (("stress()", lambda: lean.stress([0.25])),
                       ("energy_per_bin()", lambda: lean.energy_per_bin([0.0, 0.5]))):
        _raises(f"{what} needs the event table: run simulate() with Outputs(keep_events=True), "
                "or request the grid during the run (Outputs(strain_grid=..., "
                "energy_edges=...))", call)
    _raises("energy_per_bin() needs the event table: run simulate() with "
            "Outputs(keep_events=True), or request the grid during the run "
            "(Outputs(strain_grid=..., energy_edges=...))", lean.energy_release_rate, [0.0, 0.5])
    _raises("Unknown fiber_class 'big', must be one of: all, strong, weak",
            lean.energy_per_bin, [0.0, 1.0], fiber_class="big")
    _raises("Unknown rule 'top', must be one of: quantile, range", fbm.Classification, "top")
    _raises("strong_fraction must lie in (0.0, 1.0], got 1.5", fbm.Classification,
            strong_fraction=1.5)
    _raises("range_factor must lie in (0.0, 1.0), got 0.0", fbm.Classification,
            range_factor=0.0)
    _raises("classification must be of type Classification, got 'range'", fbm.simulate, 3,
            rng=0, classification="range", **kw)
    for name in ("N", "m", "lam", "eps_max", "E"):
        args = {"N": 3, "m": 2.0, "lam": 1.0, "eps_max": 1.0, "E": 1.0, name: -1}
        n = args.pop("N")
        with pytest.raises(ValueError, match=f"^{name} must be "):
            fbm.simulate(n, rng=0, **args)


def test_outputs_store_the_validated_arrays():
    # lists become float64 arrays (the run's reductions use them as arrays)
    out = fbm.Outputs(keep_events=np.bool_(True), strain_grid=[0, 1], energy_edges=[0, 2])
    assert out.keep_events is True
    for a, want in ((out.strain_grid, [0.0, 1.0]), (out.energy_edges, [0.0, 2.0])):
        assert isinstance(a, np.ndarray)
        assert a.dtype == np.float64
        np.testing.assert_array_equal(a, want)
    res = fbm.simulate(3, m=2.0, lam=1.0, eps_max=1.0, rng=0)
    _raises("strain_grid must be 1-D, got shape (1, 1)", res.stress, [[0.5]])


def test_a_table_with_just_the_columns_needed():
    # One column and no break: the table is enough (the first draws are column 0). With no
    # column, fiber 0 needs its draw 0 at once.
    res = fbm.simulate(3, m=2.0, lam=1.0, eps_max=1.0, thresholds=np.full((3, 1), 10.0))
    assert res.n_events == 0
    np.testing.assert_array_equal(res.threshold, [10.0, 10.0, 10.0])
    _raises("thresholds has 0 draws per fiber but fiber 0 needs draw 0; pass more columns or "
            "a smaller eps_max", fbm.simulate, 3, m=2.0, lam=1.0, eps_max=1.0,
            thresholds=np.ones((3, 0)))
    # exactly the columns the run uses: 4 breaks of fiber 0, then its 5th threshold
    t = np.array([[0.5, 0.25, 1.0, 0.75, 0.5]])
    res = fbm.simulate(1, m=2.0, lam=1.0, eps_max=2.5, thresholds=t)
    assert res.n_events == 4
    np.testing.assert_array_equal(res.threshold, [0.5])


def test_reductions_not_asked_for_are_none():
    # only what Outputs asks for is kept: no grid, no bins unless requested
    res = fbm.simulate(5, m=2.0, lam=1.0, eps_max=2.0, rng=0)
    assert res.strain_grid is None
    assert res.stress_on_grid is None
    assert res.energy_edges is None
    assert res.energy_on_bins is None
    res = fbm.simulate(5, m=2.0, lam=1.0, eps_max=2.0, rng=0,
                       outputs=fbm.Outputs(strain_grid=[1.0]))
    assert res.energy_edges is None
    assert res.energy_on_bins is None
    res = fbm.simulate(5, m=2.0, lam=1.0, eps_max=2.0, rng=0,
                       outputs=fbm.Outputs(energy_edges=[0.0, 1.0]))
    assert res.strain_grid is None
    assert res.stress_on_grid is None


def test_classification_stores_the_validated_values():
    # an int or numpy number becomes a Python float (in_range's result is what is kept)
    c = fbm.Classification("range", strong_fraction=1, range_factor=np.float32(0.5))
    assert type(c.strong_fraction) is float
    assert type(c.range_factor) is float
    assert (c.rule, c.strong_fraction, c.range_factor) == ("range", 1.0, 0.5)


def test_range_rule_at_exactly_f_times_t_max():
    # Hand-worked: thresholds 0.25 and 0.5, f = 0.5. Fiber 0 breaks at 0.25 with t = 0.25 =
    # f · t_max exactly: not strong (t > f · t_max is strict). Its next threshold 0.5 breaks
    # at 0.75, after fiber 1's break at 0.5 with t = 0.5 = t_max: strong.
    t = np.array([[0.25, 0.5, 0.5], [0.5, 0.5, 0.5]])
    res = fbm.simulate(2, m=2.0, lam=1.0, eps_max=0.6, thresholds=t,
                       classification=fbm.Classification("range", range_factor=0.5))
    np.testing.assert_array_equal(res.events["strain"], [0.25, 0.5])
    np.testing.assert_array_equal(res.events["fiber"], [0, 1])
    np.testing.assert_array_equal(res.events["strong"], [False, True])


@pytest.mark.parametrize("rule", ["quantile", "range"])
@pytest.mark.parametrize(("N", "q", "f", "chunk"), CASES[1:4])
def test_literal_equals_the_naive_procedure(rule, N, q, f, chunk, rng):
    # The slow reference shares _fbm_core's result builder: check it against the naive one
    # too (same tolerances as above).
    E, eps_max = 2.5, 3.0
    table = _discrete(rng, N, 40)
    ref, reset, thr = _naive(table, E=E, eps_max=eps_max, rule=rule, q=q, f=f)
    res = fbm.simulate_literal(N, m=2.0, lam=1.5, eps_max=eps_max, E=E, thresholds=table,
                               classification=fbm.Classification(rule, q, f))
    _assert_events_equal(res.events, ref)
    np.testing.assert_array_equal(res.reset_strain, reset)
    np.testing.assert_array_equal(res.threshold, thr)
    assert (res.N, res.m, res.lam, res.E, res.eps_max) == (N, 2.0, 1.5, E, eps_max)
    assert (res.rule, res.strong_fraction, res.range_factor, res.side) == (
        rule, q, f, _naive_side(N))
    assert res.n_events == ref.size
    assert res.n_strong == int(np.count_nonzero(ref["strong"]))
    assert res.released_energy == pytest.approx(float(np.sum(ref["energy"])), rel=1e-12)
    assert res.work == pytest.approx(_trapezoid_work(ref, N, E, eps_max), rel=1e-12)


def test_the_hash_key_is_the_first_draw_of_rng():
    # Module docstring: fiber_key[i] = mix(key + (i + 1)·golden), key = the rng's first
    # integers(0, 2**63) draw (int64); exact integers.
    for seed in range(5):
        draws = _fbm_core._Thresholds(7, 2.0, 1.0, np.random.default_rng(seed), None)
        key = np.random.default_rng(seed).integers(0, 2**63, dtype=np.int64)
        np.testing.assert_array_equal(draws.fiber_key,
                                      _fbm_kernels.fiber_keys(np.uint64(key), 7))


def test_table_must_be_2d_and_a_callable_may_return_integers():
    _raises("thresholds must be 2-D, got shape (3,)", fbm.simulate, 3, m=2.0, lam=1.0,
            eps_max=1.0, thresholds=np.ones(3))
    kw = {"m": 2.0, "lam": 1.0, "eps_max": 7.0}
    a = fbm.simulate(4, thresholds=lambda f, k: (f + k) % 3 + 1, **kw)
    b = fbm.simulate(4, thresholds=lambda f, k: ((f + k) % 3 + 1).astype(float), **kw)
    assert a.n_events > 0
    _assert_events_equal(a.events, b.events)


def test_a_break_exactly_at_eps_max_when_the_first_chunk_ends_there():
    # m = 1, a target of ≥ N/2 events: the first chunk's width is lam · ln 2 (the module's
    # first-passage guess, frac = 1/2). With eps_max equal to it, the first chunk is the last
    # and includes its end: a fiber of threshold eps_max breaks there (breaks ≤ eps_max).
    lam = 1.0
    eps_max = lam * (-math.log1p(-0.5)) ** (1.0 / 1.0)
    t = np.array([[eps_max, 5.0]])
    res = fbm.simulate(1, m=1.0, lam=lam, eps_max=eps_max, thresholds=t)
    np.testing.assert_array_equal(res.events["strain"], [eps_max])
    np.testing.assert_array_equal(res.reset_strain, [eps_max])
