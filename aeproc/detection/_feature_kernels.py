"""The compiled per-hit passes of :mod:`aeproc.detection.features` (numba; imported on first use).

Every kernel loops over hits and, inside a hit, over its samples in order, widening each
sample to float64 in a register (the block is read as stored: float32 stays float32, no
float64 copy of it). A hit's sums are plain sequential sums of its own samples, so they do
not depend on which other hits share the call (the batch): the features of a hit depend
only on its samples and the settings, bit for bit. ``fastmath`` is off, so the compiler
may not reorder them.

- :func:`time_features`: amplitude, Σ|x|, Σx², the pretrigger Σx², counts and counts to
  the peak (crossings ``x[i-1] < thr ≤ x[i]``), one pass over the pretrigger and the hit;
- :func:`openae_time`: the sums behind the OpenAE time-domain features (two passes: the
  mean, then the central moments);
- :func:`fill_rows`: the tapered rows of the batched FFT (``x[a:a+m]·w``, zero padding);
- :func:`spectral_rows`: per spectrum row ``X`` the power ``P = re² + im²``, its total,
  peak bin, centroid (mean or median, power or magnitude weights), band sums and the
  OpenAE spectral sums, one or two passes over the row;
- :func:`peaks` and :func:`group_crossings`: the hit finding of
  :mod:`aeproc.detection.hits` (each hit's peak with PDT semantics; crossings grouped into
  hits by HDT, HLT and the maximum duration), the same integers as its NumPy/Python loops.
"""

import numpy as np
from numba import njit

__all__ = ["fill_rows", "group_crossings", "openae_time", "peaks", "spectral_rows",
           "time_features"]

# columns of time_features' float output
T_AMP, T_ABS, T_SQ, T_PRE = 0, 1, 2, 3
N_T = 4
# columns of openae_time's output
O_PEAK, O_SQ, O_ABS, O_SQRT, O_M2, O_M3, O_M4, O_ZC = 0, 1, 2, 3, 4, 5, 6, 7
N_O = 8
# columns of spectral_rows' output (then one column per band, then per OpenAE band)
S_TOTAL, S_PEAK, S_CENT, S_OC, S_M2, S_M3, S_M4, S_ENT, S_LOGSUM, S_ROLL = range(10)
N_S = 10


@njit(cache=True, nogil=True, error_model="numpy")
def time_features(x, s, e, p, st, thr, out, counts):  # pragma: no cover
    """Time-domain sums of hits ``x[s[k]:e[k] + 1]`` (peak ``p[k]``, pretrigger from ``st[k]``).

    ``out[k]``: ``|x[p]|``, Σ|x|, Σx² over the hit, Σx² over ``x[st:s]``; ``counts[k]``:
    crossings in the hit and up to its peak (the pair ``(s - 1, s)`` included when
    ``s > 0``), left as they are when ``thr`` is NaN (no threshold).
    """
    with_thr = thr == thr
    for k in range(s.shape[0]):
        a, b, pk = s[k], e[k], p[k]
        pre = 0.0
        for i in range(st[k], a):
            v = np.float64(x[i])
            pre += v * v
        sa, sq = 0.0, 0.0
        for i in range(a, b + 1):
            v = np.float64(x[i])
            sa += abs(v)
            sq += v * v
        out[k, T_AMP] = abs(np.float64(x[pk]))
        out[k, T_ABS], out[k, T_SQ], out[k, T_PRE] = sa, sq, pre
        if with_thr:
            prev = np.float64(x[a - 1]) >= thr if a > 0 else False
            n, n_peak = 0, 0
            for i in range(a, b + 1):
                up = np.float64(x[i]) >= thr
                if up and not prev:
                    n += 1
                    if i <= pk:
                        n_peak += 1
                prev = up
            counts[k, 0], counts[k, 1] = n, n_peak


