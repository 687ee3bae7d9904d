"""Compiled inner loops of the event-driven fiber bundle (numba).

Why compiled: the event-driven simulation does O(1) work per event, but in numpy that
work was ~170 whole-array passes per chunk (gathers, scatters, a packed-key sort, a
windowed dominance count). Here each step is one loop, so the cost per event is a hash,
a logarithm, a sort key and a few comparisons (``benchmarks/bench_fbm.py``). No library
offers these loops: they are the bundle's own bookkeeping.

Every kernel is exact (no approximation is made anywhere):

:func:`weibull_from_hash`
    A 64-bit hash → Weibull(m, λ) variate: the top 53 bits as a uniform in (0, 1),
    then ``λ (−ln u)^(1/m)``. *Every* hashed threshold of every simulation goes
    through this one function, so the literal, event-driven and stepped runs see
    bit-identical thresholds.
:func:`candidates` / :func:`advance`
    Break, in one chunk of strain ``[ε, hi)``, every fiber whose next failure lies
    below ``hi``, as often as it fails there, in rounds (round r: the fibers failing for
    the (r + 1)-th time, in fiber order), drawing the new thresholds as they go.
    Resumable: it stops when the output is full or a table of thresholds has no more
    columns, and carries on from there.
:func:`time_keys` / :func:`time_order`
    Put a chunk in time order: sorting packed ``uint64`` keys (strain bits, row) is one
    numpy sort; runs of equal high bits are then re-ordered exactly by (strain, fiber,
    row), which is (strain, fiber, the fiber's own order).
:func:`classify` (through :class:`RankTracker`)
    Strong/weak for each event in time order against the *current* thresholds, exactly:
    with ``B`` the ``c``-th largest current value, "fewer than ``c`` values beat ``q``"
    is ``q ≥ B`` for ``>`` and ``q > B`` for ``≥``. ``B`` is tracked in a sorted band of
    the values around it; each event replaces one value, so ``B`` moves by at most one
    rank, and the band is rebuilt from all current values only when ``B`` leaves it.
:func:`chunk_sums`
    The per-chunk energies and running sums of :func:`models.fbm.simulate`.

Threshold values depend on the C library's ``log`` (as numpy's did on its SIMD ``log``):
bit-identical on one machine and software stack, equal to ~1 ulp across them.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = [
    "GOLDEN",
    "GOLDEN2",
    "RankTracker",
    "advance",
    "band_size",
    "candidates",
    "classify",
    "fiber_keys",
    "hash_thresholds",
    "mix",
    "time_keys",
    "time_order",
    "weibull_from_hash",
]

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
GOLDEN2 = np.uint64(2 * 0x9E3779B97F4A7C15 % 2**64)  # 2·golden modulo 2⁶⁴
_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_S11, _S27, _S30, _S31 = np.uint64(11), np.uint64(27), np.uint64(30), np.uint64(31)
_ONE = np.uint64(1)

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@nb.njit(**_JIT)
def mix(z: np.uint64) -> np.uint64:
    """SplitMix64 finaliser (uint64 arithmetic wraps modulo 2⁶⁴)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@nb.njit(**_JIT)
def weibull_from_hash(h: np.uint64, inv_m: float, lam: float) -> float:
    """Weibull(m, λ) variate from a 64-bit hash (``inv_m = 1/m``; exact ``sqrt`` for m = 2)."""
    u = (np.float64(h >> _S11) + 0.5) * 1.1102230246251565e-16  # 2⁻⁵³: u in (0, 1)
    x = -math.log(u)
    if inv_m == 0.5:
        x = math.sqrt(x)
    elif inv_m != 1.0:
        x = x**inv_m
    return lam * x


@nb.njit(**_JIT)
def fiber_keys(key: np.uint64, N: int) -> np.ndarray:
    """First stage of the threshold hash: ``mix(key + (i + 1)·golden)`` for each fiber i."""
    out = np.empty(N, dtype=np.uint64)
    for i in range(N):
        out[i] = mix(key + (np.uint64(i) + _ONE) * GOLDEN)
    return out


