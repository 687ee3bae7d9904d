"""The compiled loops of :mod:`aeproc.detection.tails` and :mod:`aeproc.detection.aic`
(numba; imported on first use).

Bit-identical to the NumPy formulations of those modules: the moving mean from a
sequential cumulative sum started at each hit's ``a`` (as ``np.cumsum``), the sums in
NumPy's pairwise order (``pairwise``), ``np.interp``'s formula (``excess``); the AIC's
padded-row mean, prefix sums, floored variances and first minimum (``aic_arguments``,
``aic_picks``, as :func:`aeproc.detection.aic._curves`); the logarithms and the decay fit's
dot products are left to NumPy (its SIMD ``log`` and BLAS ``dot`` round otherwise)"""

import math

import numpy as np
from numba import njit

__all__ = ["aic_arguments", "aic_picks", "excess", "fill", "means", "pairwise", "scan",
           "slopes"]


@njit(cache=True, nogil=True)
def _leaf(v, lo, n):  # pragma: no cover (numba)
    """NumPy's pairwise sum of at most 128 values: 8 lanes, then the rest in order."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += v[lo + i]
        return res
    r = v[lo:lo + 8].copy()
    i = 8
    while i < n - (n % 8):
        for j in range(8):
            r[j] += v[lo + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += v[lo + i]
        i += 1
    return res


@njit(cache=True, nogil=True)
def pairwise(v, lo, n):  # pragma: no cover (numba)
    """``v[lo:lo + n].sum()`` in NumPy's pairwise order.

    NumPy halves (to a multiple of 8) down to blocks of at most 128 and adds left + right;
    the same tree is walked here with an explicit stack (a recursive function would not
    load from numba's cache).
    """
    if n <= 128:
        return _leaf(v, lo, n)
    los = np.empty(130, np.int64)
    ns = np.empty(130, np.int64)
    phase = np.zeros(130, np.int64)  # 0: new, 1: left pending, 2: right pending
    left = np.empty(130)
    top, los[0], ns[0] = 0, lo, n
    result = 0.0
    while top >= 0:
        m = ns[top]
        if m > 128:  # a new inner node: its left half first
            phase[top] = 1
            m2 = m // 2 - (m // 2) % 8
            top += 1
            los[top], ns[top], phase[top] = los[top - 1], m2, 0
            continue
        val = _leaf(v, los[top], m)
        top -= 1
        while top >= 0 and phase[top] == 2:  # right halves done: add them to their lefts
            val = left[top] + val
            top -= 1
        if top < 0:
            result = val
            break
        left[top] = val  # a left half done: its right half next
        phase[top] = 2
        m2 = ns[top] // 2 - (ns[top] // 2) % 8
        top += 1
        los[top], ns[top], phase[top] = los[top - 1] + m2, ns[top - 1] - m2, 0
    return result


@njit(cache=True, nogil=True)
def slopes(gx, gv):  # pragma: no cover (numba)
    """``np.interp``'s slope of every interval of the table ``gx``, ``gv`` (same formula)."""
    out = np.empty(len(gx) - 1)
    for j in range(len(gx) - 1):
        out[j] = (gv[j + 1] - gv[j]) / (gx[j + 1] - gx[j])
    return out


@njit(cache=True, nogil=True)
def excess(r, gx, gv, sl, j):  # pragma: no cover (numba)
    """``tone_noise_excess(r)`` of one value (``np.interp`` on the table ``gx``, ``gv``; ``sl``
    its :func:`slopes`), and the table interval it fell in.

    The interval (``gx[lo] ≤ r < gx[lo + 1]``, unique on an increasing table) is searched
    from ``j``, the previous sample's: the envelope moves a few intervals per sample, so this
    walk is shorter than a bisection, and it ends on the same interval.
    """
    last = len(gx) - 1
    if r > gx[last]:
        return gv[last] * gx[last] / r, j
    if r == gx[last]:
        return gv[last], j
    if r < gx[0]:
        return gv[0], j
    lo = min(max(j, 0), last - 1)
    while lo > 0 and gx[lo] > r:
        lo -= 1
    while lo < last - 1 and gx[lo + 1] <= r:
        lo += 1
    return sl[lo] * (r - gx[lo]) + gv[lo], lo


@njit(cache=True, nogil=True)
def fill(x, ak, y, c, filled, need):  # pragma: no cover (numba)
    """``y[i] = x[ak + i]``, ``c[i + 1] = c[i] + y[i]²`` (``np.cumsum``'s order) up to ``need``.

    Returns the new fill, or ``-1 - j`` for the first non-finite sample ``j``.
    """
    while filled < need:
        v = np.float64(x[ak + filled])
        if not np.isfinite(v):
            return -1 - (ak + filled)
        y[filled] = v
        c[filled + 1] = c[filled] + v * v
        filled += 1
    return filled


@njit(cache=True, nogil=True)
def scan(x, a, peak, end, limit, sig, w, n_tail, gx, gv, ints, sums, tbuf, pbuf):
    """Steps 1–2 of :mod:`aeproc.detection.tails` for hits ``k`` (``limit``: the next ``a``).

    Fills ``ints[k] = b_free, b, fit offset, fit count`` (samples from ``a[k]``), ``sums[k]
    = Σ|y|, Σ e(â/σ), Σ y²`` over ``[a, a + b)`` and the fit's samples (``tbuf``: index,
    ``pbuf``: ``m − σ²``). Returns −1, or the first non-finite sample.
    """  # pragma: no cover (numba)
    n = x.shape[0]
    h = w // 2
    e0 = math.sqrt(2.0 / math.pi)
    sl = slopes(gx, gv)
    off = 0
    for k in range(a.shape[0]):
        ak = a[k]
        span = min(n, end[k] + 1 + n_tail) - ak
        s = sig[k]
        s2 = s * s
        quiet = s2 * (1.0 + 3.0 * math.sqrt(2.0 / w))
        y = np.empty(span)
        c = np.empty(span + 1)  # the moving mean of y² over w from its cumsum
        c[0] = 0.0
        filled = 0
        b_free = span
        for i in range(max(peak[k] - ak + h, end[k] - ak + 1), span):
            hi = min(i - h + w, span)
            filled = fill(x, ak, y, c, filled, hi)
            if filled < 0:
                return -1 - filled
            lo = max(i - h, 0)
            if (c[hi] - c[lo]) / (hi - lo) <= quiet:
                b_free = i
                break
        lim = limit[k] - ak
        b = max(min(b_free, lim), end[k] - ak + 1)
        i0 = peak[k] - ak + h
        i1 = min(b_free, lim)
        n_m = max(b, i1)
        filled = fill(x, ak, y, c, filled, min(max(n_m - 1 - h + w, b), span))
        if filled < 0:
            return -1 - filled
        m = np.empty(n_m)
        for i in range(n_m):
            lo = max(i - h, 0)
            hi = min(i - h + w, span)
            m[i] = (c[hi] - c[lo]) / (hi - lo)
        cnt = 0
        if i1 - i0 >= w:
            for i in range(i0, i1):
                p = m[i] - s2
                if p > 0:
                    tbuf[off + cnt] = i
                    pbuf[off + cnt] = p
                    cnt += 1
            if cnt < w:
                cnt = 0
        ints[k, 0], ints[k, 1], ints[k, 2], ints[k, 3] = b_free, b, off, cnt
        off += cnt
        ya = np.empty(b)
        ex = np.empty(b)
        y2 = np.empty(b)
        jx = 0
        for i in range(b):
            ya[i] = abs(y[i])
            y2[i] = y[i] * y[i]
            if m[i] > quiet:
                r = math.sqrt(2.0 * max(m[i] - s2, 0.0)) / s if s > 0 else 0.0
                ex[i], jx = excess(r, gx, gv, sl, jx)
            else:
                ex[i] = e0
        sums[k, 0] = pairwise(ya, 0, b)
        sums[k, 1] = pairwise(ex, 0, b)
        sums[k, 2] = pairwise(y2, 0, b)
    return -1


@njit(cache=True, nogil=True)
def means(t, v, ints, out):  # pragma: no cover (numba)
    """``out[k] = t[o:o + c].mean(), v[o:o + c].mean()`` of each hit's fit samples."""
    for k in range(ints.shape[0]):
        o, cnt = ints[k, 2], ints[k, 3]
        if cnt:
            out[k, 0] = pairwise(t, o, cnt) / cnt
            out[k, 1] = pairwise(v, o, cnt) / cnt


@njit(cache=True, nogil=True)
def aic_arguments(x, lo, n, width, floor_rel, row, c1, c2, vl, vr, ok):  # pragma: no cover
    """The AIC's floored variances of hits ``r`` (:func:`aeproc.detection.aic._curves`' order).

    Hit ``r`` is ``x[lo[r]:lo[r] + n[r]]`` zero-padded to ``width[r]``; its mean is the
    pairwise sum of the padded row (as ``w.sum(axis=1)``), its prefix sums sequential (as
    ``np.cumsum``). For ``k = 2 … n − 3`` (in hit order, packed) ``vl``, ``vr`` get
    ``max(var(x[0:k]), floor)`` and ``max(var(x[k+1:N]), floor)`` (NaN-propagating, as
    ``np.maximum``); ``ok[r]`` is 1 where the floor is > 0 (else the hit keeps its trigger
    and has no values). Returns −1, or the first non-finite sample (in hit order).
    """
    off = 0
    for r in range(lo.shape[0]):
        a0, m, size = lo[r], n[r], width[r]
        for i in range(m):
            v = np.float64(x[a0 + i])
            if not np.isfinite(v):
                return a0 + i
            row[i] = v
        for i in range(m, size):
            row[i] = 0.0
        mean = pairwise(row, 0, size) / m
        c1[0] = 0.0
        c2[0] = 0.0
        for i in range(m):
            y = row[i] - mean
            c1[i + 1] = c1[i] + y
            c2[i + 1] = c2[i] + y * y
        t1, t2 = c1[m], c2[m]
        floor = floor_rel * t2 / m
        if not floor > 0:
            ok[r] = 0
            continue
        ok[r] = 1
        for k in range(2, m - 2):
            a = np.float64(k)
            b = m - a - 1.0
            q = c1[k] / a
            v = c2[k] / a - q * q
            vl[off] = floor if v < floor else v
            s1 = t1 - c1[k + 1]
            q = s1 / b
            v = (t2 - c2[k + 1]) / b - q * q
            vr[off] = floor if v < floor else v
            off += 1
    return -1


@njit(cache=True, nogil=True)
def aic_picks(lo, n, ok, log_l, log_r, out):  # pragma: no cover (numba)
    """``out[r] = lo[r] + argmin_k AIC(k)`` from the logarithms of :func:`aic_arguments`.

    ``AIC(k) = k·log_l + (N − k − 1)·log_r`` (two products and a sum, as NumPy's
    expression); the first minimum, as ``np.argmin``; a hit whose curve holds a NaN (which
    ``np.argmin`` would pick) or no finite value keeps ``out[r]``.
    """
    off = 0
    for r in range(lo.shape[0]):
        if not ok[r]:
            continue
        m = n[r]
        best = np.inf
        arg = -1
        for k in range(2, m - 2):
            a = np.float64(k)
            b = m - a - 1.0
            v = a * log_l[off] + b * log_r[off]
            off += 1
            if v != v:  # np.argmin stops at the first NaN: no pick
                best = np.inf
                arg = -1
                off += m - 3 - k
                break
            if v < best:
                best = v
                arg = k
        if arg >= 0:
            out[r] = lo[r] + arg
