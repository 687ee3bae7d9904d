"""Compiled (numba) kernels of the synthesis (compiled on first use, cached on disk).

The direct convolution behind :meth:`SensorChain.shared_rows`, the ADC step of a record and
the band filter of the noise (scipy's ``sosfilt`` recursion, the same bits).

``decimated(f, phases, k, n_out)`` returns, for every row of ``f``, the full linear
convolution ``(f_row * g)[m k]`` at the kept samples ``m = 0 … n_out − 1`` only, summed
directly: each output is ``Σ_j f[j] g[m k − j]`` accumulated in ascending ``j`` (the
loop runs over ``j`` outside and over the outputs inside, so the sums are vectorised
across outputs without reordering any of them: the bits do not depend on the CPU's
vector width). ``phases[r, p] = g[p k − r]`` (zero outside ``g``) is the kernel's
polyphase table (:func:`phases`), computed once per kernel.
"""

import numpy as np
from numba import njit, uintp

__all__ = ["decimated", "phases", "quantized", "sosfilt_inplace"]


def phases(g: np.ndarray, k: int, n_out: int) -> np.ndarray:
    """``table[r, p] = g[p k − r]`` for ``r < k``, ``p < n_out + 1`` (zero outside ``g``)."""
    table = np.zeros((k, n_out + 1))
    p = np.arange(n_out + 1)
    for r in range(k):
        idx = p * k - r
        ok = (idx >= 0) & (idx < g.size)
        table[r, ok] = g[idx[ok]]
    return table


@njit(cache=True, nogil=True)
def decimated(f, table, k, n_out):  # pragma: no cover (numba)
    """Rows of ``f`` convolved with the kernel of ``table``, at every ``k``-th sample."""
    m_rows, n_f = f.shape
    n_p = table.shape[1]
    out = np.zeros((m_rows, n_out))
    for i in range(m_rows):
        row = out[i]
        for j in range(n_f):
            c = f[i, j]
            if c == 0.0:
                continue
            q = j // k
            r = j - q * k
            # output m takes table[r, m - q] (m ≥ q), up to the table's end; unsigned
            # indices (never negative here) spare numba's wrap-around test, so the loop is
            # vectorised (same operations in the same order: the bits do not change)
            hi = min(n_out, q + n_p)
            tab = table[r]
            for t in range(hi - q):
                row[uintp(q + t)] += c * tab[uintp(t)]
    return out


@njit(cache=True, nogil=True)
def quantized(x, lsb, out):  # pragma: no cover (numba)
    """``out[:] = rint(x / lsb) · lsb`` (round half to even), cast to ``out``'s dtype.

    One pass for numpy's ``(np.round(x / lsb) * lsb).astype(out.dtype)`` (three
    temporaries), with the same operations on every sample (the same bits).
    """
    for i in range(x.size):
        out[i] = np.rint(x[i] / lsb) * lsb
    return out


@njit(cache=True, nogil=True)
def sosfilt_inplace(sos, x):  # pragma: no cover (numba)
    """``scipy.signal.sosfilt(sos, x)`` from rest, in place on the float64 vector ``x``.

    Each section runs scipy's own recursion (transposed direct form II, the same
    products and sums in the same order, no fused multiply-adds), so the samples are
    scipy's to the bit where scipy is built without FMA contraction (x86-64 wheels). The
    sections are applied four (or two, or one) at a time with their states in registers:
    a section's output depends only on its input so far, so the grouping changes no bit.
    ``sos[:, 3]`` must be 1 (as ``scipy.signal.butter`` makes it).
    """
    n_sec = sos.shape[0]
    s = 0
    while s < n_sec:
        g = min(4, n_sec - s)
        if g == 3:
            g = 2
        c = np.zeros((4, 5))  # b0 b1 b2 a1 a2 of the sections of this group (unused: 0)
        for t in range(g):
            c[t, 0] = sos[s + t, 0]
            c[t, 1] = sos[s + t, 1]
            c[t, 2] = sos[s + t, 2]
            c[t, 3] = sos[s + t, 4]
            c[t, 4] = sos[s + t, 5]
        if g == 4:
            _four_sections(c, x)
        elif g == 2:
            _two_sections(c, x)
        else:
            _one_section(c, x)
        s += g
    return x


@njit(cache=True, nogil=True, inline="always")
def _one_section(c, x):  # pragma: no cover (numba)
    p0, p1, p2, p3, p4 = c[0, 0], c[0, 1], c[0, 2], c[0, 3], c[0, 4]
    za = 0.0
    zb = 0.0
    for n in range(x.size):
        x0 = x[n]
        x1 = p0 * x0 + za
        za = p1 * x0 - p3 * x1 + zb
        zb = p2 * x0 - p4 * x1
        x[n] = x1


@njit(cache=True, nogil=True, inline="always")
def _two_sections(c, x):  # pragma: no cover (numba)
    p0, p1, p2, p3, p4 = c[0, 0], c[0, 1], c[0, 2], c[0, 3], c[0, 4]
    q0, q1, q2, q3, q4 = c[1, 0], c[1, 1], c[1, 2], c[1, 3], c[1, 4]
    za = 0.0
    zb = 0.0
    wa = 0.0
    wb = 0.0
    for n in range(x.size):
        x0 = x[n]
        x1 = p0 * x0 + za
        za = p1 * x0 - p3 * x1 + zb
        zb = p2 * x0 - p4 * x1
        x2 = q0 * x1 + wa
        wa = q1 * x1 - q3 * x2 + wb
        wb = q2 * x1 - q4 * x2
        x[n] = x2


@njit(cache=True, nogil=True, inline="always")
def _four_sections(c, x):  # pragma: no cover (numba)
    p0, p1, p2, p3, p4 = c[0, 0], c[0, 1], c[0, 2], c[0, 3], c[0, 4]
    q0, q1, q2, q3, q4 = c[1, 0], c[1, 1], c[1, 2], c[1, 3], c[1, 4]
    r0, r1, r2, r3, r4 = c[2, 0], c[2, 1], c[2, 2], c[2, 3], c[2, 4]
    u0, u1, u2, u3, u4 = c[3, 0], c[3, 1], c[3, 2], c[3, 3], c[3, 4]
    za = 0.0
    zb = 0.0
    wa = 0.0
    wb = 0.0
    va = 0.0
    vb = 0.0
    ya = 0.0
    yb = 0.0
    for n in range(x.size):
        x0 = x[n]
        x1 = p0 * x0 + za
        za = p1 * x0 - p3 * x1 + zb
        zb = p2 * x0 - p4 * x1
        x2 = q0 * x1 + wa
        wa = q1 * x1 - q3 * x2 + wb
        wb = q2 * x1 - q4 * x2
        x3 = r0 * x2 + va
        va = r1 * x2 - r3 * x3 + vb
        vb = r2 * x2 - r4 * x3
        x4 = u0 * x3 + ya
        ya = u1 * x3 - u3 * x4 + yb
        yb = u2 * x3 - u4 * x4
        x[n] = x4
