"""Frequency and time responses of grain structures (paper Sects. 2.3–2.4).

Frequency response functions
    :func:`frf` — receptance ``x/f`` (m/N), mobility ``v/f`` (m/(N·s)) or accelerance
    ``a/f`` (m/(N·s²)) from any input DOF to any output DOF, by modal superposition
    ``Σ_r φ_o φ_i / (ω_r² − ω² + i ω c_r)`` (``n_modes`` knob, optional residual
    flexibility) or by the direct solve of ``(K − ω² M + i ω C) x = f``.

Responses to force histories (time domain, :mod:`models.grain._modal_time` does the recursions)
    :func:`respond` (sampled force, exact modal recursion for a piecewise-linear force, or
    FFT), :func:`half_sine_response` (the collision pulse,
    :class:`models.grain.excitation.HalfSinePulse`, exact modal or FFT with its analytic
    spectrum) and :func:`impulse_response`; :class:`FFTOptions` guards the FFT against
    wrap-around.

Response spectra (the content of the paper's Figs. 1b–c and 2b–c)
    :func:`half_sine_response_spectrum`, :func:`force_response_spectrum`.

Fourier convention: ``X(f) = ∫ x(t) e^{−2πi f t} dt``; a response spectrum is
``Y(f) = H(f) F(f)``. DOFs are indices into the free-DOF vector, or ``(particle, axis)``
pairs resolved by :meth:`models.grain.structures.Structure.dof`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np

from models._checks import choice, finite_array, instance, positive, positive_int
from models.grain import _modal_time as _mt
from models.grain.contact import ContactPreloadWarning
from models.grain.excitation import HalfSinePulse, half_sine_spectrum
from models.grain.structures import ModalDamping

__all__ = [
    "FFTOptions",
    "HalfSinePulse",
    "ResonanceAliasWarning",
    "force_response_spectrum",
    "frf",
    "half_sine_response",
    "half_sine_response_spectrum",
    "impulse_response",
    "respond",
    "ringdown_samples",
    "static_contact_force_change",
]

Kind = Literal["receptance", "mobility", "accelerance"]
Quantity = Literal["displacement", "velocity", "acceleration"]
_KINDS = ("receptance", "mobility", "accelerance")
_QUANTITIES = ("displacement", "velocity", "acceleration")
_KIND_OF = dict(zip(_QUANTITIES, _KINDS, strict=True))

#: Direct FRF: frequencies solved per batched ``numpy.linalg.solve`` call.
_DIRECT_CHUNK = 2048


class ResonanceAliasWarning(UserWarning):
    """A resonance lies above the Nyquist frequency of the requested sampling.

    The message says what happens to those modes: with ``method="modal"`` the samples are
    exact and the modes appear aliased; ``method="fft"`` drops their ringing, and the
    message gives the peak of their response as a share of the output's peak (the size of
    the FFT's error).
    """


#: Default :attr:`FFTOptions.max_samples`: 2**24 padded samples, ~0.9 GB of temporaries
#: (the FFT path holds ~52 bytes per padded sample: grid, FRF, spectra, output).
FFT_MAX_SAMPLES = 2**24
#: Bytes per padded sample held by the FFT path (for the size quoted in its error).
_FFT_BYTES_PER_SAMPLE = 52


@dataclass(frozen=True)
class FFTOptions:
    """How a time response by ``method="fft"`` keeps the ring-down from wrapping around.

    The FFT computes a circular response: a record shorter than the structure's ring-down
    would fold the tail of the response onto its start.

    Parameters
    ----------
    wraparound : {"pad", "raise"}
        ``"pad"``: zero-pad the record internally by the slowest contributing mode's
        ring-down, the samples its envelope takes to decay by ``ringdown_tol``
        (:func:`ringdown_samples`). ``"raise"``: no padding; the record itself must hold
        that ring-down after the input ends — ``n ≥ end + ringdown_samples(...)``, where
        ``end`` is one past the force's last non-zero sample (:func:`respond`; an all-zero
        force needs nothing) or the first sample at or after the pulse's end
        ``ceil(T · fs)`` (:func:`half_sine_response`) — else it raises, naming the record
        length needed (a record of that length, the force zero-padded, is accepted).
    ringdown_tol : float
        Envelope decay counted as rung down, > 0.
    max_samples : int
        Longest padded record ``"pad"`` may use (default :data:`FFT_MAX_SAMPLES` = 2**24,
        about 0.9 GB of temporaries at ~52 bytes per sample). A record that needs more
        (tiny damping rings down slowly: ζ = 1e-6 needs ~10⁹ samples at 2 MHz) raises
        before anything is allocated, giving the length and memory it would need; the
        modal method needs no padding. ``"raise"`` pads nothing, so a record that holds
        its ring-down is computed as asked, also one longer than ``max_samples``.

    Examples
    --------
    >>> FFTOptions(wraparound="raise")
    FFTOptions(wraparound='raise', ringdown_tol=1e-08, max_samples=16777216)
    """

    wraparound: Literal["pad", "raise"] = "pad"
    ringdown_tol: float = 1e-8
    max_samples: int = FFT_MAX_SAMPLES

    def __post_init__(self) -> None:
        choice("wraparound", self.wraparound, ("pad", "raise"))
        object.__setattr__(self, "ringdown_tol", positive("ringdown_tol", self.ringdown_tol))
        object.__setattr__(self, "max_samples", positive_int("max_samples", self.max_samples))


def _dof(structure, d) -> int:
    if isinstance(d, tuple):
        return structure.dof(*d)
    i = int(d)
    if not 0 <= i < structure.n_dof:
        raise ValueError(f"DOF index must lie in 0..{structure.n_dof - 1}, got {d!r}")
    return i


def _modal_terms(structure, input_dof, output_dof, n_modes):
    """(ω_r, c_r, φ_o φ_i) of the kept modes (the lowest ``n_modes``)."""
    m = structure.modes()
    i, o = _dof(structure, input_dof), _dof(structure, output_dof)
    keep = len(m) if n_modes is None else positive_int("n_modes", n_modes)
    if keep > len(m):
        raise ValueError(f"n_modes must be ≤ {len(m)} (the number of DOFs), got {n_modes!r}")
    gain = m.shapes[o, :keep] * m.shapes[i, :keep]
    return m.omega_rad_s[:keep], m.damping_per_s[:keep], gain, i, o


def _check_finite_at(omega_r, c_r, gain, w):
    """Raise if a contributing mode is evaluated where its term is infinite.

    That is an undamped mode at its resonance, or a zero (rigid/mechanism) mode at 0 Hz.
    """
    for r in _mt.live_modes(gain):
        hit = np.abs(w**2 - omega_r[r] ** 2) <= 1e-12 * max(omega_r[r] ** 2, 1e-300)
        hit &= c_r[r] * w == 0
        if not np.any(hit):
            continue
        if omega_r[r] == 0:
            raise ValueError(
                f"the response is infinite: mode {r} is a zero (rigid or mechanism) mode and "
                "0 Hz is requested; fix more particles, give k_t > 0, or leave out 0 Hz"
            )
        raise ValueError(
            f"the response is infinite: mode {r} ({omega_r[r] / (2 * np.pi):.6g} Hz) is "
            "undamped (ζ = 0) and a requested frequency is its resonance; add damping "
            "(e.g. ModalDamping(1e-6)) or leave out that frequency"
        )


def _scale(H: np.ndarray, w: np.ndarray, kind: str) -> np.ndarray:
    if kind == "mobility":
        return 1j * w * H
    if kind == "accelerance":
        return -(w**2) * H
    return H


def _force_vector(structure, input_dof) -> np.ndarray:
    """The input as a force vector over the free DOFs: one DOF (index or
    ``(particle, axis)``) with a unit force, or ``(particle, direction)`` with the 3-vector
    ``direction`` spread over the particle's x, y, z DOFs."""
    f = np.zeros(structure.n_dof)
    if isinstance(input_dof, tuple) and len(input_dof) == 2 \
            and np.ndim(input_dof[1]) == 1:
        d = finite_array("input_dof direction", input_dof[1])
        if d.shape != (3,) or not np.any(d):
            raise ValueError(f"input_dof direction must be a non-zero 3-vector (x, y, z), got "
                             f"{input_dof[1]!r}")
        for a in range(3):
            f[structure.dof(input_dof[0], a)] = d[a]
        return f
    f[_dof(structure, input_dof)] = 1.0
    return f


