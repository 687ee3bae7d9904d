"""Exact time stepping of damped modal oscillators ``q̈ + c q̇ + ω² q = f(t)``.

Each mode's state ``y = (q, q̇)`` obeys ``ẏ = A y + b f`` with ``A = [[0, 1], [−ω², −c]]``,
``b = (0, 1)``. Over one step ``h`` the exact propagator ``Φ = e^{Ah}`` and the input
integrals come from one matrix exponential of an augmented system (Van Loan), batched over
modes; the sample sequence then obeys the Cayley–Hamilton recursion
``y_{k+1} = tr Φ y_k − det Φ y_{k−1} + (input terms)``, run by :func:`scipy.signal.lfilter`.
No approximation is made beyond the stated input model (linear between samples, or the
exact half-sine), so zero, tiny, critical and over-damping and any ``ω h`` are handled.
"""

from __future__ import annotations

import numpy as np


def _state_matrix(om: np.ndarray, c: np.ndarray) -> np.ndarray:
    A = np.zeros((om.size, 2, 2))
    A[:, 0, 1] = 1.0
    A[:, 1, 0] = -(om**2)
    A[:, 1, 1] = -c
    return A


def _expm(G: np.ndarray) -> np.ndarray:
    from scipy.linalg import expm

    return expm(G)


def _recur(Phi, y0, y1, n, b=(0.0, 0.0, 0.0), x=None) -> np.ndarray:
    """Components ``(q, q̇)`` of ``y_k``, k < n, from ``y_0``, ``y_1`` and the recursion."""
    from scipy.signal import lfilter, lfiltic

    out = np.empty((2, n))
    out[:, 0] = y0
    if n > 1:
        out[:, 1] = y1
    if n <= 2:
        return out
    tr = Phi[0, 0] + Phi[1, 1]
    det = Phi[0, 0] * Phi[1, 1] - Phi[0, 1] * Phi[1, 0]
    a = np.array([1.0, -tr, det])
    xx = np.zeros(n) if x is None else x
    for comp in range(2):
        bb = np.array([b[0][comp], b[1][comp], b[2][comp]]) if x is not None else np.zeros(3)
        zi = lfiltic(bb, a, y=[y1[comp], y0[comp]], x=[xx[1], xx[0]])
        out[comp, 2:] = lfilter(bb, a, xx[2:], zi=zi)[0]
    return out


def _combine(states, om, c, g, force, quantity) -> np.ndarray:
    """Σ_r g_r (q_r, q̇_r or q̈_r) from per-mode states of shape (modes, 2, n)."""
    if quantity == "displacement":
        return g @ states[:, 0, :]
    if quantity == "velocity":
        return g @ states[:, 1, :]
    acc = -(c[:, None] * states[:, 1, :]) - (om[:, None] ** 2) * states[:, 0, :]
    if force is not None:
        acc = acc + force[None, :]
    return g @ acc


def live_modes(g: np.ndarray) -> np.ndarray:
    """Indices of modes whose gain ``φ_o φ_i`` is not a round-off zero (> 1e-14 of the max)."""
    scale = np.max(np.abs(g)) if g.size else 0.0
    return np.flatnonzero(np.abs(g) > 1e-14 * scale) if scale > 0 else np.array([], int)


def piecewise_linear(om, c, g, x, h, quantity) -> np.ndarray:
    """Exact response to a force linear between samples, zero state at ``t = 0``."""
    keep = live_modes(g)
    om, c, g = om[keep], c[keep], g[keep]
    n = x.size
    if om.size == 0:
        return np.zeros(n)
    # augmented generator: d/dt (y, f, ḟ) = [[A, b, 0], [0, 0, 1], [0, 0, 0]] (y, f, ḟ)
    G = np.zeros((om.size, 4, 4))
    G[:, :2, :2] = _state_matrix(om, c)
    G[:, 1, 2] = 1.0
    G[:, 2, 3] = 1.0
    E = _expm(G * h)
    Phi, P, Q = E[:, :2, :2], E[:, :2, 2], E[:, :2, 3]
    u, v = P - Q / h, Q / h  # y_{k+1} = Φ y_k + u f_k + v f_{k+1}
    states = np.empty((om.size, 2, n))
    I2 = np.eye(2)
    for r in range(om.size):
        y0 = np.zeros(2)
        y1 = u[r] * x[0] + v[r] * (x[1] if n > 1 else 0.0)
        D = Phi[r] - (Phi[r, 0, 0] + Phi[r, 1, 1]) * I2
        b = (v[r], u[r] + D @ v[r], D @ u[r])
        states[r] = _recur(Phi[r], y0, y1, n, b=b, x=x)
    return _combine(states, om, c, g, x, quantity)


def impulse(om, c, g, h, n, quantity) -> np.ndarray:
    """Exact unit-impulse response: ``y(0+) = (0, 1)``, then free vibration."""
    keep = live_modes(g)
    om, c, g = om[keep], c[keep], g[keep]
    if om.size == 0:
        return np.zeros(n)
    Phi = _expm(_state_matrix(om, c) * h)
    states = np.empty((om.size, 2, n))
    for r in range(om.size):
        y0 = np.array([0.0, 1.0])
        states[r] = _recur(Phi[r], y0, Phi[r] @ y0, n)
    return _combine(states, om, c, g, None, quantity)


def half_sine(om, c, g, F0, T, h, n, quantity) -> np.ndarray:
    """Exact response to ``F0 sin(π t/T)`` on ``[0, T]`` (zero after), zero initial state."""
    keep = live_modes(g)
    om, c, g = om[keep], c[keep], g[keep]
    t = np.arange(n) * h
    force = np.where(t <= T, F0 * np.sin(np.pi * np.clip(t, 0, T) / T), 0.0)
    if om.size == 0:
        return np.zeros(n)
    W = np.pi / T
    # augmented state (q, q̇, sin Wt, cos Wt)
    G = np.zeros((om.size, 4, 4))
    G[:, :2, :2] = _state_matrix(om, c)
    G[:, 1, 2] = F0
    G[:, 2, 3] = W
    G[:, 3, 2] = -W
    z0 = np.array([0.0, 0.0, 0.0, 1.0])
    k_T = int(np.searchsorted(t, T, side="right"))  # samples with t_k ≤ T
    states = np.empty((om.size, 2, n))
    E = _expm(G * h)
    z = np.broadcast_to(z0, (om.size, 4)).copy()
    for k in range(min(k_T, n)):
        states[:, :, k] = z[:, :2]
        z = np.einsum("rij,rj->ri", E, z)
    if k_T < n:
        yT = np.einsum("rij,j->ri", _expm(G * T), z0)[:, :2]
        A = _state_matrix(om, c)
        Phi = _expm(A * h)
        y_a = np.einsum("rij,rj->ri", _expm(A * (t[k_T] - T)), yT)
        for r in range(om.size):
            states[r, :, k_T:] = _recur(Phi[r], y_a[r], Phi[r] @ y_a[r], n - k_T)
    return _combine(states, om, c, g, force, quantity)
