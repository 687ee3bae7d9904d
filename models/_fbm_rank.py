"""Exact rank queries against a changing multiset, for the strong/weak fiber classes.

The bundle's current thresholds change one at a time: event ``k`` removes the
breaking threshold ``t_k`` and inserts the fiber's new one. Both strong/weak rules
ask, at event ``k`` and *before* the replacement, how many current values beat
a query value ``y_k``:

    count_k = #{x ∈ X0 : x ⋗ y_k} + Σ_{j<k} ([x⁺_j ⋗ y_k] − [x⁻_j ⋗ y_k]),

with ``X0`` the values at the start of a chunk of events, ``x⁺_j``/``x⁻_j`` the
value inserted/removed at event ``j`` and ``⋗`` either ``>`` or ``≥``. An event is
strong when ``count_k < c``.

:func:`classify` answers this exactly and without a per-event Python loop:

1. a window ``(z_lo, z_hi]`` of values around the ``c``-th largest is chosen from
   ``X0`` (``np.partition`` of a band of values around it, carried from chunk to
   chunk, so there is no O(N) partition per chunk); for a *fixed* value ``z`` the
   count at every event is one cumulative sum, so events whose query lies above
   ``z_hi`` (with fewer than ``c`` values beating ``z_hi``) are strong and those below
   ``z_lo`` (with at least ``c`` beating ``z_lo``) are weak, for certain;
2. the few remaining queries are answered exactly by counting only the values
   inside the window: an offline 2-D dominance count (:func:`prefix_dominance`),
   O(n log n) over those few points. If some query is neither certain nor inside
   the window, the window is widened and step 1 repeated (it ends, at the
   latest, with the whole real line as the window).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["MIN_SPLIT", "classify", "classify_chunk", "prefix_dominance"]

#: Chunks with fewer events are never halved by :func:`classify_chunk`.
MIN_SPLIT = 8192


def prefix_dominance(
    point_order: np.ndarray,
    point_value: np.ndarray,
    point_weight: np.ndarray,
    query_order: np.ndarray,
    query_value: np.ndarray,
    *,
    strict: bool,
) -> np.ndarray:
    """Return ``Σ_j w_j [order_j < qorder_i] [value_j ⋗ qvalue_i]`` for every query ``i``.

    ``⋗`` is ``>`` when ``strict`` else ``≥``. Orders are non-negative integers,
    all distinct between points and queries. The count is the merge-sort one
    done level by level on the bits of the order (vectorised, O(n log n)):
    at the level of the highest bit in which a point's and a query's orders
    differ the point lies in the left half of their common block and the query
    in the right half, so each (point, query) pair is counted exactly once.
    """
    n_p, n_q = point_order.size, query_order.size
    out = np.zeros(n_q, dtype=np.int64)
    if n_p == 0 or n_q == 0:
        return out
    if n_p * n_q <= 1 << 16:  # few: all pairs at once beat ~20 numpy calls per level
        beats = (point_value > query_value[:, None]) if strict else \
            (point_value >= query_value[:, None])
        before = point_order < query_order[:, None]
        return (np.where(beats & before, point_weight, 0)).sum(axis=1).astype(np.int64)
    n = n_p + n_q
    value = np.concatenate([point_value, query_value])
    # Ties: a point equal to the query sorts before it for ">", after it for "≥", so that
    # "points after the query in value order" are exactly the points that beat it.
    kind = np.concatenate([np.zeros(n_p, np.int8), np.ones(n_q, np.int8)])
    if not strict:
        kind = 1 - kind
    order = np.lexsort((kind, value))
    # Only the relative order matters: ranks 0..n-1 keep the number of levels at log2(n).
    rank = np.empty(n, dtype=np.int64)
    rank[np.argsort(np.concatenate([point_order, query_order]))] = np.arange(n)
    tau = rank[order]
    w = np.concatenate([point_weight.astype(np.int64), np.zeros(n_q, np.int64)])[order]
    qi = np.concatenate([np.full(n_p, -1, np.int64), np.arange(n_q, dtype=np.int64)])[order]
    idx = np.arange(n, dtype=np.int64)
    for b in range(int(tau.max()).bit_length() - 1, -1, -1):
        half = (tau >> b) & 1
        grp = tau >> (b + 1)
        first = np.empty(n, dtype=bool)
        first[0] = True
        np.not_equal(grp[1:], grp[:-1], out=first[1:])
        starts = np.flatnonzero(first)
        ends = np.append(starts[1:], n) - 1
        gid = np.cumsum(first) - 1
        is0 = half == 0
        cs = np.cumsum(np.where(is0, w, 0))
        hit = (~is0) & (qi >= 0)
        out[np.compress(hit, qi)] += np.compress(hit, cs[ends][gid] - cs)
        # Stable partition of every block into its left (bit 0) and right (bit 1) halves.
        c0 = np.cumsum(is0)
        c0_before = (c0 - is0)[starts]
        rank0 = c0 - is0 - c0_before[gid]
        start = starts[gid]
        n0 = (c0[ends] - c0_before)[gid]
        new = np.where(is0, start + rank0, start + n0 + (idx - start - rank0))
        tau2, w2, qi2 = np.empty_like(tau), np.empty_like(w), np.empty_like(qi)
        tau2[new], w2[new], qi2[new] = tau, w, qi
        tau, w, qi = tau2, w2, qi2
    return out


def _beats(x: np.ndarray, z: float, strict: bool) -> np.ndarray:
    return x > z if strict else x >= z


def _count0(z: float, pool: np.ndarray, n_above: int, strict: bool) -> int:
    """Values beating ``z`` among ``n_above`` known ones plus ``pool`` (finite values:
    none beat +inf; −inf is only asked of the whole set, ``n_above = 0``)."""
    if np.isinf(z):
        return 0 if z > 0 else n_above + pool.size
    return n_above + int(np.count_nonzero(_beats(pool, z, strict)))


def _counts_at(z: float, pool: np.ndarray, n_above: int, x_in: np.ndarray, x_out: np.ndarray,
               strict: bool) -> np.ndarray:
    """Count of current values beating the fixed value ``z`` at every event (before it); at
    the chunk start it is ``n_above`` plus the count in ``pool`` (see :func:`_window`)."""
    counts = np.empty(x_in.size, dtype=np.int64)
    counts[0] = _count0(z, pool, n_above, strict)
    if np.isinf(z):  # no value crosses ±inf
        counts[1:] = counts[0]
        return counts
    # int8 steps, widened on assignment, then one in-place cumsum (2.5x the int64 version).
    counts[1:] = (_beats(x_in[:-1], z, strict).view(np.int8)
                  - _beats(x_out[:-1], z, strict).view(np.int8))
    return np.cumsum(counts, out=counts)


class Hint(NamedTuple):
    """Where to look next chunk: window radius ``(up, down)`` in ranks around the ``c``-th
    largest, and a band ``(floor, ceil]`` of values believed to hold the next window."""

    up: int
    down: int
    floor: float = -np.inf
    ceil: float = np.inf


def _hint(rho: int | tuple | None) -> Hint:
    """``rho`` as a :class:`Hint` (an int is both radii), radii ≥ 1."""
    h = Hint(*rho) if isinstance(rho, tuple) else Hint(rho, rho)
    return h._replace(up=max(int(h.up), 1), down=max(int(h.down), 1))


def _largest(x: np.ndarray, r: int) -> float:
    """The ``r``-th largest of ``x`` (1 ≤ r ≤ x.size); one single-rank partition (numpy's
    are much faster than one partition at several ranks)."""
    return float(np.partition(x, x.size - r)[x.size - r])


def _band(x0: np.ndarray, floor: float, ceil: float) -> tuple[np.ndarray, int]:
    """Values of ``x0`` in ``(floor, ceil]`` and the number above ``ceil``."""
    # np.compress, not x[mask]: 2-3x faster at these densities (numpy 2.4), same values.
    if ceil < np.inf:
        return np.compress((x0 > floor) & (x0 <= ceil), x0), int(np.count_nonzero(x0 > ceil))
    return np.compress(x0 > floor, x0), 0


def _window(x0: np.ndarray, c: int, up: int, down: int, floor: float,
            ceil: float) -> tuple[float, float, np.ndarray, int, float, float]:
    """The ``(c − up)``-th and ``(c + down)``-th largest of ``x0`` (±inf beyond the ends).

    Also returns ``pool, n_above``: the values of ``x0`` in a band ``(floor, ceil]`` that
    holds both, and the count above it, so that the count beating any ``z`` between them
    is ``n_above`` plus a count in the (small) pool. The band of the previous chunk is
    reused while it still holds the window (two passes over ``x0``, no partition);
    otherwise it is rebuilt at ranks ``c ± (3 radius + 64)``; with ties too many for that,
    the pool is all of ``x0``. The band used is returned for the next chunk.
    """
    n = x0.size
    r_hi, r_lo = c - up, c + down
    if r_lo > n:  # z_lo = −inf: everything is in the window
        return (np.inf if r_hi < 1 else _largest(x0, r_hi)), -np.inf, x0, 0, -np.inf, np.inf

    def fits(pool: np.ndarray, n_above: int) -> bool:
        # Both ranks fall inside the pool; with z_hi = +inf nothing may lie above it.
        below_hi = n_above < r_hi if r_hi >= 1 else n_above == 0
        return below_hi and n_above + pool.size >= r_lo

    pool, n_above = (_band(x0, floor, ceil) if floor > -np.inf or ceil < np.inf
                     else (x0, 0))
    r_f, r_c = c + 3 * down + 64, c - 3 * up - 64  # ranks of a new band's edges
    if pool is x0 or not fits(pool, n_above) or pool.size > 4 * (r_f - r_c):
        # Rebuild (or narrow: a wide band costs a slow compress per chunk), from the old
        # band when it holds both new edges, else from all of x0.
        src, off = ((pool, n_above) if pool is not x0 and fits(pool, n_above)
                    and n_above < max(r_c, 1) and n_above + pool.size > r_f else (x0, 0))
        if r_f - off <= src.size:
            part = np.partition(src, src.size - (r_f - off))
            floor, top = float(part[src.size - (r_f - off)]), part[src.size - (r_f - off):]
        else:
            floor, top = -np.inf, src
        ceil = _largest(top, r_c - off) if r_c >= 1 else np.inf
        pool, n_above = _band(x0, floor, ceil)
        if not fits(pool, n_above):  # ties at the band's edges
            pool, n_above, floor, ceil = x0, 0, -np.inf, np.inf
    part = np.partition(pool, pool.size - (r_lo - n_above))
    z_lo, top = float(part[pool.size - (r_lo - n_above)]), part[pool.size - (r_lo - n_above):]
    z_hi = np.inf if r_hi < 1 else _largest(top, r_hi - n_above)
    return z_hi, z_lo, pool, n_above, floor, ceil


def _drift_radius(x0: np.ndarray, x_in: np.ndarray, x_out: np.ndarray, *, c: int,
                  strict: bool) -> tuple[int, int]:
    """Largest rise and fall over the chunk of the count at the chunk-start ``c``-th largest."""
    drift = _counts_at(_largest(x0, c), x0, 0, x_in, x_out, strict)
    return int(drift.max() - drift[0]) + 16, int(drift[0] - drift.min()) + 16


def _last_values(fiber: np.ndarray, value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fibers and the value of their last event (events in time order).

    One sort of ``fiber · n + j`` (fiber-major, then time), not a stable argsort.
    """
    n = fiber.size
    key = np.sort(fiber.astype(np.int64) * n + np.arange(n))
    f, j = np.divmod(key, n)
    last = np.empty(n, dtype=bool)
    last[-1:] = True
    np.not_equal(f[1:], f[:-1], out=last[:-1])
    return np.compress(last, f), value[np.compress(last, j)]


