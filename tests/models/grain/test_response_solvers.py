"""The direct FRF solvers of ``models.grain.response`` against independent truths (fast).

``frf(..., method="direct")`` has three solvers: a batched dense solve (≤ 300 DOFs), a
sparse LU per frequency (> 300 DOFs, Rayleigh damping or ζ ≥ 0.45) and a preconditioned
iteration (> 300 DOFs, modal damping ζ < 0.45, ``_modal_damped_sparse``). They are checked
here against

* the closed form of a single free sphere (three uncoupled oscillators),
* the modal sum of a dense generalised eigen-decomposition ``eigh(K, M)`` done here (not
  ``Structure.modes()``), exact for the proportional damping used,
* reciprocity ``H_ij = H_ji`` (symmetric ``K``, ``M``, ``C``), and
* the power balance of harmonic motion: the power the force puts in, ``−½ ω Im H_ii``,
  is the power ``C`` dissipates, ``½ ω² xᴴ C x``,

on structures small enough for the whole file to run in a few seconds (mutation testing,
docs/mutation.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

import models.grain.response as response
from models.grain.response import frf
from models.grain.structures import ModalDamping, RayleighDamping, force_chain, tetrahedron

RAYLEIGH = RayleighDamping(alpha_per_s=300.0, beta_s=3e-8)
#: > 300 DOFs (103 particles, 101 free: 303 DOFs), the sparse solvers' side of the switch
LONG = force_chain(103, contact_force_N=0.1, geometry="zigzag")
SMALL = force_chain(8, contact_force_N=0.1, geometry="zigzag")  # 18 DOFs, dense batch


def _modal_sum(s, f_Hz, force):
    """``Σ_r φ_r (φ_rᵀ f) / (ω_r² − ω² + i ω c_r)`` from ``scipy.linalg.eigh(K, M)``.

    Shape ``(f.size, n_dof)``. ``c_r = 2 ζ ω_r`` (modal) or ``α + β ω_r²`` (Rayleigh):
    both dampings are diagonal in the undamped modes, so the sum is the exact receptance.
    """
    lam, phi = scipy.linalg.eigh(s.K, s.M)  # mass-normalised: φᵀ M φ = I
    om = np.sqrt(np.clip(lam, 0.0, None))
    d = s.damping
    c = (2.0 * d.zeta * om if isinstance(d, ModalDamping)
         else d.alpha_per_s + d.beta_s * om**2)
    w = 2.0 * np.pi * np.asarray(f_Hz, dtype=float)[:, None]
    q = phi.T @ force
    return (q / (om**2 - w**2 + 1j * w * c)) @ phi.T


def _unit(s, dof):
    e = np.zeros(s.n_dof)
    e[s.dof(*dof)] = 1.0
    return e


def _rowwise_error(H, ref):
    """Largest ``max_k |H_k − ref_k| / max_k |ref_k|`` over the frequency rows."""
    return float(np.max(np.max(np.abs(H - ref), axis=1) / np.max(np.abs(ref), axis=1)))


@pytest.mark.parametrize("damping", [ModalDamping(0.05), RAYLEIGH])
def test_one_free_sphere_is_three_closed_form_oscillators(damping):
    # the free sphere of the tetrahedron: ω_z² = (2 k_n + k_t)/m and ω_xy² = (k_n + 5 k_t)/(2m)
    # (three contacts at 120°, so K is diagonal); each axis is the oscillator
    # x/f = 1 / (m (ω_r² − ω² + i ω c_r)), and a force on z moves neither x nor y
    s = tetrahedron(contact_force_N=0.1, damping=damping)
    m = s.masses_kg[3]
    kn, kt = s.k_n_N_per_m[0], s.k_t_N_per_m[0]
    wz, wxy = math.sqrt((2 * kn + kt) / m), math.sqrt((kn + 5 * kt) / (2 * m))
    f = np.concatenate([[0.0], np.linspace(0.2, 2.0, 10) * wz / (2 * np.pi)])
    w = 2 * np.pi * f
    for axis, wr in (("z", wz), ("x", wxy), ("y", wxy)):
        c = (2 * damping.zeta * wr if isinstance(damping, ModalDamping)
             else damping.alpha_per_s + damping.beta_s * wr**2)
        closed = 1.0 / (m * (wr**2 - w**2 + 1j * w * c))
        H = frf(s, f, input_dof=(3, axis), output_dof=None, method="direct")
        assert H.shape == (f.size, 3)
        a = "xyz".index(axis)
        # 1e-12: a 3×3 solve against the closed form (round-off; measured ≤ 5e-15)
        np.testing.assert_allclose(H[:, a], closed, rtol=1e-12)
        others = np.delete(H, a, axis=1)
        # 1e-12 of the peak: the off-diagonal stiffness is a round-off of the 120° sum
        # (measured ≤ 3e-15)
        assert np.max(np.abs(others)) <= 1e-12 * np.max(np.abs(closed))
        one = frf(s, f, input_dof=(3, axis), output_dof=(3, axis), method="direct")
        np.testing.assert_allclose(one, closed, rtol=1e-12)  # as above


@pytest.mark.parametrize("damping", [ModalDamping(0.02), RAYLEIGH])
def test_dense_batch_equals_the_eigen_decomposition_across_batches(damping):
    # 2100 frequencies on 18 DOFs: more than one batch of _DIRECT_CHUNK = 2048 solves
    s = SMALL.with_damping(damping)
    f = np.linspace(0.0, 3e5, 2100)
    d = np.array([0.3, -0.5, 0.8])
    force = np.zeros(s.n_dof)
    force[[s.dof(3, a) for a in "xyz"]] = d
    ref = _modal_sum(s, f, force)
    H = frf(s, f, input_dof=(3, d), output_dof=None, method="direct")
    assert H.shape == (f.size, s.n_dof)
    # 1e-10 of each frequency's peak: an 18-DOF solve vs an eigen-decomposition, both exact
    # for proportional damping; round-off cond(Z) ≲ 1/ζ · cond(K) ~ 1e4 · 1e-16 (measured
    # ≤ 3e-13)
    assert _rowwise_error(H, ref) <= 1e-10
    o = s.dof(5, "z")
    one = frf(s, f, input_dof=(3, d), output_dof=(5, "z"), method="direct")
    assert one.shape == f.shape
    assert np.max(np.abs(one - ref[:, o])) <= 1e-10 * np.max(np.abs(ref[:, o]))  # as above


def test_dense_batch_of_a_mid_size_structure():
    # 93 DOFs (31 free particles): from 91 DOFs on the batch is bounded by memory,
    # 2**24 // n² = 1939 frequencies (< _DIRECT_CHUNK), an integer block size
    s = force_chain(33, contact_force_N=0.1, geometry="zigzag", damping=RAYLEIGH)
    assert 90 < s.n_dof <= 300
    f = np.array([0.0, 2e4, 9e4])
    e = _unit(s, (10, "z"))
    # 1e-10 of each frequency's peak, as for the 18-DOF batch (measured 8e-14)
    assert _rowwise_error(frf(s, f, input_dof=(10, "z"), output_dof=None, method="direct"),
                          _modal_sum(s, f, e)) <= 1e-10


@pytest.mark.parametrize("s", [SMALL.with_damping(RAYLEIGH), LONG.with_damping(RAYLEIGH),
                               LONG.with_damping(ModalDamping(0.02))],
                         ids=["dense", "sparse-lu", "iterative"])
def test_direct_solve_is_reciprocal(s):
    # Maxwell–Betti: K, M and C are symmetric, so the response at j to a unit force at i is
    # the response at i to a unit force at j, at every frequency
    f = np.array([0.0, 4e3, 3e4, 9e4])
    i, j = (3, "x"), (5, "z")
    Hi = frf(s, f, input_dof=i, output_dof=None, method="direct")
    Hj = frf(s, f, input_dof=j, output_dof=None, method="direct")
    a, b = Hi[:, s.dof(*j)], Hj[:, s.dof(*i)]
    # 1e-10 of the peak: two solves (or converged iterations) of one symmetric system
    # (measured ≤ 6e-14)
    assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(a))
    assert np.max(np.abs(a)) > 0  # the two DOFs are coupled: a non-trivial comparison


@pytest.mark.parametrize("s", [SMALL.with_damping(ModalDamping(0.02)),
                               LONG.with_damping(RAYLEIGH),
                               LONG.with_damping(ModalDamping(0.3))],
                         ids=["dense", "sparse-lu", "iterative"])
def test_power_in_equals_power_dissipated(s):
    # harmonic force F e^{iωt} at DOF i, motion X = H F: the force's mean power ½ Re(F̄ iω X_i)
    # = −½ ω Im H_ii (F = 1) is dissipated by the damping, ½ ω² Xᴴ C X; an error in the
    # damping term, its sign or the mass term breaks the balance
    f = np.array([2e3, 2.5e4, 8e4])
    w = 2 * np.pi * f
    i = s.dof(4, "z")
    H = frf(s, f, input_dof=(4, "z"), output_dof=None, method="direct")
    p_in = -0.5 * w * H[:, i].imag
    p_out = 0.5 * w**2 * np.einsum("ki,ij,kj->k", H.conj(), s.C, H).real
    # 1e-9: round-off of the solve and of the quadratic form (measured ≤ 7e-14)
    np.testing.assert_allclose(p_in, p_out, rtol=1e-9)
    assert np.all(p_in > 0)


@pytest.mark.parametrize("damping", [RAYLEIGH, ModalDamping(0.5)],
                         ids=["rayleigh", "modal-above-the-iteration"])
def test_sparse_lu_equals_the_eigen_decomposition(damping):
    # > 300 DOFs with Rayleigh damping, or modal damping at ζ ≥ 0.45 (its dense C solved as
    # it is): one sparse LU of K − ω²M + iωC per frequency
    s = LONG.with_damping(damping)
    assert s.n_dof > 300
    f = np.array([0.0, 2.5e4, 4e5])
    e = _unit(s, (10, "z"))
    ref = _modal_sum(s, f, e)
    H = frf(s, f, input_dof=(10, "z"), output_dof=None, method="direct")
    assert H.shape == (f.size, s.n_dof)
    # 1e-9 of each frequency's peak: a 303-DOF LU vs an eigen-decomposition, both exact;
    # round-off cond(K) ~ 1e5 · 1e-16 (measured 2e-13, at 0 Hz)
    assert _rowwise_error(H, ref) <= 1e-9
    one = frf(s, f, input_dof=(10, "z"), output_dof=(50, "x"), method="direct")
    o = s.dof(50, "x")
    assert one.shape == f.shape
    err = np.abs(one - ref[:, o]) / np.max(np.abs(ref), axis=1)
    assert np.max(err) <= 1e-9  # as above, relative to each frequency's peak over all DOFs


@pytest.mark.parametrize(("zeta", "n_low"), [(0.01, 66), (0.3, 2)])
def test_iteration_equals_the_eigen_decomposition(zeta, n_low):
    # > 300 DOFs, modal damping ζ < 0.45: the preconditioned iteration, 64 frequencies a
    # block (ζ = 0.01: 68 frequencies, two blocks). From 0 Hz (the slowest contraction,
    # 2ζ/√(1+4ζ²) per step) to far above the highest mode (fast): at ζ = 0.3 a stop on the
    # first converged frequency, or on the 1e-9 stall guard alone, leaves an error in the
    # others
    s = LONG.with_damping(ModalDamping(zeta))
    top = s.modes().frequencies_Hz[-1]
    f = np.concatenate([np.linspace(0.0, 1.2 * top, n_low), [3 * top, 10 * top]])
    e = _unit(s, (10, "z"))
    ref = _modal_sum(s, f, e)
    H = frf(s, f, input_dof=(10, "z"), output_dof=None, method="direct")
    assert H.shape == (f.size, s.n_dof)
    # 1e-11 of each frequency's peak: the iteration stops at steps ≤ 1e-14 of ‖x‖ (or at
    # the round-off floor), measured ≤ 7e-13; a stop at a 1e-9 step leaves ~2ζ/(1−2ζ)·1e-9
    assert _rowwise_error(H, ref) <= 1e-11
    if zeta > 0.1:
        one = frf(s, f, input_dof=(10, "z"), output_dof=(50, "x"), method="direct")
        o = s.dof(50, "x")
        assert one.shape == f.shape
        # as above, relative to each frequency's peak over all DOFs
        err = np.abs(one - ref[:, o]) / np.max(np.abs(ref), axis=1)
        assert np.max(err) <= 1e-11


def test_iteration_stops_at_the_round_off_floor_of_a_longer_chain():
    # 894 DOFs (300 particles), ζ = 0.01: the steps level off at ~2e-14 to 1e-13 of ‖x‖,
    # above the 1e-14 target, at 0 Hz and 1 kHz; the stall guard (a step ≥ 0.95 of the
    # previous one, ≤ 1e-9) stops there instead of running into the 400-step limit
    s = force_chain(300, contact_force_N=0.1, geometry="zigzag", damping=ModalDamping(0.01))
    f = np.array([0.0, 1e3, 3e4])
    e = _unit(s, (10, "z"))
    H = frf(s, f, input_dof=(10, "z"), output_dof=None, method="direct")
    # 1e-11 of each frequency's peak: round-off of an 894-DOF solve (measured 8e-13)
    assert _rowwise_error(H, _modal_sum(s, f, e)) <= 1e-11


def test_long_chains_answer_no_frequency_with_an_empty_array():
    for d in (RAYLEIGH, ModalDamping(0.01), ModalDamping(0.5)):
        s = LONG.with_damping(d)
        H = frf(s, [], input_dof=(10, "z"), output_dof=None, method="direct")
        assert H.shape == (0, s.n_dof)
        assert H.dtype == complex
        assert frf(s, [], input_dof=(10, "z"), output_dof=(50, "x"),
                   method="direct").shape == (0,)


def test_iteration_names_its_limit_when_it_does_not_converge(monkeypatch):
    # one step cannot converge (its first step changes x by ~2ζ of its norm), so with the
    # limit lowered to 1 the guard (unreachable at the real limit of 400) raises
    monkeypatch.setattr(response, "_ITERATIONS_MAX", 1)
    s = LONG.with_damping(ModalDamping(0.3))
    with pytest.raises(ValueError, match=r"^the direct solve with ModalDamping\(0\.3\) did not "
                       r"converge in 1 iterations; use method='modal' \(exact for proportional "
                       r"damping\)$"):
        frf(s, [1e3], input_dof=(10, "z"), output_dof=None, method="direct")
