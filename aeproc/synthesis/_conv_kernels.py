"""The compiled (numba) direct convolution behind :meth:`SensorChain.shared_rows` (first use).

``decimated(f, phases, k, n_out)`` returns, for every row of ``f``, the full linear
convolution ``(f_row * g)[m k]`` at the kept samples ``m = 0 … n_out − 1`` only, summed
directly: each output is ``Σ_j f[j] g[m k − j]`` accumulated in ascending ``j`` (the
loop runs over ``j`` outside and over the outputs inside, so the sums are vectorised
across outputs without reordering any of them: the bits do not depend on the CPU's
vector width). ``phases[r, p] = g[p k − r]`` (zero outside ``g``) is the kernel's
polyphase table (:func:`phases`), computed once per kernel.
"""

import numpy as np
from numba import njit

__all__ = ["decimated", "phases"]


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
            q, r = divmod(j, k)
            # output m takes table[r, m - q] (m ≥ q), up to the table's end
            hi = min(n_out, q + n_p)
            tab = table[r]
            for m in range(q, hi):
                row[m] += c * tab[m - q]
    return out