def classify_chunk(
    x0: np.ndarray,
    query: np.ndarray,
    x_in: np.ndarray,
    x_out: np.ndarray,
    fiber: np.ndarray,
    *,
    c: int,
    strict: bool,
    rho: int | tuple | None = None,
) -> tuple[np.ndarray, Hint]:
    """:func:`classify`, halving the chunk in time while the window would be wide.

    The window must span the drift of the boundary over the chunk, so when the bundle is
    far from steady state (early strain) most queries would fall inside it. Each half
    then starts from the exact values current at its start (``x0`` with the first half's
    last insertions), which costs O(N) and so pays only while the window's points
    outnumber about N/16. ``fiber`` is the fiber of each event; the hint ``rho`` and the
    returned one refer to the whole chunk.
    """
    n, k = x0.size, query.size
    if rho is None and k >= MIN_SPLIT:
        rho = _drift_radius(x0, x_in, x_out, c=c, strict=strict)
    if rho is not None and k >= MIN_SPLIT and k * sum(_hint(rho)[:2]) > n * n / 16:
        h = k // 2
        hint = _hint(rho)
        s1, r1 = classify_chunk(x0, query[:h], x_in[:h], x_out[:h], fiber[:h], c=c,
                                strict=strict, rho=Hint(hint.up // 2, hint.down // 2, hint.floor))
        xm = x0.copy()
        f_last, v_last = _last_values(fiber[:h], x_in[:h])
        xm[f_last] = v_last
        s2, r2 = classify_chunk(xm, query[h:], x_in[h:], x_out[h:], fiber[h:], c=c,
                                strict=strict, rho=r1)
        return np.concatenate([s1, s2]), r2._replace(up=2 * r2.up, down=2 * r2.down)
    return classify(x0, query, x_in, x_out, c=c, strict=strict, rho=rho)


def classify(
    x0: np.ndarray,
    query: np.ndarray,
    x_in: np.ndarray,
    x_out: np.ndarray,
    *,
    c: int,
    strict: bool,
    rho: int | tuple | None = None,
) -> tuple[np.ndarray, Hint]:
    """Return ``count_k < c`` for every event ``k`` of a chunk, and a window radius hint.

    Parameters
    ----------
    x0 : ndarray
        Values current at the start of the chunk (``N`` of them).
    query : ndarray
        Query value of event ``k`` (the breaking threshold).
    x_in, x_out : ndarray
        Value inserted and removed by event ``k`` (it counts only for later events).
    c : int
        Strong when fewer than ``c`` current values beat the query, 1 ≤ c ≤ N.
    strict : bool
        ``⋗`` is ``>`` (True) or ``≥`` (False).
    rho : int or (int, int) or Hint, optional
        Initial window radius in ranks of ``x0`` above and below the ``c``-th largest (one
        int: both), and optionally a floor value below the window (:class:`Hint`); only
        speed depends on it. By default the rise and fall of the count at the ``c``-th
        largest value over the chunk. The returned hint is the rise and fall seen at the
        window's edges and a floor, for the next chunk.
    """
    k_ev = query.size
    if k_ev == 0:
        return np.zeros(0, dtype=bool), _hint(16 if rho is None else rho)
    # Radius (in ranks of X0) of the window around the c-th largest: start from the drift of
    # the count over the chunk (the boundary mostly rises or falls, so the two sides differ),
    # then widen the side that left a query undecided outside the window by its shortfall.
    up, down, floor, ceil = _hint(_drift_radius(x0, x_in, x_out, c=c, strict=strict)
                                  if rho is None else rho)
    while True:
        z_hi, z_lo, pool, n_above, floor, ceil = _window(x0, c, up, down, floor, ceil)
        a_hi = _counts_at(z_hi, pool, n_above, x_in, x_out, strict)
        above, below = query >= z_hi, query <= z_lo
        # Queries above z_hi are strong (and below z_lo weak) for certain while fewer (at
        # least) c values beat z_hi (z_lo); the cheap max/min test settles nearly every chunk.
        # At z_lo a bound often does without the counts: they never fall below the start
        # count less the removals beating z_lo (small c, the range rule).
        lo0 = _count0(z_lo, pool, n_above, strict)
        lo_fall = 0 if np.isinf(z_lo) else int(np.count_nonzero(_beats(x_out, z_lo, strict)))
        if lo0 - lo_fall >= c:  # (the bound is no estimate of the drift: not in the hint)
            lo_min, lo_rise, lo_fall = lo0 - lo_fall, 0, 0
        else:
            a_lo = _counts_at(z_lo, pool, n_above, x_in, x_out, strict)
            lo_min, lo_rise, lo_fall = int(a_lo.min()), int(a_lo.max()) - lo0, lo0 - int(a_lo.min())
        hi_max = int(a_hi.max())
        bad_hi = hi_max >= c and bool(np.any(above & (a_hi >= c)))
        bad_lo = lo_min < c and bool(np.any(below & (a_lo < c)))
        if not (bad_hi or bad_lo):
            break
        # Grows by ≥ 1.5x, so the window reaches ±inf (nothing left outside) at the latest.
        if bad_hi:
            up += max(hi_max - c + 1, up // 2) + 16
        if bad_lo:
            down += max(c - lo_min, down // 2) + 16
    strong = above.copy()
    # Twice the drift seen, each side at least a quarter of the other (the drift reverses
    # early on): a second pass to widen costs more than a wider window.
    rise = 2 * max(hi_max - int(a_hi[0]), lo_rise)
    fall = 2 * max(int(a_hi[0]) - int(a_hi.min()), lo_fall)
    hint = Hint(max(rise, fall // 4) + 16, max(fall, rise // 4) + 16, floor, ceil)
    amb = np.flatnonzero(~(above | below))
    if amb.size == 0:
        return strong, hint

    def in_window(x: np.ndarray) -> np.ndarray:
        return (x > z_lo) & ((x <= z_hi) if strict else (x < z_hi))

    # Exact: count_k = (count beating z_hi) + (window values beating y_k), which holds for
    # z_lo < y_k < z_hi because a value beats y_k and not z_hi only inside the window.
    win0 = np.sort(np.compress(in_window(pool), pool))
    y = query[amb]
    side = "right" if strict else "left"
    count = a_hi[amb] + (win0.size - np.searchsorted(win0, y, side=side))
    j_in, j_out = np.flatnonzero(in_window(x_in)), np.flatnonzero(in_window(x_out))
    pt_order = np.concatenate([2 * j_in + 1, 2 * j_out + 1])
    pt_value = np.concatenate([x_in[j_in], x_out[j_out]])
    pt_weight = np.concatenate([np.ones(j_in.size, np.int64), -np.ones(j_out.size, np.int64)])
    count += prefix_dominance(pt_order, pt_value, pt_weight, 2 * amb, y, strict=strict)
    strong[amb] = count < c
    return strong, hint