@nb.njit(**_JIT)
def hash_thresholds(fiber_key: np.ndarray, fiber: np.ndarray, k: np.ndarray, inv_m: float,
                    lam: float) -> np.ndarray:
    """Draw ``k`` of each ``fiber``: ``mix(fiber_key[fiber] + (k + 1)·golden)`` as a Weibull."""
    out = np.empty(fiber.size)
    for j in range(fiber.size):
        z = fiber_key[fiber[j]] + (np.uint64(k[j]) + _ONE) * GOLDEN
        out[j] = weibull_from_hash(mix(z), inv_m, lam)
    return out


@nb.njit(**_JIT)
def candidates(reset, thr, hi, inclusive, cand):
    """Fill ``cand`` with the fibers whose next failure ``reset + thr`` lies below ``hi``
    (``≤`` when ``inclusive``), in fiber order; return how many (branch-free scan)."""
    m = 0
    for i in range(reset.size):
        s = reset[i] + thr[i]
        cand[m] = i
        m += (s < hi) | (inclusive & (s == hi))
    return m


@nb.njit(**_JIT)
def advance(reset, thr, ctr, table, k, hi, inclusive, inv_m, lam, cand, m, rec, n):
    """Break the ``m`` candidate fibers ``cand[:m]`` (:func:`candidates`) and, round after
    round, every one whose next failure is still below ``hi``, appending events at ``n``.

    Round r holds the fibers failing for the (r + 1)-th time in the chunk, in fiber order;
    the draws of one round are independent, so the loop is throughput- not latency-bound.
    Thresholds are hashed (``table`` has no columns: ``ctr`` holds each fiber's next hash
    input, advancing by golden per draw) or read from ``table[i, k[i] + 1]``. Returns
    ``(m, n, status)``: status 0 — done (``m == 0``) or the output cannot take the next
    round (resume with the returned ``m``); 1 + j — candidate ``cand[j]`` needs a column
    of ``table`` beyond its last. State is consistent for resuming.

    Events go to ``rec[n] = (strain, fiber, threshold, new threshold)``: one row per
    event, so that :func:`time_sort` moves one cache line per event.
    """
    cap = rec.shape[0]
    hashed = table.shape[1] == 0
    while m:
        if n + m > cap:
            return m, n, 0
        if not hashed:
            for j in range(m):
                if k[cand[j]] + 1 >= table.shape[1]:
                    return m, n, 1 + j
        m2 = 0
        for j in range(m):
            i = cand[j]
            t = thr[i]
            s = reset[i] + t
            if hashed:
                z = ctr[i]
                ctr[i] = z + GOLDEN
                new = weibull_from_hash(mix(z), inv_m, lam)
            else:
                kk = k[i] + 1
                k[i] = kk
                new = table[i, kk]
            rec[n, 0], rec[n, 1], rec[n, 2], rec[n, 3] = s, i, t, new
            n += 1
            reset[i], thr[i] = s, new
            s2 = s + new
            cand[m2] = i  # m2 ≤ j: compacting in place
            m2 += (s2 < hi) | (inclusive & (s2 == hi))
        m = m2
    return 0, n, 0


@nb.njit(**_JIT)
def _bit_length(x: np.uint64) -> int:
    n = 0
    while x:
        x >>= _ONE
        n += 1
    return n


