"""The compiled x_min scan of :func:`aeproc.analysis.stats.fit_power_law` (numba; imported on
first use).

:func:`scan` is a branch and bound over the candidate tail starts ``c`` (sorted indices of
the sorted sample, ``lx = log x`` and its suffix sums from NumPy, as
:func:`aeproc.analysis.stats._alpha_ks`). For each candidate, α̂ comes in O(1) from the
suffix sums, with NumPy's arithmetic (``1 + m / (S[c] − m·lx[c])``, the same bits), and the
KS distance ``D = max_j max(|(r+1)/m − F_j|, |r/m − F_j|)`` (``r = j − c``,
``F_j = 1 − exp((1 − α̂)(lx[j] − lx[c]))``, the formula of ``_alpha_ks``) is bounded from
below by the points evaluated so far. The points are visited in an order meant to find a
large deviation early: the tail's first point (``1/m``, no ``exp``), the point that decided the
candidate before (a hint: neighbouring candidates have their largest deviation at nearly
the same place), a coarse grid of ``GRID + 1`` points, then bisection of the grid's
intervals, the interval with the largest upper bound first. A candidate is dropped as soon
as its running maximum exceeds ``cutoff = D* + margin`` (``D*``: the smallest complete
distance so far): its D is larger, it cannot be the minimum.

Between two evaluated points ``a < b`` both CDFs are monotone, so every interior point's
deviation is at most ``max((b − c)/m − F_a, F_b − (a + 1 − c)/m)``; an interval whose bound
does not exceed the running maximum cannot raise it and is skipped. A candidate that is not
dropped therefore gets its exact D (the maximum over every point), up to the round-off of
``exp``: numba's (libm's) and NumPy's (possibly SIMD) ``exp`` differ by ~1 ulp, i.e.
~2e-16 in ``F``.

The kernel only separates the candidates that may be the minimum from those that cannot:
:func:`aeproc.analysis.stats._argmin_ks` takes every complete candidate within ``margin``
(≫ that round-off) of the smallest and re-evaluates them with NumPy, so the argmin (the
first among equal minima), α̂ and D are those of the full NumPy scan, bit for bit.
"""

import numpy as np
from numba import njit

__all__ = ["GRID", "LEAF", "scan"]

#: points of the coarse grid laid over each tail before bisection
GRID = 32
#: intervals with at most this many interior points are evaluated point by point
LEAF = 8


@njit(cache=True, nogil=True)
def _dev(lx, c, l0, b1, m, j):  # pragma: no cover (numba)
    """(deviation, F) at point ``j`` of the tail from ``c``: ``_alpha_ks``'s arithmetic."""
    F = 1 - np.exp(b1 * (lx[j] - l0))
    r = j - c
    return max(abs((r + 1) / m - F), abs(r / m - F)), F


@njit(cache=True, nogil=True)
def _bound(c, m, a, b, Fa, Fb):  # pragma: no cover (numba)
    """Upper bound of the deviation at the points strictly between ``a`` and ``b``."""
    return max((b - c) / m - Fa, Fb - (a + 1 - c) / m)