@njit(cache=True, nogil=True, error_model="numpy")
def openae_time(x, s, e, out):  # pragma: no cover
    """Sums of the OpenAE time-domain features of hits ``x[s[k]:e[k] + 1]``.

    ``out[k]``: max|x|, Σx², Σ|x|, Σ√|x|, Σd², Σd²·d, Σd²·d² (``d = x - Σx / n``) and the
    sign changes (``x ≥ 0``) between consecutive samples of the hit.
    """
    for k in range(s.shape[0]):
        a, b = s[k], e[k]
        n = b - a + 1
        peak, sq, sa, sr, sx = 0.0, 0.0, 0.0, 0.0, 0.0
        zc = 0
        prev = np.float64(x[a]) >= 0.0
        for i in range(a, b + 1):
            v = np.float64(x[i])
            av = abs(v)
            peak = max(peak, av)
            sq += v * v
            sa += av
            sr += np.sqrt(av)
            sx += v
            pos = v >= 0.0
            zc += pos != prev
            prev = pos
        mean = sx / n
        m2, m3, m4 = 0.0, 0.0, 0.0
        for i in range(a, b + 1):
            d = np.float64(x[i]) - mean
            d2 = d * d
            m2 += d2
            m3 += d2 * d
            m4 += d2 * d2
        out[k, O_PEAK], out[k, O_SQ], out[k, O_ABS], out[k, O_SQRT] = peak, sq, sa, sr
        out[k, O_M2], out[k, O_M3], out[k, O_M4], out[k, O_ZC] = m2, m3, m4, zc


@njit(cache=True, nogil=True, error_model="numpy")
def fill_rows(x, a, m, taper, t_off, buf):  # pragma: no cover
    """``buf[r, :m[r]] = x[a[r]:a[r] + m[r]] · taper[t_off[r]:t_off[r] + m[r]]``, zeros after.

    ``t_off[r] < 0``: no taper (boxcar).
    """
    width = buf.shape[1]
    for r in range(a.shape[0]):
        i0, n, t0 = a[r], m[r], t_off[r]
        if t0 < 0:
            for i in range(n):
                buf[r, i] = np.float64(x[i0 + i])
        else:
            for i in range(n):
                buf[r, i] = np.float64(x[i0 + i]) * taper[t0 + i]
        for i in range(n, width):
            buf[r, i] = 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def spectral_rows(X, f, bands, oa_bands, magnitude, median, openae, rolloff,
                  out):  # pragma: no cover
    """Per row of spectra ``X`` at frequencies ``f``: the sums of the spectral features.

    ``out[r]``: ``Σ P``, the first bin of ``max P``, the centroid (``Σ f·W / Σ W`` or the
    first bin where the cumulated ``W`` reaches half its total; ``W = P`` or ``√P`` when
    ``magnitude``), with ``openae`` the OpenAE centroid ``Σ f·P / Σ P``, ``Σ P·d²``,
    ``Σ P·d²·d``, ``Σ P·d²·d²`` (``d = f - centroid``), ``-Σ p log p`` (``p = P / Σ P > 0``),
    ``Σ log P``, the number of bins whose cumulated ``P`` is ≤ ``rolloff · Σ P``; then
    ``Σ P`` over each band's bins ``[bands[j, 0], bands[j, 1])`` and each OpenAE band's.
    """
    nb = X.shape[1]
    nbands, noa = bands.shape[0], oa_bands.shape[0]
    P = np.empty(nb)
    for r in range(X.shape[0]):
        total, pf = 0.0, 0.0
        best, ibest = -1.0, 0
        for i in range(nb):
            c = X[r, i]
            q = c.real * c.real + c.imag * c.imag
            P[i] = q
            total += q
            pf += q * f[i]
            if q > best:
                best, ibest = q, i
        wsum, wf = total, pf  # power weights: the same sums
        if magnitude:
            wsum, wf = 0.0, 0.0
            for i in range(nb):
                w = np.sqrt(P[i])
                wsum += w
                wf += w * f[i]
        out[r, S_TOTAL], out[r, S_PEAK] = total, f[ibest]
        if median:  # the first bin where the cumulated weight reaches half of it
            half, acc, j = 0.5 * wsum, 0.0, nb - 1
            for i in range(nb):
                acc += np.sqrt(P[i]) if magnitude else P[i]
                if acc >= half:
                    j = i
                    break
            out[r, S_CENT] = f[j]
        else:
            out[r, S_CENT] = wf / wsum
        for j in range(nbands):
            acc = 0.0
            for i in range(bands[j, 0], bands[j, 1]):
                acc += P[i]
            out[r, N_S + j] = acc
        if not openae:
            continue
        c = pf / total
        m2, m3, m4, ent, lsum, acc = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        limit = rolloff * total
        n_roll = 0
        for i in range(nb):
            q = P[i]
            d = f[i] - c
            d2 = d * d
            m2 += q * d2
            m3 += q * d2 * d
            m4 += q * d2 * d2
            pq = q / total
            if pq > 0:
                ent -= pq * np.log(pq)
            lsum += np.log(q)
            acc += q
            if acc <= limit:
                n_roll += 1
        out[r, S_OC], out[r, S_M2], out[r, S_M3], out[r, S_M4] = c, m2, m3, m4
        out[r, S_ENT], out[r, S_LOGSUM], out[r, S_ROLL] = ent, lsum, n_roll
        for j in range(noa):
            acc = 0.0
            for i in range(oa_bands[j, 0], oa_bands[j, 1]):
                acc += P[i]
            out[r, N_S + nbands + j] = acc