@nb.njit(**_JIT)
def time_keys(rec: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    """Packed sort keys of rows ``rec[:n]`` (positive strains): the high bits of
    ``bits(strain) − min`` (monotone for positive floats), the row index in the low ``b``
    bits (returned). Sorting them orders by strain, then by row, except within runs of
    equal high bits, which :func:`time_order` settles."""
    b = max(_bit_length(np.uint64(max(n - 1, 0))), 1)
    rv = rec.view(np.uint64)
    key = np.empty(n, dtype=np.uint64)
    lo = top = rv[0, 0] if n else np.uint64(0)
    for j in range(n):
        bits = rv[j, 0]
        key[j] = bits
        lo = min(lo, bits)
        top = max(top, bits)
    span = _bit_length(top - lo)
    shift = np.uint64(max(span - (64 - b), 0))
    ub = np.uint64(b)
    for j in range(n):
        key[j] = (((key[j] - lo) >> shift) << ub) | np.uint64(j)
    return key, b


@nb.njit(**_JIT)
def _after(rec, a, b):
    """Row a comes after row b in (strain, fiber, row) order."""
    if rec[a, 0] != rec[b, 0]:
        return rec[a, 0] > rec[b, 0]
    if rec[a, 1] != rec[b, 1]:
        return rec[a, 1] > rec[b, 1]
    return a > b


@nb.njit(**_JIT)
def time_order(key: np.ndarray, b: int, rec: np.ndarray) -> np.ndarray:
    """Permutation from sorted keys: by strain, equal strains by fiber, then by row (a
    fiber's own order); runs whose high bits are equal (strains equal or closer than the
    cut) are insertion-sorted by that triple."""
    n = key.size
    low = (_ONE << np.uint64(b)) - _ONE
    order = np.empty(n, dtype=np.int64)
    for j in range(n):
        order[j] = np.int64(key[j] & low)
    j = 0
    while j < n:
        e = j + 1
        while e < n and (key[e] ^ key[j]) <= low:
            e += 1
        for a in range(j + 1, e):  # short runs
            x = order[a]
            p = a - 1
            while p >= j and _after(rec, order[p], x):
                order[p + 1] = order[p]
                p -= 1
            order[p + 1] = x
        j = e
    return order


def band_size(N: int, c: int) -> int:
    """Target number of values in the classification band (speed only; results do not
    depend on it).

    Per event the band costs ~K²/N moved values (an insertion or removal inside it) and a
    rebuild (O(N)) each time the boundary drifts ~K/2 ranks; K ∝ N^(2/3) balances the two
    (the factor measured at N = 10⁵, ``benchmarks/bench_fbm.py``). A boundary among the
    few largest values (small ``c``, the range rule) barely drifts: a small band.
    """
    return int(max(64, 0.25 * N ** (2.0 / 3.0) * min(1.0, 10.0 * c / N)))


class RankTracker:
    """The ``c``-th largest of N changing values, exact, in a sorted band around it.

    State: ``cur`` (every current value), the sorted band ``vals[:n]`` of the values in
    ``(lo, hi]``, and ``above`` = the number of values ``> hi``. The ``c``-th largest is
    ``vals[n − (c − above)]`` while ``1 ≤ c − above ≤ n``; the band is built here from
    two exact order statistics, later (when the boundary leaves it) by :func:`_rebuild`.
    """

    def __init__(self, values: np.ndarray, c: int):
        self.cur = np.array(values, dtype=float)
        N = self.cur.size
        self.c = int(c)
        self.K = min(band_size(N, self.c), N)
        r_hi, r_lo = self.c - self.K // 2, self.c + self.K // 2  # ranks from the top
        hi = np.inf if r_hi < 1 else float(np.partition(self.cur, N - r_hi)[N - r_hi])
        lo = -np.inf if r_lo > N else float(np.partition(self.cur, N - r_lo)[N - r_lo])
        self.vals = np.empty(max(4 * self.K, 16))
        self.edges = np.array([lo, hi])  # (lo, hi]
        self.counts = np.zeros(3, dtype=np.int64)  # n, above, rebuilds
        while True:
            n, above = _build(self.cur, self.vals, lo, hi)
            if n >= 0:
                break
            self.vals = np.empty(2 * self.vals.size)
        self.counts[:2] = n, above

    @property
    def rebuilds(self) -> int:
        return int(self.counts[2])

    def classify(self, order: np.ndarray, rec: np.ndarray, scale: float, strict: bool):
        """Time-ordered ``(strain, fiber, threshold, strong)`` of a chunk generated in
        another order (rows ``rec`` of :func:`advance`, ``order``: :func:`time_order`);
        see :func:`classify`."""
        n_ev = order.size
        s, f, t = np.empty(n_ev), np.empty(n_ev, dtype=np.int64), np.empty(n_ev)
        strong = np.empty(n_ev, dtype=np.bool_)
        j = 0
        while True:
            j = classify(order, rec, scale, strict, self.c, self.K, self.cur, self.vals,
                         self.edges, self.counts, s, f, t, strong, j)
            if j == n_ev:
                return s, f, t, strong
            # The band outgrew its buffer (dense or equal values): grow it and resume at
            # event j, which the kernel left untouched.
            vals = np.empty(2 * self.vals.size)
            vals[: self.vals.size] = self.vals
            self.vals = vals


@nb.njit(**_JIT)
def _find(vals, n, x, right):
    """``searchsorted(vals[:n], x, side)``."""
    a, b = 0, n
    while a < b:
        h = (a + b) >> 1
        if vals[h] < x or (right and vals[h] == x):
            a = h + 1
        else:
            b = h
    return a


@nb.njit(**_JIT)
def _build(cur, vals, lo, hi):
    """Fill ``vals`` with the sorted values of ``cur`` in ``(lo, hi]``; return ``(n,
    above)``, or ``n = -1`` when they do not fit in ``vals``."""
    n, above = 0, 0
    cap = vals.size
    last = cap - 1
    for x in cur:  # branch-free: every value is written, only band values advance n
        above += x > hi
        vals[min(n, last)] = x
        n += (x > lo) & (x <= hi)
    if n >= cap:  # (n == cap: later writes went to the last band value)
        return -1, above
    vals[:n].sort()
    return n, above


@nb.njit(**_JIT)
def _rebuild(cur, c, K, vals, edges, counts, up):
    """A new band holding the ``c``-th largest of ``cur`` with room to drift (``up``: it
    left the old band upward): ~K values at the old band's density, placed so that 3/4
    of them lie in the direction of the drift, widened until the boundary has ≥ K/8
    values on each side inside the band (or all there are); after 12 tries the whole
    line (−inf, inf], which always holds it. Returns False when ``vals`` is too small
    (nothing changed)."""
    N = cur.size
    lo, hi = edges[0], edges[1]
    n_old = counts[0]
    margin = K // 8
    if n_old >= 2 and np.isfinite(lo) and np.isfinite(hi) and hi > lo:
        w = (hi - lo) / n_old * K  # value width of K values at the old density
        if up:
            lo, hi = hi - 0.25 * w, hi + 0.75 * w
        else:
            lo, hi = lo - 0.75 * w, lo + 0.25 * w
    else:
        lo, hi = -np.inf, np.inf
    n, above = 0, 0
    for attempt in range(12):
        if attempt == 11:
            lo, hi = -np.inf, np.inf
        n, above = _build(cur, vals, lo, hi)
        if n < 0:
            return False
        r = c - above  # rank of the boundary from the top of the band
        room_up = r >= 1 + min(margin, c - 1)
        if room_up and n - r >= min(margin, N - c):
            break
        w = hi - lo
        if not room_up:
            hi = hi + w if np.isfinite(w) else np.inf
        else:
            lo = lo - w if np.isfinite(w) else -np.inf
    edges[0], edges[1] = lo, hi
    counts[0], counts[1] = n, above
    counts[2] += 1
    return True


@nb.njit(**_JIT)
def _commit(rec, g, j, t, a, b, bound, strict, hi, above, cur, s_o, f_o, t_o, strong_o):
    """Event j (row g): write its columns and class against ``bound``, replace the
    breaking value ``a`` by ``b`` in ``cur``; return the new count above the band."""
    fib = np.int64(rec[g, 1])
    s_o[j], f_o[j], t_o[j] = rec[g, 0], fib, t
    strong_o[j] = (t >= bound) if strict else (t > bound)
    cur[fib] = b
    return above + np.int64(b > hi) - np.int64(a > hi)


@nb.njit(**_JIT)
def _quiet_run(order, rec, scale, strict, c, cur, vals, lo, hi, n, above, s_o, f_o, t_o,
               strong_o, start):
    """Events from ``j`` on while neither the removed nor the inserted value falls in the
    band and the boundary stays in it (the band and ``n`` do not change, so this loop
    holds no band code: it runs ~3x faster). Returns ``(j, above)`` at the first event
    that needs the band."""
    for j in range(start, order.size):
        g = order[j]
        t, new = rec[g, 2], rec[g, 3]
        a = scale * t  # == cur[fiber]: no read of cur needed
        b = scale * new
        r = c - above
        if (r < 1) | (r > n) | ((a > lo) & (a <= hi)) | ((b > lo) & (b <= hi)):
            return j, above
        above = _commit(rec, g, j, t, a, b, vals[n - r], strict, hi, above, cur, s_o, f_o, t_o,
                        strong_o)
    return order.size, above


@nb.njit(**_JIT)
def classify(order, rec, scale, strict, c, K, cur, vals, edges, counts, s_o, f_o, t_o,
             strong_o, start):
    """Time order and strong flags of a chunk; the band state persists across chunks.

    Event ``j`` (row ``order[j]`` of ``rec``) queries its threshold ``t`` against ``B``,
    the ``c``-th largest of the current values ``cur`` (``scale ×`` thresholds, the
    breaking one included), then replaces the breaking value ``scale × t`` by
    ``scale × new``. Strong: ``t ≥ B`` (``strict``: fewer than c values ``>`` t) or
    ``t > B`` (fewer than c values ``≥`` t). Starts at event ``start``; returns the
    number of events done — fewer than all when the band needs a bigger ``vals`` (that
    event is left untouched).
    """
    lo, hi = edges[0], edges[1]
    n, above = counts[0], counts[1]
    j = start
    while True:
        j, above = _quiet_run(order, rec, scale, strict, c, cur, vals, lo, hi, n, above,
                              s_o, f_o, t_o, strong_o, j)
        if j == order.size:
            break
        g = order[j]
        t, new = rec[g, 2], rec[g, 3]
        r = c - above
        if r < 1 or r > n:
            counts[0], counts[1] = n, above
            if not _rebuild(cur, c, K, vals, edges, counts, r < 1):
                return j
            lo, hi = edges[0], edges[1]
            n, above = counts[0], counts[1]
            r = c - above
        a = scale * t
        b = scale * new
        a_in = (a > lo) & (a <= hi)
        b_in = (b > lo) & (b <= hi)
        if b_in and not a_in and n == vals.size:
            counts[0], counts[1] = n, above
            return j
        above = _commit(rec, g, j, t, a, b, vals[n - r], strict, hi, above, cur, s_o, f_o, t_o,
                        strong_o)
        if a_in and b_in:  # replace in place: shift only the values between a and b
            if b >= a:
                i = _find(vals, n, a, True) - 1
                e = _find(vals, n, b, True)
                vals[i : e - 1] = vals[i + 1 : e]
                vals[e - 1] = b
            else:
                i = _find(vals, n, a, False)
                e = _find(vals, n, b, True)
                vals[e + 1 : i + 1] = vals[e:i]
                vals[e] = b
        elif a_in:
            i = _find(vals, n, a, False)
            vals[i : n - 1] = vals[i + 1 : n]
            n -= 1
        elif b_in:
            e = _find(vals, n, b, True)
            vals[e + 1 : n + 1] = vals[e:n]
            vals[e] = b
            n += 1
        j += 1
    counts[0], counts[1] = n, above
    return order.size


@nb.njit(**_JIT)
def chunk_sums(s, t, strong, half_E, eps_max):
    """One pass over a chunk's events: ``energy = half_E t²``, ``energy · strong``, and
    ``Σ t``, ``Σ t (eps_max − s)``, ``Σ energy``, the strong count.

    The sums add blocks of 128 events, then the block sums (error ~(128 + n/128)·ε, as
    good as numpy's pairwise sum for these sizes).
    """
    n = s.size
    energy, e_strong = np.empty(n), np.empty(n)
    sum_t = work_t = released = 0.0
    n_strong = 0
    for a in range(0, n, 128):
        bt = bw = be = 0.0
        for j in range(a, min(a + 128, n)):
            tj = t[j]
            e = half_E * tj * tj
            energy[j] = e
            e_strong[j] = e if strong[j] else 0.0
            n_strong += strong[j]
            bt += tj
            bw += tj * (eps_max - s[j])
            be += e
        sum_t += bt
        work_t += bw
        released += be
    return energy, e_strong, sum_t, work_t, released, n_strong