def frf(
    structure,
    freqs_Hz,
    *,
    input_dof,
    output_dof,
    kind: Kind = "receptance",
    method: Literal["modal", "direct"] = "modal",
    n_modes: int | None = None,
    residual: bool = False,
) -> np.ndarray:
    """Frequency response function from ``input_dof`` to ``output_dof``.

    Parameters
    ----------
    structure : models.grain.structures.Structure
    freqs_Hz : array_like
        Frequencies (Hz), ≥ 0.
    input_dof : int, (particle, axis) or (particle, direction)
        Where the force acts: a unit force on one DOF, or the force vector ``direction``
        (3 components, N per N of input; a unit vector is a unit force along it) on
        ``particle``.
    output_dof : int, (particle, axis) or None
        Where the motion is read; ``None``: every DOF at once (one solve per frequency
        with ``method="direct"``).
    kind : {"receptance", "mobility", "accelerance"}
        Displacement (m/N), velocity (m/(N·s)) or acceleration (m/(N·s²)) per force.
    method : {"modal", "direct"}
        ``"modal"``: superposition of mass-normalised modes (exact with all modes, since
        the damping is proportional). ``"direct"``: solve ``(K − ω²M + iωC) x = f`` at
        every frequency (the reference; far slower, see ``benchmarks/bench_response.py``).
        Above 300 DOFs it uses a sparse LU of ``K − ω²M + iωC`` (Rayleigh damping) or,
        for modal damping (whose ``C`` is dense), that of the Rayleigh-damped
        ``K (1 + 2iζ) − ω²M`` as preconditioner of an iteration that converges by a
        factor ≤ 2ζ per step (ζ < 0.45; above it the dense ``C`` is solved as it is).
    n_modes : int, optional
        Modal only: keep the lowest ``n_modes`` modes (default all).
    residual : bool
        Modal only: add the static residual flexibility of the dropped modes,
        ``(K⁻¹ f)_o − Σ_kept φ_o (φᵀ f) / ω_r²`` (needs a non-singular ``K``).

    Returns
    -------
    numpy.ndarray of complex
        ``H(f)`` with the shape of ``freqs_Hz``; with ``output_dof=None`` one more axis
        of length ``n_dof`` (the free DOFs in :meth:`Structure.dof` order).

    Raises
    ------
    ValueError
        If an undamped mode (ζ = 0) is evaluated exactly at its resonance.

    Examples
    --------
    >>> import numpy as np
    >>> from models.grain.structures import tetrahedron
    >>> from models.grain.response import frf
    >>> s = tetrahedron(contact_force_N=0.1)
    >>> H = frf(s, [0.0], input_dof=(3, "z"), output_dof=(3, "z"))
    >>> bool(np.isclose(H[0].real, 1 / s.K[2, 2]))
    True
    >>> frf(s, [0.0, 1e3], input_dof=(3, [0.0, 0.6, 0.8]), output_dof=None).shape
    (2, 3)
    """
    kind = choice("kind", kind, _KINDS)
    method = choice("method", method, ("modal", "direct"))
    f = finite_array("freqs_Hz", freqs_Hz)
    if np.any(f < 0):
        raise ValueError(f"freqs_Hz must be ≥ 0, got {float(f.min())!r}")
    w = 2.0 * np.pi * f.ravel()
    if method == "direct" and (n_modes is not None or residual):
        raise ValueError("n_modes and residual apply to method='modal' only")
    single = not (isinstance(input_dof, tuple) and len(input_dof) == 2
                  and np.ndim(input_dof[1]) == 1)
    if single and output_dof is not None:  # one DOF to one DOF
        if method == "direct":
            H = _direct(structure, w, _force_vector(structure, input_dof),
                        _dof(structure, output_dof))
            return _scale(H, w, kind).reshape(f.shape)
        om, c, g, i, o = _modal_terms(structure, input_dof, output_dof, n_modes)
        _check_finite_at(om, c, g, w)
        H = np.zeros(w.size, dtype=complex)
        w2 = w * w
        for r in _mt.live_modes(g):  # one mode at a time: 1-D temporaries, skips zero gains
            H += g[r] / ((om[r] ** 2 - w2) + 1j * (c[r] * w))
        if residual and om.size < structure.n_dof:
            H = H + _residual(structure, om, g, np.eye(structure.n_dof)[i], o)
        return _scale(H, w, kind).reshape(f.shape)
    H = _frf_vector(structure, w, _force_vector(structure, input_dof),
                    None if output_dof is None else _dof(structure, output_dof),
                    method=method, n_modes=n_modes, residual=residual)
    H = _scale(H, w[:, None], kind) if output_dof is None else _scale(H, w, kind)
    return H.reshape(f.shape + H.shape[1:])