@njit(cache=True, nogil=True)
def _candidate(lx, c, alpha, cutoff, hint, ga, gb, gfa, gfb, gub):  # pragma: no cover (numba)
    """Running maximum of the deviation of the tail from ``c``, where it was reached (or
    exceeded ``cutoff``), and whether it exceeded ``cutoff`` (the candidate is dropped).

    ``ga``…``gub``: scratch stack of intervals (ends, their F, upper bound).
    """
    n = lx.size
    m = float(n - c)
    l0 = lx[c]
    b1 = 1 - alpha
    # the tail's first point: F = 1 − exp(b1·0) = 0 exactly (α finite), deviation 1/m
    rmax, F0 = 1 / m, 0.0
    jmax = c
    if rmax > cutoff:
        return rmax, jmax, True
    if c < hint < n:
        d, F = _dev(lx, c, l0, b1, m, hint)
        if d > rmax:
            rmax, jmax = d, hint
            if rmax > cutoff:
                return rmax, jmax, True
    # coarse grid: GRID + 1 points from c to n − 1 (fewer on short tails)
    last = n - 1
    g = min(GRID, last - c)
    top = 0  # stack size
    prev_j, prev_F = c, F0
    for k in range(1, g + 1):
        j = c + (k * (last - c)) // g
        d, F = _dev(lx, c, l0, b1, m, j)
        if d > rmax:
            rmax, jmax = d, j
            if rmax > cutoff:
                return rmax, jmax, True
        if j > prev_j + 1:
            ga[top], gb[top], gfa[top], gfb[top] = prev_j, j, prev_F, F
            gub[top] = _bound(c, m, prev_j, j, prev_F, F)
            # keep the stack sorted by bound (largest on top): insertion, GRID entries
            i = top
            while i > 0 and gub[i - 1] > gub[i]:
                ga[i - 1], ga[i] = ga[i], ga[i - 1]
                gb[i - 1], gb[i] = gb[i], gb[i - 1]
                gfa[i - 1], gfa[i] = gfa[i], gfa[i - 1]
                gfb[i - 1], gfb[i] = gfb[i], gfb[i - 1]
                gub[i - 1], gub[i] = gub[i], gub[i - 1]
                i -= 1
            top += 1
        prev_j, prev_F = j, F
    # bisection, depth first from the largest bound
    while top > 0:
        top -= 1
        a, b, Fa, Fb = ga[top], gb[top], gfa[top], gfb[top]
        if gub[top] <= rmax:
            continue  # bound computed with the F of the ends: still valid
        if b - a - 1 <= LEAF:
            for j in range(a + 1, b):
                d, F = _dev(lx, c, l0, b1, m, j)
                if d > rmax:
                    rmax, jmax = d, j
                    if rmax > cutoff:
                        return rmax, jmax, True
            continue
        h = (a + b) // 2
        d, Fh = _dev(lx, c, l0, b1, m, h)
        if d > rmax:
            rmax, jmax = d, h
            if rmax > cutoff:
                return rmax, jmax, True
        u1 = _bound(c, m, a, h, Fa, Fh)
        u2 = _bound(c, m, h, b, Fh, Fb)
        # push the half with the smaller bound first, so the larger one is refined first
        if u1 <= u2:
            ga[top], gb[top], gfa[top], gfb[top], gub[top] = a, h, Fa, Fh, u1
            ga[top + 1], gb[top + 1], gfa[top + 1], gfb[top + 1], gub[top + 1] = h, b, Fh, Fb, u2
        else:
            ga[top], gb[top], gfa[top], gfb[top], gub[top] = h, b, Fh, Fb, u2
            ga[top + 1], gb[top + 1], gfa[top + 1], gfb[top + 1], gub[top + 1] = a, h, Fa, Fh, u1
        top += 2
    return rmax, jmax, False


@njit(cache=True, nogil=True)
def scan(lx, suffix, cand, order, d_star, margin, dist, done, hint):  # pragma: no cover (numba)
    """Visit ``cand[order]``: write each candidate's running maximum to ``dist`` and whether it
    is complete (its exact KS distance; else it exceeded ``D* + margin``) to ``done``.

    ``d_star``: the smallest complete distance before (``inf``: none, or a cap: a candidate
    is complete only if its distance is at most ``cap + margin``); ``hint``: a point to try
    first. Returns the new ``d_star`` and ``hint``. ``alpha`` is NumPy's formula on the same
    ``lx`` and ``suffix`` (bit for bit); every candidate must leave ≥ 2 points in its tail.
    """
    n = lx.size
    cap = 2 * (GRID + 64)
    ga = np.empty(cap, np.int64)
    gb = np.empty(cap, np.int64)
    gfa = np.empty(cap)
    gfb = np.empty(cap)
    gub = np.empty(cap)
    for t in range(order.size):
        k = order[t]
        c = cand[k]
        mi = n - c
        alpha = 1 + mi / (suffix[c] - mi * lx[c])
        rmax, j, dropped = _candidate(lx, c, alpha, d_star + margin, hint, ga, gb, gfa, gfb, gub)
        hint = j
        dist[k] = rmax
        done[k] = not dropped
        if not dropped and d_star > rmax:
            d_star = rmax
    return d_star, hint