@njit(cache=True, nogil=True)
def peaks(x, s, e, n_pdt, out):  # pragma: no cover (numba)
    """``out[k] = s[k] +`` :func:`aeproc.detection.hits.peak_index` of ``|x[s[k]:e[k] + 1]|``.

    ``n_pdt < 0``: the first maximum (``np.argmax``: the first NaN, if any). Otherwise the
    last new running maximum before the first gap of more than ``n_pdt`` samples between
    two new maxima (a NaN, as in ``np.maximum.accumulate``, stops any later new maximum).
    """
    for k in range(s.shape[0]):
        a = s[k]
        best = abs(np.float64(x[a]))
        cur = a
        if best != best:  # a NaN first: np.argmax's pick, and no later maximum
            out[k] = a
            continue
        for i in range(a + 1, e[k] + 1):
            v = abs(np.float64(x[i]))
            if v != v:
                if n_pdt < 0:
                    cur = i
                break
            if v > best:
                if n_pdt >= 0 and i - cur > n_pdt:
                    break
                best = v
                cur = i
        out[k] = cur


@njit(cache=True, nogil=True)
def group_crossings(c, seen, n_hdt, n_hlt, n_max, state, out_s, out_e):  # pragma: no cover
    """:meth:`aeproc.detection.hits._HitGrouper.feed`'s grouping of sorted crossings ``c``.

    ``state`` = (first sample a hit may trigger at, 1 if a hit is open, its trigger, its last
    crossing), updated in place; ``n_max < 0``: no maximum duration. The hits closed are
    written to ``out_s``, ``out_e`` (at most ``len(c) + 1``); returns their number.
    """
    n = c.shape[0]
    nb = 0
    breaks = np.empty(max(n - 1, 0), np.int64)  # j ≥ 1 where c[j] - c[j - 1] > n_hdt
    for j in range(1, n):
        if c[j] - c[j - 1] > n_hdt:
            breaks[nb] = j
            nb += 1
    breaks = breaks[:nb]
    dead_until, is_open, s, e = state[0], state[1], state[2], state[3]
    m = 0
    i = 0
    while True:
        if not is_open:
            i = np.searchsorted(c, dead_until) if i < n else n
            i = max(i, 0)
            if i >= n:
                break
            s = c[i]
            e = s
            is_open = 1
            i += 1
        if i < n and c[i] - e <= n_hdt:  # the chain continues: up to the next break
            b = np.searchsorted(breaks, i + 1)
            j = breaks[b] if b < nb else n
            if n_max >= 0:
                j = min(j, np.searchsorted(c, s + n_max))
            if j > i:
                e = c[j - 1]
                i = j
        close = e + n_hdt + 1
        if n_max >= 0:
            close = min(close, s + n_max)
        if i < n or close <= seen:  # over: its close sample seen, or a non-member follows
            out_s[m] = s
            out_e[m] = e
            m += 1
            dead_until = close + n_hlt
            is_open = 0
            continue
        break
    state[0], state[1], state[2], state[3] = dead_until, is_open, s, e
    return m