def _frf_vector(structure, w, force, o, *, method, n_modes, residual) -> np.ndarray:
    """FRF of the force vector ``force`` at output ``o`` (``None``: every DOF, shape
    ``(w.size, n_dof)``)."""
    if method == "direct":
        return _direct(structure, w, force, o)
    m = structure.modes()
    keep = len(m) if n_modes is None else positive_int("n_modes", n_modes)
    if keep > len(m):
        raise ValueError(f"n_modes must be ≤ {len(m)} (the number of DOFs), got {n_modes!r}")
    om, c, phi = m.omega_rad_s[:keep], m.damping_per_s[:keep], m.shapes[:, :keep]
    q = phi.T @ force  # modal forces φ_rᵀ f
    rows = phi if o is None else phi[o:o + 1]
    # a mode counts where it is driven *and* seen (as in the one-DOF path, whose gain is
    # φ_o φ_i): a driven mode with a round-off amplitude at the output would give 0 · ∞ = NaN
    # at its undamped resonance, which the check below lets through
    gain = q * np.max(np.abs(rows), axis=0)
    _check_finite_at(om, c, gain, w)
    live = _mt.live_modes(gain)
    G = rows[:, live] * q[live]  # (n_out, n_live)
    H = np.empty((w.size, rows.shape[0]), dtype=complex)
    step = max(1, 2**22 // max(live.size, 1))  # frequencies per block: ≤ 64 MiB of 1/d
    for s in range(0, w.size, step):
        wk = w[s:s + step, None]
        H[s:s + step] = (1.0 / ((om[live] ** 2 - wk**2) + 1j * (c[live] * wk))) @ G.T
    if residual and keep < structure.n_dof:
        H = H + _residual(structure, om, None, force, o, q=q, phi=rows)[None, :]
    return H if o is None else H[:, 0]


def _residual(structure, om, g, force, o, *, q=None, phi=None):
    """Static residual flexibility of the dropped modes at ``o`` (``None``: all DOFs):
    ``(K⁻¹ f)_o − Σ_kept φ_o q_r / ω_r²``; with ``q``/``phi`` the kept gains are
    ``phi q`` (vector input), else ``g`` (one DOF to one DOF)."""
    from scipy.sparse.linalg import splu

    if np.any(om == 0):
        raise ValueError("residual=True needs a non-singular K, but the structure has zero "
                         "modes (k_t = 0 or an unfixed particle)")
    static = splu(structure.stiffness_matrix(sparse=True).tocsc()).solve(force)
    if q is None:
        return float(static[o] - np.sum(g / om**2))
    kept = phi @ (q / om**2)
    return (static if o is None else static[o:o + 1]) - kept


def _direct(structure, w: np.ndarray, force: np.ndarray, o: int | None) -> np.ndarray:
    """Solve ``(K − ω²M + iωC) x = force`` at every ``ω``; ``x[:, o]`` or all of ``x``."""
    m = structure.modes()
    q = m.shapes.T @ force
    g = q * (np.max(np.abs(m.shapes), axis=0) if o is None else m.shapes[o])
    _check_finite_at(m.omega_rad_s, m.damping_per_s, g, w)
    n = structure.n_dof
    e = force.astype(complex)
    sel = slice(None) if o is None else o
    if n > 300:  # long chains: sparse LU per frequency
        import scipy.sparse as sp
        from scipy.sparse.linalg import spsolve

        K = structure.stiffness_matrix(sparse=True).tocsc()
        M = sp.diags(structure.mass_vector).tocsc()
        d = structure.damping
        if isinstance(d, ModalDamping) and d.zeta < _ITERATIVE_ZETA_MAX:
            blocks = [_modal_damped_sparse(structure, K, M, w[s:s + 64], e)
                      for s in range(0, w.size, 64)]
            return (np.concatenate(blocks) if blocks else np.empty((0, n), complex))[:, sel]
        C = sp.csc_matrix(structure.C)
        out = np.empty((w.size, n), dtype=complex)  # (0, n) when no frequency is asked
        for k, wk in enumerate(w):
            out[k] = spsolve((K - wk**2 * M + 1j * wk * C).tocsc(), e)
        return out[:, sel]
    K, C, mv = structure.K, structure.C, structure.mass_vector
    out = np.empty((w.size, n), dtype=complex)
    chunk = max(1, min(_DIRECT_CHUNK, 2**24 // (n * n)))  # ≤ 256 MiB of matrices per batch
    for s in range(0, w.size, chunk):
        wk = w[s:s + chunk, None, None]
        Z = K[None] + 1j * wk * C[None]
        Z[:, np.arange(n), np.arange(n)] -= wk[:, :, 0] ** 2 * mv[None, :]
        rhs = np.broadcast_to(e[None, :, None], (Z.shape[0], n, 1))
        out[s:s + chunk] = np.linalg.solve(Z, rhs)[:, :, 0]
    return out[:, sel]


#: Modal damping up to this ratio is solved iteratively on > 300 DOFs (the preconditioned
#: iteration of :func:`_modal_damped_sparse` contracts by ≤ 2ζ per step); above it with its
#: dense ``C``.
_ITERATIVE_ZETA_MAX = 0.45
_ITERATIONS_MAX = 400


def _real_times(A: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``A @ X`` for real ``A`` and complex ``X`` without casting ``A`` to complex (numpy
    would copy ``A``): ``X`` is read as interleaved real and imaginary columns."""
    return (A @ np.ascontiguousarray(X).view(np.float64)).view(np.complex128)


def _modal_damped_sparse(structure, K, M, w: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``(K − ω²M + iωC) x = e`` for modal damping ``C = MΦ diag(2ζω_r) ΦᵀM`` (dense).

    Preconditioner: the sparse LU of ``P = K (1 + 2iζ) − ω²M``, the Rayleigh damping that
    equals ``C`` in the modes at ``ω_r = ω``. ``P`` and the system share the modes, and in
    mode ``r`` the iteration ``x += P⁻¹ (e − Z x)`` multiplies the error by
    ``2iζω_r(ω_r − ω) / (ω_r² − ω² + 2iζω_r²)``, at most ``2ζ ω_r/(ω_r + ω) < 2ζ`` in
    size; ``C x`` is applied through its factors (two dense products, all frequencies of
    the block at once). Stops when a step changes ``x`` by ≤ 1e-14 of its norm, or when the
    steps stop shrinking below 1e-9 (round-off, ~cond(K)·1e-16); the error left is
    ≤ 2ζ/(1 − 2ζ) of the last step.
    """
    from scipy.sparse.linalg import splu

    m = structure.modes()
    zeta = structure.damping.zeta
    MPhi = structure.mass_vector[:, None] * m.shapes
    c = m.damping_per_s
    lus = [splu((K * (1.0 + 2j * zeta) - wk**2 * M).tocsc()) for wk in w]
    X = np.stack([lu.solve(e) for lu in lus], axis=1)  # (n, n_w)
    prev = np.full(w.size, np.inf)
    for _ in range(_ITERATIONS_MAX):
        CX = _real_times(MPhi, c[:, None] * _real_times(MPhi.T, X))
        R = e[:, None] - (K @ X - (w**2) * (M @ X) + 1j * w * CX)
        dX = np.stack([lu.solve(R[:, k]) for k, lu in enumerate(lus)], axis=1)
        X += dX
        rel = np.linalg.norm(dX, axis=0) / np.linalg.norm(X, axis=0)
        # converged, or stalled at round-off (updates no longer shrink, at most by 2ζ < 0.9)
        if np.all((rel <= 1e-14) | ((rel >= 0.95 * prev) & (rel <= 1e-9))):
            return X.T
        prev = rel
    raise ValueError(  # pragma: no cover - the contraction bound (≤ 2ζ < 0.9) forbids it
        f"the direct solve with ModalDamping({zeta}) did not converge in {_ITERATIONS_MAX} "
        "iterations; use method='modal' (exact for proportional damping)"
    )


# -- time domain -------------------------------------------------------------------------
def static_contact_force_change(structure, *, input_dof, force_N: float) -> np.ndarray:
    """Change of every contact's normal force (N) under a static ``force_N`` at ``input_dof``.

    The linear model's own estimate: ``Δf_n = k_n (H u)_n`` with ``K u = f``, ``u`` summed
    over the modes with ``ω_r > 0`` (a zero mode carries no contact force). Positive is a
    separation, i.e. it *unloads* the (compressive) contact. A collision pulse shorter than
    the structure's periods loads the contacts less than this quasi-static value; one much
    longer loads them by it.
    """
    m = structure.modes()
    i = _dof(structure, input_dof)
    om2 = m.omega_rad_s**2
    w = np.zeros_like(om2)
    w[om2 > 0] = m.shapes[i, om2 > 0] / om2[om2 > 0]
    u = np.zeros(3 * structure.n_particles)
    u[structure.free_dofs] = m.shapes @ w * float(force_N)
    return structure.k_n_N_per_m * (structure.contact_matrix(sparse=True) @ u)[0::3]


def _warn_preload(structure, input_dof, peak_N: float) -> None:
    """Warn when the pulse's quasi-static force change exceeds a contact's preload."""
    dF = static_contact_force_change(structure, input_dof=input_dof, force_N=peak_N)
    F = structure.contact_forces_N
    ratio = np.abs(dF) / F
    c = int(np.argmax(ratio))
    if ratio[c] <= 1.0:
        return
    i, j = structure.contacts[c]
    effect = "opens" if dF[c] > 0 else "more than doubles its force"
    warnings.warn(
        f"the pulse's peak force {peak_N:.4g} N changes the normal force of contact {c} "
        f"(particles {i}–{j}) by {abs(dF[c]):.4g} N (quasi-static), {ratio[c]:.3g}× its "
        f"static preload {F[c]:.4g} N: the contact {effect} and the linearised contact "
        "model no longer holds; lower the pulse or raise the preload (contact_force_N or "
        "confining_stress_Pa)",
        ContactPreloadWarning,
        stacklevel=3,
    )


def _lost_modes(om: np.ndarray, g: np.ndarray, fs: float) -> np.ndarray:
    """Contributing modes whose resonance lies above ``fs / 2``."""
    live = _mt.live_modes(g)
    return live[om[live] / (2 * np.pi) > fs / 2]


def _warn_alias(om: np.ndarray, g: np.ndarray, fs: float, *,
                dropped_share: float | None = None) -> None:
    """Warn about the modes above Nyquist: aliased (modal) or dropped (FFT, with the peak
    of their own response as a share of the output's peak)."""
    lost = _lost_modes(om, g, fs)
    if not lost.size:
        return
    names = ", ".join(f"mode {r} ({om[r] / (2 * np.pi):.4g} Hz)" for r in lost)
    fix = f"raise fs above {om[lost].max() / np.pi:.4g} Hz to resolve them"
    if dropped_share is None:
        what = ("the samples are exact, but these modes ring faster than the record can "
                "show and appear aliased (at |f − k·fs|); " + fix)
    else:
        what = (f"method='fft' evaluates the response only up to fs/2 and drops their "
                f"ringing: their own response peaks at {100 * dropped_share:.3g} % of this "
                "output's peak (the FFT output's error is of that order); use "
                "method='modal' (exact samples, those modes aliased) or " + fix)
    warnings.warn(f"fs/2 = {fs / 2:.4g} Hz is below the resonance of {names}: {what}",
                  ResonanceAliasWarning, stacklevel=3)


def _dropped_share(om, c, g, fs, y, part) -> float | None:
    """Peak of the modes above ``fs / 2`` alone (``part(g_lost)``, their exact modal
    response) relative to the peak of the FFT output ``y``; None if there are none."""
    lost = _lost_modes(om, g, fs)
    if not lost.size:
        return None
    g_lost = np.zeros_like(g)
    g_lost[lost] = g[lost]
    peak = float(np.max(np.abs(y), initial=0.0))
    return float(np.max(np.abs(part(g_lost)))) / peak if peak > 0 else math.inf


def ringdown_samples(structure, *, fs: float, tol: float = 1e-8, input_dof=None,
                     output_dof=None) -> int:
    """Samples for the slowest contributing mode's envelope to decay by ``tol``.

    ``t = ln(1/tol) / min_r(c_r / 2)`` over modes with a non-zero contribution (all modes
    when no DOFs are given). Raises if such a mode is undamped.
    """
    fs = positive("fs", fs)
    m = structure.modes()
    c = m.damping_per_s
    om = m.omega_rad_s
    if input_dof is not None and output_dof is not None:
        g = m.shapes[_dof(structure, output_dof)] * m.shapes[_dof(structure, input_dof)]
        live = _mt.live_modes(g)
        c, om = c[live], om[live]
    if np.any(om == 0):
        raise ValueError("a zero (rigid or mechanism) mode never rings down (its displacement "
                         "drifts), so the FFT would wrap around — use method='modal'")
    if np.any(c <= 0):
        raise ValueError("an undamped mode never rings down; the FFT method needs damping in "
                         "every contributing mode — use method='modal'")
    return math.ceil(math.log(1.0 / tol) / (np.min(c) / 2.0) * fs)


def _fft_lengths(structure, n: int, fs: float, fft: FFTOptions, input_dof, output_dof, *,
                 end: int) -> int:
    """FFT length for a record of ``n`` samples whose input is zero from sample ``end`` on.

    ``"pad"``: the next fast length ≥ ``n`` + the ring-down (at most ``fft.max_samples``).
    ``"raise"``: the next fast length ≥ ``n``, if the record holds the ring-down after the
    input, ``n ≥ end + ring-down`` (``end = 0``, no input: nothing to ring down).
    """
    ring = ringdown_samples(structure, fs=fs, tol=fft.ringdown_tol, input_dof=input_dof,
                            output_dof=output_dof)
    from scipy.fft import next_fast_len

    if fft.wraparound == "raise":
        need = end + ring if end > 0 else 0
        if n < need:
            raise ValueError(
                f"FFTOptions(wraparound='raise'): the record of {n} samples is shorter than "
                f"the input ({end} samples) plus the response's ring-down ({ring} samples to "
                f"decay by ringdown_tol={fft.ringdown_tol:g}): the FFT would wrap around; "
                f"give at least {need} samples ({need / fs:.4g} s) or use "
                "FFTOptions(wraparound='pad')"
            )
        return next_fast_len(max(n, 1), real=True)  # an empty record: a 1-point FFT
    padded = next_fast_len(n + ring, real=True)
    if padded > fft.max_samples:
        raise ValueError(
            f"FFTOptions(wraparound='pad') would pad the record of {n} samples to {padded} "
            f"samples ({padded / fs:.4g} s, ~{padded * _FFT_BYTES_PER_SAMPLE / 2**30:.3g} GiB) "
            f"for the slowest mode to ring down, above max_samples={fft.max_samples}; use "
            "method='modal' "
            "(exact, no padding), raise FFTOptions(max_samples=...) or ringdown_tol, or add "
            "damping"
        )
    return padded


def _fft_response(structure, spectrum_fn, *, n, end, fs, input_dof, output_dof, quantity,
                  n_modes, fft: FFTOptions):
    """First ``n`` samples of irfft(spectrum · FRF) on a grid padded past the ring-down.

    ``spectrum_fn(N, f)`` gives the force's Fourier transform (N·s) on the rfft grid of
    length ``N``; the product with the FRF is the response's transform, ×fs for the DFT.
    The force is zero from sample ``end`` on (:func:`_fft_lengths`).
    """
    N = _fft_lengths(structure, n, fs, fft, input_dof, output_dof, end=end)
    f = np.fft.rfftfreq(N, d=1.0 / fs)
    H = frf(structure, f, input_dof=input_dof, output_dof=output_dof,
            kind=_KIND_OF[quantity], n_modes=n_modes)
    return np.fft.irfft(spectrum_fn(N, f) * H * fs, n=N)[:n]


def respond(
    structure,
    force_N,
    *,
    fs: float,
    input_dof,
    output_dof,
    quantity: Quantity = "displacement",
    method: Literal["modal", "fft"] = "modal",
    n_modes: int | None = None,
    fft: FFTOptions = FFTOptions(),
) -> np.ndarray:
    """Response at ``output_dof`` to the force history ``force_N`` applied at ``input_dof``.

    The structure is at rest at ``t = 0``; sample ``k`` is at ``t = k / fs``.

    Parameters
    ----------
    structure : models.grain.structures.Structure
    force_N : array_like
        Force samples (N).
    fs : float
        Sampling rate (Hz).
    input_dof, output_dof : int or (particle, axis)
    quantity : {"displacement", "velocity", "acceleration"}
        Output in m, m/s or m/s².
    method : {"modal", "fft"}
        ``"modal"``: closed-form (Duhamel) superposition by the exact discrete recursion of
        each damped modal oscillator for a force linear between samples — exact for a
        piecewise-linear force, any damping, any ``fs``. ``"fft"``: multiply the force's
        DFT by the FRF (the sampled force is then read as band-limited).
    n_modes : int, optional
        Keep the lowest ``n_modes`` modes (both methods).
    fft : FFTOptions
        FFT only: pad past the ring-down (default) or raise, ``FFTOptions(wraparound=...,
        ringdown_tol=...)``.

    Returns
    -------
    numpy.ndarray
        The response, same length as ``force_N``.

    Warns
    -----
    ResonanceAliasWarning
        When ``fs / 2`` lies below the frequency of a contributing mode (named): the
        modal samples stay exact (the mode appears aliased); the FFT drops the mode's
        ringing, and the warning gives the peak of its response relative to the output's.
    """
    x = finite_array("force_N", force_N, ndim=1)
    fs = positive("fs", fs)
    quantity = choice("quantity", quantity, _QUANTITIES)
    method = choice("method", method, ("modal", "fft"))
    fft = instance("fft", fft, FFTOptions)
    om, c, g, _, _ = _modal_terms(structure, input_dof, output_dof, n_modes)
    if method == "modal":
        _warn_alias(om, g, fs)
        return _mt.piecewise_linear(om, c, g, x, 1.0 / fs, quantity)
    n = x.size

    def spec(N, f):
        return np.fft.rfft(x, n=N) / fs

    nonzero = np.flatnonzero(x)
    end = int(nonzero[-1]) + 1 if nonzero.size else 0  # the force is 0 from sample `end` on
    y = _fft_response(structure, spec, n=n, end=end, fs=fs, input_dof=input_dof,
                      output_dof=output_dof, quantity=quantity, n_modes=n_modes, fft=fft)
    _warn_alias(om, g, fs, dropped_share=_dropped_share(
        om, c, g, fs, y, lambda gl: _mt.piecewise_linear(om, c, gl, x, 1.0 / fs, quantity)))
    return y


def half_sine_response(
    structure,
    *,
    pulse: HalfSinePulse,
    fs: float,
    n_samples: int,
    input_dof,
    output_dof,
    quantity: Quantity = "displacement",
    method: Literal["modal", "fft"] = "modal",
    n_modes: int | None = None,
    fft: FFTOptions = FFTOptions(),
) -> np.ndarray:
    """Response to the half-sine collision pulse ``F0 sin(π t / T)``, ``0 ≤ t ≤ T``.

    ``method="modal"`` is exact at the samples (the sine is generated by an augmented
    linear system, so each modal oscillator is advanced by exact matrix exponentials, and
    its free ring-down after ``T`` by its exact recursion). ``method="fft"`` multiplies
    the pulse's *analytic* spectrum (:func:`models.grain.excitation.half_sine_spectrum`) by the
    FRF on the DFT grid of the padded record; its error is the response's spectrum
    beyond ``fs / 2``.

    Parameters
    ----------
    structure : models.grain.structures.Structure
    pulse : HalfSinePulse
        Duration ``T`` and amplitude (peak force or impulse) of the pulse, which starts at
        ``t = 0``.
    fs : float
        Sampling rate (Hz).
    n_samples : int
        Record length.
    input_dof, output_dof, quantity, method, n_modes, fft
        As in :func:`respond`.

    Returns
    -------
    numpy.ndarray
        ``n_samples`` response samples at ``t = k / fs``.

    Warns
    -----
    ContactPreloadWarning
        When the pulse's peak force, applied statically, changes some contact's normal
        force by more than that contact's static preload
        (:func:`static_contact_force_change`): the linearised contacts no longer hold.
    ResonanceAliasWarning
        As in :func:`respond`.

    Examples
    --------
    >>> from models.grain.contact import GLASS, collision
    >>> from models.grain.structures import tetrahedron
    >>> c = collision(radius_m=1e-3, material=GLASS, speed_m_s=0.05)
    >>> x = half_sine_response(tetrahedron(contact_force_N=0.1),
    ...                        pulse=HalfSinePulse(c.duration_s, impulse_Ns=c.impulse_Ns),
    ...                        fs=2e6, n_samples=400, input_dof=(3, "z"), output_dof=(3, "z"))
    >>> x.shape
    (400,)
    """
    pulse = instance("pulse", pulse, HalfSinePulse)
    T, F0 = pulse.duration_s, pulse.peak_N
    fs = positive("fs", fs)
    n = positive_int("n_samples", n_samples)
    quantity = choice("quantity", quantity, _QUANTITIES)
    method = choice("method", method, ("modal", "fft"))
    fft = instance("fft", fft, FFTOptions)
    om, c, g, _, _ = _modal_terms(structure, input_dof, output_dof, n_modes)
    _warn_preload(structure, input_dof, F0)
    if method == "modal":
        _warn_alias(om, g, fs)
        return _mt.half_sine(om, c, g, F0, T, 1.0 / fs, n, quantity)

    def spec(N, f):
        return half_sine_spectrum(f, duration_s=T, peak_force_N=F0)

    y = _fft_response(structure, spec, n=n, end=math.ceil(T * fs), fs=fs, input_dof=input_dof,
                      output_dof=output_dof, quantity=quantity, n_modes=n_modes, fft=fft)
    _warn_alias(om, g, fs, dropped_share=_dropped_share(
        om, c, g, fs, y, lambda gl: _mt.half_sine(om, c, gl, F0, T, 1.0 / fs, n, quantity)))
    return y


def impulse_response(
    structure,
    *,
    fs: float,
    n_samples: int,
    input_dof,
    output_dof,
    quantity: Quantity = "displacement",
    n_modes: int | None = None,
) -> np.ndarray:
    """Response to a unit impulse (1 N·s Dirac) at ``t = 0``, sampled exactly.

    Displacement ``Σ φ_o φ_i h_r(t)``; velocity and acceleration are its derivatives for
    ``t > 0`` (the acceleration's Dirac part at ``t = 0`` is left out). Units m/(N·s),
    m/(N·s²), m/(N·s³).
    """
    fs = positive("fs", fs)
    n = positive_int("n_samples", n_samples)
    quantity = choice("quantity", quantity, _QUANTITIES)
    om, c, g, _, _ = _modal_terms(structure, input_dof, output_dof, n_modes)
    _warn_alias(om, g, fs)
    return _mt.impulse(om, c, g, 1.0 / fs, n, quantity)


# -- response spectra (Figs. 1b–c, 2b–c) -------------------------------------------------
def half_sine_response_spectrum(
    structure,
    freqs_Hz,
    *,
    pulse: HalfSinePulse,
    input_dof,
    output_dof,
    kind: Kind = "receptance",
    method: Literal["modal", "direct"] = "modal",
    n_modes: int | None = None,
) -> np.ndarray:
    """Spectrum ``H(f) F(f)`` of the response to the half-sine pulse (complex).

    ``F(f)`` is the analytic spectrum (N·s) of ``pulse`` (a :class:`HalfSinePulse`), so the
    result is in m·s (receptance), m (mobility) or m/s (accelerance). ``abs(...)`` of it is
    the paper's Fig. 1b / 2b. Other parameters as in :func:`frf`.
    """
    pulse = instance("pulse", pulse, HalfSinePulse)
    T, F0 = pulse.duration_s, pulse.peak_N
    H = frf(structure, freqs_Hz, input_dof=input_dof, output_dof=output_dof, kind=kind,
            method=method, n_modes=n_modes)
    return H * half_sine_spectrum(freqs_Hz, duration_s=T, peak_force_N=F0)


def force_response_spectrum(
    structure,
    force_N,
    *,
    fs: float,
    input_dof,
    output_dof,
    kind: Kind = "receptance",
    nfft: int | None = None,
    n_modes: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Spectrum of the response to a sampled force, e.g. friction (Fig. 1c / 2c).

    Returns ``(freqs_Hz, H(f) F(f))`` on the rfft grid of ``nfft`` (default the force's
    length), with ``F(f) = rfft(force_N) / fs`` (N·s).
    """
    x = finite_array("force_N", force_N, ndim=1)
    fs = positive("fs", fs)
    N = x.size if nfft is None else positive_int("nfft", nfft)
    f = np.fft.rfftfreq(N, d=1.0 / fs)
    H = frf(structure, f, input_dof=input_dof, output_dof=output_dof, kind=kind,
            n_modes=n_modes)
    return f, H * np.fft.rfft(x, n=N) / fs
