"""Gaps found by mutation testing of ``models.grain.structures`` (docs/mutation.md).

Every test checks a closed form worked here (Hertz, the sphere volume, the tetrahedron and
chain geometry), a naive reference written in the test, or the exact text of a message.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from models.grain.contact import GLASS, Material, contact_modulus, shear_contact_modulus
from models.grain.structures import (
    ModalDamping,
    RayleighDamping,
    Structure,
    ZigZag,
    chain_positions,
    force_chain,
    load_from_stress,
    paper_force_chain,
    paper_tetrahedron,
    tetrahedron,
)

R = 1e-3
STEEL = Material(E_Pa=200e9, nu=0.3, density_kg_m3=7800.0)


def _hertz_kn(F, R_eff, E_eff):
    """k_n = (6 E*² R* F)^{1/3}, written out independently of models.grain.contact."""
    return (6.0 * E_eff**2 * R_eff * F) ** (1.0 / 3.0)


def _mindlin_kt(F, R_eff, E_eff, G_eff):
    """k_t = 8 G* a with the Hertz radius a = (3 F R* / (4 E*))^{1/3}."""
    return 8.0 * G_eff * (3.0 * F * R_eff / (4.0 * E_eff)) ** (1.0 / 3.0)


def _e_eff(mat):
    """E* = E / (2 (1 − ν²)) for two spheres of the same material."""
    return mat.E_Pa / (2.0 * (1.0 - mat.nu**2))


def _g_eff(mat):
    """G* = G / (2 (2 − ν)) for two spheres of the same material, G = E / (2 (1 + ν))."""
    return mat.E_Pa / (2.0 * (1.0 + mat.nu)) / (2.0 * (2.0 - mat.nu))


def _free_structure(**kw):
    """Two particles, the first fixed, one contact along z (the smallest valid structure)."""
    args = dict(positions_m=[[0, 0, 0], [0, 0, 2e-3]], radii_m=[R, R], masses_kg=[1.0, 2.0],
                contacts=[[0, 1]], normals=[[0, 0, 1.0]], fixed=[True, False],
                contact_forces_N=[0.1], k_n_N_per_m=[10.0], k_t_N_per_m=[3.0])
    args.update(kw)
    return Structure(**args)


# -- damping models ------------------------------------------------------------------------
def test_damping_models_closed_forms_and_defaults():
    w = np.array([0.0, 1.0, 1e5])
    # c_r = 2 ζ ω and α + β ω²: two or three float operations (rtol 1e-15)
    np.testing.assert_allclose(ModalDamping(0.03).modal_damping_per_s(w), 0.06 * w,
                               rtol=1e-15)
    np.testing.assert_allclose(RayleighDamping(2.0, 3e-9).modal_damping_per_s(w),
                               2.0 + 3e-9 * w**2, rtol=1e-15)
    assert ModalDamping().zeta == 0.01
    assert RayleighDamping().alpha_per_s == 0.0
    assert RayleighDamping().beta_s == 0.0
    ModalDamping(0.0)  # zero is allowed: an undamped structure
    RayleighDamping(0.0, 0.0)
    with pytest.raises(ValueError, match=r"^alpha_per_s must be finite and ≥ 0, got -1"):
        RayleighDamping(alpha_per_s=-1.0)
    with pytest.raises(ValueError, match=r"^beta_s must be finite and ≥ 0, got -1"):
        RayleighDamping(beta_s=-1.0)
    with pytest.raises(ValueError, match=r"^zeta must be finite and ≥ 0, got -0.5"):
        ModalDamping(-0.5)


def test_default_damping_of_every_builder_is_one_percent_modal():
    for s in (tetrahedron(contact_force_N=0.1), force_chain(4, contact_force_N=0.1),
              _free_structure()):
        assert s.damping == ModalDamping(0.01)
        # the modes carry that ratio (1e-14: a product and a division)
        np.testing.assert_allclose(s.modes().zeta, 0.01, rtol=1e-14)
    s = Structure.from_contacts([[0, 0, 0], [0, 0, 2e-3]], [(0, 1)], radii_m=R,
                                material=GLASS, contact_forces_N=0.1, fixed=[True, False])
    assert s.damping == ModalDamping(0.01)


# -- Structure validation ------------------------------------------------------------------
def test_structure_validation_messages():
    with pytest.raises(ValueError, match=re.escape(
            "radii_m must have one entry per particle (2), got shape (3,)")):
        _free_structure(radii_m=[R, R, R])
    with pytest.raises(ValueError, match=re.escape(
            "masses_kg must have one entry per particle (2), got shape (1,)")):
        _free_structure(masses_kg=[1.0])
    with pytest.raises(ValueError, match=re.escape(
            "fixed must have one entry per particle (2), got shape (3,)")):
        _free_structure(fixed=[True, False, False])
    for name, bad in (("normals", [[0, 0, 1.0], [0, 0, 1.0]]),
                      ("contact_forces_N", [0.1, 0.2]), ("k_n_N_per_m", [1.0, 2.0]),
                      ("k_t_N_per_m", [1.0, 2.0])):
        shape = "(2, 3)" if name == "normals" else "(2,)"
        with pytest.raises(ValueError, match=re.escape(
                f"{name} must have one entry per contact (1), got shape {shape}")):
            _free_structure(**{name: bad})
    with pytest.raises(ValueError, match=re.escape("contacts must index particles 0..1, got 0..2")):
        _free_structure(contacts=[[0, 2]])
    with pytest.raises(ValueError,
                       match=re.escape("contacts must index particles 0..1, got -1..1")):
        _free_structure(contacts=[[-1, 1]])
    _free_structure(contacts=[[0, 1]])  # the edges 0 and n − 1 are valid
    with pytest.raises(ValueError, match=r"^masses_kg must be > 0, got 0\.0"):
        _free_structure(masses_kg=[1.0, 0.0])
    with pytest.raises(ValueError, match=r"^masses_kg must be > 0, got -2\.0"):
        _free_structure(masses_kg=[-2.0, 1.0])
    with pytest.raises(ValueError, match=r"^contact stiffnesses must be ≥ 0$"):
        _free_structure(k_n_N_per_m=[-1.0])
    with pytest.raises(ValueError, match=r"^contact stiffnesses must be ≥ 0$"):
        _free_structure(k_t_N_per_m=[-1.0])
    _free_structure(k_n_N_per_m=[0.0], k_t_N_per_m=[0.0])  # zero stiffness is allowed
    with pytest.raises(ValueError, match=r"^normals must be unit vectors$"):
        _free_structure(normals=[[0, 0, 1.0 + 1e-9]])
    with pytest.raises(ValueError, match=r"^every particle is fixed: the structure has no "
                                         r"degree of freedom$"):
        _free_structure(fixed=[True, True])
    # a structure with no contact is valid (the index check is skipped)
    s = Structure([[0, 0, 0.0]], [R], [1.0], np.zeros((0, 2)), np.zeros((0, 3)), [False],
                  [], [], [])
    assert s.contacts.shape == (0, 2)
    assert s.n_dof == 3


def test_stored_arrays_are_typed_shaped_read_only_copies():
    pos = np.array([0, 0, 0, 0, 0, 2e-3])  # flat: reshaped to (n, 3)
    s = _free_structure(positions_m=pos, contacts=[0, 1], fixed=[1, 0],
                        k_n_N_per_m=[[10]], masses_kg=[1, 2])
    assert s.positions_m.shape == (2, 3)
    assert s.contacts.shape == (1, 2)
    assert s.contacts.dtype == np.int64
    assert s.fixed.dtype == bool
    assert s.k_n_N_per_m.shape == (1,)
    for name in ("radii_m", "masses_kg", "contact_forces_N", "k_n_N_per_m", "k_t_N_per_m",
                 "positions_m", "normals"):
        assert getattr(s, name).dtype == np.float64, name
    for name in ("positions_m", "radii_m", "masses_kg", "contacts", "normals", "fixed",
                 "contact_forces_N", "k_n_N_per_m", "k_t_N_per_m"):
        assert not getattr(s, name).flags.writeable, name
    pos[5] = 1.0
    assert s.positions_m[1, 2] == 2e-3  # a copy, not a view of the caller's array


# -- from_contacts -------------------------------------------------------------------------
def test_from_contacts_unequal_spheres_against_hertz_by_hand():
    # particle 0 (R0 = 1 mm) fixed, particle 1 (R1 = 2 mm) free, touching along x
    R0, R1, F = 1e-3, 2e-3, 0.3
    s = Structure.from_contacts([[0, 0, 0], [R0 + R1, 0, 0]], [(0, 1)], radii_m=[R0, R1],
                                material=STEEL, contact_forces_N=F, fixed=[True, False])
    R_eff = R0 * R1 / (R0 + R1)
    kn = _hertz_kn(F, R_eff, _e_eff(STEEL))
    kt = _mindlin_kt(F, R_eff, _e_eff(STEEL), _g_eff(STEEL))
    # 1e-13: cube roots and a few products in float64
    np.testing.assert_allclose(s.k_n_N_per_m, [kn], rtol=1e-13)
    np.testing.assert_allclose(s.k_t_N_per_m, [kt], rtol=1e-13)
    # masses default to ρ 4/3 π R³ per particle (1e-14: a few products)
    np.testing.assert_allclose(s.masses_kg, 7800.0 * 4 / 3 * math.pi * np.array([R0, R1]) ** 3,
                               rtol=1e-14)
    np.testing.assert_array_equal(s.normals, [[1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(s.contact_forces_N, [F])
    np.testing.assert_array_equal(s.radii_m, [R0, R1])
    # one free sphere on one spring along x: ω² = k_n/m (axial), k_t/m twice (1e-12: 3x3 eigh)
    m1 = s.masses_kg[1]
    np.testing.assert_allclose(s.modes().omega_rad_s ** 2, np.sort([kt / m1, kt / m1, kn / m1]),
                               rtol=1e-12)


def test_from_contacts_explicit_masses_and_no_tangential_stiffness():
    s = Structure.from_contacts([[0, 0, 0], [0, 2e-3, 0]], [(1, 0)], radii_m=R, material=GLASS,
                                contact_forces_N=0.1, fixed=[True, False], masses_kg=[3.0, 5.0],
                                tangential="none", damping=RayleighDamping(1.0, 0.0))
    np.testing.assert_array_equal(s.masses_kg, [3.0, 5.0])
    np.testing.assert_array_equal(s.k_t_N_per_m, [0.0])
    np.testing.assert_array_equal(s.normals, [[0.0, -1.0, 0.0]])  # from particle 1 to 0
    assert s.damping == RayleighDamping(1.0, 0.0)
    # broadcast scalar mass
    s2 = Structure.from_contacts([[0, 0, 0], [0, 2e-3, 0]], [(1, 0)], radii_m=R, material=GLASS,
                                 contact_forces_N=0.1, fixed=[True, False], masses_kg=4.0)
    np.testing.assert_array_equal(s2.masses_kg, [4.0, 4.0])
    with pytest.raises(ValueError, match=r"^two contacting particles share a position$"):
        Structure.from_contacts([[0, 0, 0], [0, 0, 0]], [(0, 1)], radii_m=R, material=GLASS,
                                contact_forces_N=0.1, fixed=[True, False])
    with pytest.raises(ValueError, match="Unknown tangential 'slip'"):
        Structure.from_contacts([[0, 0, 0], [0, 0, 2e-3]], [(0, 1)], radii_m=R, material=GLASS,
                                contact_forces_N=0.1, fixed=[True, False], tangential="slip")


def test_contact_indices_given_as_floats_are_stored_as_integers():
    # integer-valued float indices (e.g. read from a text file) index particles as ints
    pos = [[0, 0, 0], [0, 0, 2e-3]]
    a = Structure.from_contacts(pos, [(0, 1)], radii_m=R, material=GLASS,
                                contact_forces_N=0.1, fixed=[True, False])
    b = Structure.from_contacts(pos, np.array([[0.0, 1.0]]), radii_m=R, material=GLASS,
                                contact_forces_N=0.1, fixed=[True, False])
    assert b.contacts.dtype == np.int64
    np.testing.assert_array_equal(b.K, a.K)
    s = _free_structure(contacts=np.array([[0.0, 1.0]]))
    assert s.contacts.dtype == np.int64
    np.testing.assert_array_equal(s.K, _free_structure().K)


def test_hertz_validity_is_judged_against_the_smaller_sphere_radius():
    import warnings

    from models.grain.contact import HertzValidityWarning

    def force_for(a_over_R, R_small, R_eff):  # a = (3 F R* / (4 E*))^{1/3}, solved for F
        return (a_over_R * R_small) ** 3 * 4 * _e_eff(GLASS) / (3 * R_eff)

    # equal spheres R: R* = R/2; a = 7 % of R is valid (it is 14 % of R*)
    F = force_for(0.07, R, R / 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tetrahedron(contact_force_N=F)
        force_chain(4, contact_force_N=F)
    with pytest.warns(HertzValidityWarning, match=r"is 11\.0 % of the radius 0\.001 m"):
        tetrahedron(contact_force_N=force_for(0.11, R, R / 2))
    # unequal spheres 1 mm and 3 mm: the reference is the smaller one
    R1, R2 = 1e-3, 3e-3
    R_eff = R1 * R2 / (R1 + R2)
    pos = [[0, 0, 0], [0, 0, R1 + R2]]
    kw = dict(radii_m=[R1, R2], material=GLASS, fixed=[True, False])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Structure.from_contacts(pos, [(0, 1)], contact_forces_N=force_for(0.09, R1, R_eff), **kw)
    with pytest.warns(HertzValidityWarning, match=r"of the radius 0\.001 m"):
        Structure.from_contacts(pos, [(0, 1)], contact_forces_N=force_for(0.12, R1, R_eff), **kw)


def test_a_last_particle_without_contacts_keeps_its_columns():
    # particle 2 is free and touches nothing: H still has 3 columns per particle, and its
    # three DOFs are zero modes (no stiffness); particle 0 fixed, 1 on a spring to it
    s = _free_structure(positions_m=[[0, 0, 0], [0, 0, 2e-3], [0, 0, 5e-3]],
                        radii_m=[R] * 3, masses_kg=[1.0, 2.0, 4.0],
                        fixed=[True, False, False])
    assert s.H.shape == (3, 9)
    assert s.contact_matrix(sparse=True).shape == (3, 9)
    np.testing.assert_array_equal(s.K[3:, :], 0.0)
    assert s.modes().n_zero == 3
    # the spring's particle: ω² = k_t/m twice, k_n/m (1e-12: 6x6 eigh)
    np.testing.assert_allclose(s.modes().omega_rad_s[3:] ** 2, [1.5, 1.5, 5.0], rtol=1e-12)


def test_zigzag_stores_its_angles_as_floats():
    z = ZigZag(angle_deg=45, twist_deg=np.int64(90))
    assert type(z.angle_deg) is float
    assert type(z.twist_deg) is float
    assert z == ZigZag(45.0, 90.0)


def test_explicit_centres_anywhere_and_of_any_number_type():
    # the kinked chain of the test above, moved away from the origin: the same forces
    pos = np.array([[0, 0, 0], [2e-3, 0, 0], [2e-3 + 2e-3 * 0.6, 2e-3 * 0.8, 0],
                    [4e-3 + 2e-3 * 0.6, 2e-3 * 0.8, 0]])
    at0 = force_chain(4, confining_stress_Pa=1e3, geometry=pos)
    moved = force_chain(4, confining_stress_Pa=1e3, geometry=np.add(pos, [0.1, -0.2, 0.3]))
    # 1e-12: moving the centres by 0.1 m costs ~ε·0.1/2e-3 ≈ 1e-14 of each bond vector
    np.testing.assert_allclose(moved.contact_forces_N, at0.contact_forces_N, rtol=1e-12)
    # integer centres (here metres, spheres of radius 1 m): W / |cos| as for floats
    ints = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [4, 2, 0]])
    s = force_chain(4, radius_m=1.0, confining_stress_Pa=1.0, geometry=ints,
                    material=Material(E_Pa=1e15, nu=0.2, density_kg_m3=1.0))
    c = 4 / math.hypot(4, 2)  # the two x bonds; the y bond at cos = 2 / √20
    np.testing.assert_allclose(s.contact_forces_N, 4.0 / np.array([c, 2 / math.hypot(4, 2), c]),
                               rtol=1e-14)


def test_with_damping_is_a_copy_with_fresh_modes():
    s = force_chain(5, contact_force_N=0.1)
    c1 = s.modes().damping_per_s.copy()
    s2 = s.with_damping(ModalDamping(0.05))
    assert s.damping == ModalDamping(0.01)
    assert s2.damping == ModalDamping(0.05)
    np.testing.assert_allclose(s2.modes().damping_per_s, 5 * c1, rtol=1e-12)  # ζ ratio 5
    np.testing.assert_array_equal(s2.K, s.K)


# -- degrees of freedom --------------------------------------------------------------------
def test_dofs_and_their_errors():
    s = force_chain(5, contact_force_N=0.1)  # particles 1, 2, 3 free
    assert s.n_particles == 5
    np.testing.assert_array_equal(s.free_particles, [1, 2, 3])
    np.testing.assert_array_equal(s.free_dofs, np.arange(3, 12))
    assert s.n_dof == 9
    assert s.dof(1, "x") == 0
    assert s.dof(2, "y") == 4
    assert s.dof(3, "z") == 8
    assert s.dof(3, 1) == 7
    assert s.dof(np.int64(2), 0) == 3
    with pytest.raises(ValueError, match=re.escape(
            "axis must be 0, 1, 2 or 'x', 'y', 'z', got 'w'")):
        s.dof(1, "w")
    with pytest.raises(ValueError, match=re.escape("axis must be 0, 1, 2 or 'x', 'y', 'z', got 3")):
        s.dof(1, 3)
    with pytest.raises(ValueError, match=re.escape("particle must lie in 0..4, got 5")):
        s.dof(5, "x")
    with pytest.raises(ValueError, match=re.escape("particle must lie in 0..4, got -1")):
        s.dof(-1, "x")
    with pytest.raises(ValueError, match=re.escape(
            "particle 4 is fixed and has no degree of freedom; free: [1, 2, 3]")):
        s.dof(4, "z")


# -- matrices ------------------------------------------------------------------------------
def test_contact_matrix_is_the_relative_displacement_in_the_contact_frame():
    s = force_chain(6, contact_force_N=0.1, geometry=ZigZag(angle_deg=40.0, twist_deg=70.0))
    rng = np.random.default_rng(7)
    u = rng.standard_normal(3 * s.n_particles)
    Hu = s.H @ u
    Hs = s.contact_matrix(sparse=True)
    assert Hs.shape == (3 * 5, 3 * 6)
    np.testing.assert_array_equal(Hs.toarray(), s.H)
    for c, (i, j) in enumerate(s.contacts):
        du = u[3 * j:3 * j + 3] - u[3 * i:3 * i + 3]
        blk = Hu[3 * c:3 * c + 3]
        # 1e-14: dot products of unit vectors with O(1) numbers
        assert blk[0] == pytest.approx(s.normals[c] @ du, abs=1e-14)
        # the frame is orthonormal: the block keeps the length of u_j − u_i
        assert np.linalg.norm(blk) == pytest.approx(np.linalg.norm(du), rel=1e-14)
    # contact stiffness diagonal (k_n, k_t, k_t) per contact
    np.testing.assert_array_equal(s.contact_stiffness().reshape(-1, 3),
                                  np.stack([s.k_n_N_per_m, s.k_t_N_per_m, s.k_t_N_per_m], 1))


def test_tangent_frames_are_right_handed_for_normals_along_every_axis():
    from models.grain.structures import _tangents

    h = math.sqrt(0.5)  # diagonals: a helper vector along one of them would be parallel
    n = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.0, 0, 0],
                  [0.95, math.sqrt(1 - 0.95**2), 0], [0.85, 0, math.sqrt(1 - 0.85**2)],
                  [h, h, 0], [h, 0, h], [0, h, h], [-h, h, 0]])
    t1, t2 = _tangents(n)
    for a, b, c in zip(n, t1, t2, strict=True):
        Q = np.stack([a, b, c])
        # 1e-15: products of unit vectors
        np.testing.assert_allclose(Q @ Q.T, np.eye(3), atol=1e-15)
        assert np.linalg.det(Q) == pytest.approx(1.0, abs=1e-15)


def test_stiffness_sparse_copy_mass_and_rayleigh_damping_matrices():
    d = RayleighDamping(alpha_per_s=30.0, beta_s=2e-8)
    s = force_chain(5, contact_force_N=0.1, geometry="zigzag", damping=d)
    K = s.stiffness_matrix(sparse=True)
    assert K.format == "csr"
    K[0, 0] = 12345.0  # a copy: the cached matrix is not changed
    assert s.K[0, 0] != 12345.0
    np.testing.assert_array_equal(s.stiffness_matrix(), s.K)
    m = GLASS.sphere_mass_kg(R)
    np.testing.assert_array_equal(s.mass_vector, np.full(9, m))
    np.testing.assert_array_equal(s.M, np.diag(np.full(9, m)))
    # C = α M + β K exactly (elementwise products)
    np.testing.assert_array_equal(s.C, 30.0 * s.M + 2e-8 * s.K)


def test_mass_vector_follows_the_free_particles_masses():
    s = _free_structure(positions_m=[[0, 0, 0], [0, 0, 2e-3], [0, 0, 4e-3]],
                        radii_m=[R] * 3, masses_kg=[1.0, 2.0, 3.0], contacts=[[0, 1], [1, 2]],
                        normals=[[0, 0, 1.0]] * 2, fixed=[False, True, False],
                        contact_forces_N=[0.1] * 2, k_n_N_per_m=[10.0] * 2,
                        k_t_N_per_m=[3.0] * 2)
    np.testing.assert_array_equal(s.mass_vector, [1, 1, 1, 3, 3, 3])
    np.testing.assert_array_equal(s.free_dofs, [0, 1, 2, 6, 7, 8])
    # two free particles each on one spring to the fixed middle: ω² = k/m per particle
    np.testing.assert_allclose(np.sort(s.modes().omega_rad_s ** 2),
                               np.sort([3 / 1, 3 / 1, 10 / 1, 1, 1, 10 / 3]), rtol=1e-12)


def test_modal_damping_matrix_has_the_ratio_in_every_mode():
    s = force_chain(5, contact_force_N=0.1, geometry="zigzag", damping=ModalDamping(0.03))
    m = s.modes()
    C = s.C
    # Φᵀ C Φ = diag(2 ζ ω) (1e-12 of its largest entry: products of 9x9 matrices)
    np.testing.assert_allclose(m.shapes.T @ C @ m.shapes, np.diag(0.06 * m.omega_rad_s),
                               atol=1e-12 * 0.06 * m.omega_rad_s.max())
    # and C is symmetric
    np.testing.assert_allclose(C, C.T, atol=1e-12 * np.abs(C).max())


def test_every_modes_method_gives_the_same_modes_and_records_it():
    s = force_chain(6, contact_force_N=0.1, geometry="zigzag")
    a, d, b = s.modes(), s.modes(method="dense"), s.modes(method="banded")
    assert a.method == "dense"  # 12 DOFs: below the banded threshold
    assert d.method == "dense"
    assert b.method == "banded"
    assert s.modes() is a  # cached per method
    # 1e-10 of the largest ω: two backward-stable solvers
    np.testing.assert_allclose(b.omega_rad_s, d.omega_rad_s, atol=1e-10 * d.omega_rad_s.max())
    with pytest.raises(ValueError, match="Unknown method 'lapack'"):
        s.modes(method="lapack")


# -- loads ---------------------------------------------------------------------------------
def test_load_from_stress_messages_and_exact_column_load():
    assert load_from_stress(2e3, radius_m=3e-3, area_rule="square") == pytest.approx(
        2e3 * 36e-6, rel=1e-15)  # σ (2R)²
    with pytest.raises(ValueError, match=r"^confining_stress_Pa must be finite and > 0, got 0"):
        load_from_stress(0.0, radius_m=1e-3, area_rule="square")
    with pytest.raises(ValueError, match=r"^radius_m must be finite and > 0, got -1"):
        load_from_stress(1e3, radius_m=-1.0, area_rule="square")
    with pytest.raises(ValueError, match=re.escape(
            "give exactly one of contact_force_N and confining_stress_Pa, got "
            "contact_force_N=0.5, confining_stress_Pa=1000.0")):
        tetrahedron(contact_force_N=0.5, confining_stress_Pa=1e3)
    with pytest.raises(ValueError, match=re.escape(
            "got contact_force_N=None, confining_stress_Pa=None")):
        force_chain(4)


# -- tetrahedron ---------------------------------------------------------------------------
def test_tetrahedron_geometry_and_forwarded_options():
    R2 = 2e-3
    s = tetrahedron(radius_m=R2, material=STEEL, confining_stress_Pa=1e4, area_rule="circle",
                    mass_kg=0.5, tangential="none", damping=RayleighDamping(0.0, 1e-9))
    F = 1e4 * math.pi * R2**2 / math.sqrt(6.0)  # W / (3 cos θ), cos θ = √(2/3)
    np.testing.assert_allclose(s.contact_forces_N, F, rtol=1e-14)
    np.testing.assert_array_equal(s.masses_kg, [0.5] * 4)
    np.testing.assert_array_equal(s.k_t_N_per_m, [0.0] * 3)
    np.testing.assert_allclose(s.k_n_N_per_m, _hertz_kn(F, R2 / 2, _e_eff(STEEL)), rtol=1e-13)
    assert s.damping == RayleighDamping(0.0, 1e-9)
    np.testing.assert_array_equal(s.fixed, [True, True, True, False])
    np.testing.assert_array_equal(s.contacts, [[3, 0], [3, 1], [3, 2]])
    np.testing.assert_array_equal(s.radii_m, [R2] * 4)
    p = s.positions_m
    # every pair of spheres touches: all six distances are 2R (1e-14: round-off)
    for i in range(4):
        for j in range(i):
            assert np.linalg.norm(p[i] - p[j]) == pytest.approx(2 * R2, rel=1e-14)
    # base in z = 0, centred on the axis, the first base sphere on +x
    np.testing.assert_array_equal(p[:3, 2], 0.0)
    np.testing.assert_allclose(p[:3].mean(axis=0), 0.0, atol=1e-18)
    assert p[0, 1] == 0.0
    assert p[0, 0] > 0
    np.testing.assert_array_equal(p[3, :2], 0.0)
    # normals point from the apex (particle 3) down to the base
    assert np.all(s.normals[:, 2] < 0)


def test_tetrahedron_default_radius_material_and_square_rule():
    s = tetrahedron(confining_stress_Pa=1e4)
    F = 1e4 * (2 * 1e-3) ** 2 / math.sqrt(6.0)
    np.testing.assert_allclose(s.contact_forces_N, F, rtol=1e-14)
    np.testing.assert_array_equal(s.radii_m, [1e-3] * 4)
    np.testing.assert_allclose(s.masses_kg, 2500.0 * 4 / 3 * math.pi * 1e-9, rtol=1e-14)
    np.testing.assert_allclose(s.k_n_N_per_m, _hertz_kn(F, 5e-4, _e_eff(GLASS)), rtol=1e-13)
    np.testing.assert_allclose(s.k_t_N_per_m,
                               _mindlin_kt(F, 5e-4, _e_eff(GLASS), _g_eff(GLASS)), rtol=1e-13)
    with pytest.raises(ValueError, match=r"^radius_m must be finite and > 0, got 0"):
        tetrahedron(radius_m=0.0, contact_force_N=0.1)
    with pytest.raises(ValueError, match=r"^contact_force_N must be finite and > 0, got 0"):
        tetrahedron(contact_force_N=0.0)


# -- chains --------------------------------------------------------------------------------
def test_zigzag_bonds_closed_form_and_defaults():
    z = ZigZag()
    assert (z.angle_deg, z.twist_deg) == (30.0, 137.5)
    b = z.bond_directions(4)
    phi = np.radians(137.5) * np.arange(4)
    ref = np.stack([0.5 * np.cos(phi), 0.5 * np.sin(phi), np.full(4, math.sqrt(3) / 2)], 1)
    # 1e-15: sin/cos of exact angles
    np.testing.assert_allclose(b, ref, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), 1.0, rtol=1e-15)
    assert ZigZag(angle_deg=59.9).angle_deg == 59.9
    assert ZigZag(twist_deg=-720).twist_deg == -720.0
    with pytest.raises(ValueError, match=re.escape("angle_deg must lie in (0.0, 60.0), got 0")):
        ZigZag(angle_deg=0)
    with pytest.raises(ValueError, match=re.escape("twist_deg must lie in (-inf, inf), got inf")):
        ZigZag(twist_deg=math.inf)


def test_chain_positions_touch_and_follow_the_geometry():
    p = chain_positions(4, radius_m=2e-3)
    np.testing.assert_array_equal(p, [[0, 0, 0], [0, 0, 4e-3], [0, 0, 8e-3], [0, 0, 12e-3]])
    z = ZigZag(angle_deg=45.0, twist_deg=90.0)
    pz = chain_positions(3, radius_m=1e-3, geometry=z)
    ref = np.vstack([np.zeros(3), np.cumsum(2e-3 * z.bond_directions(2), axis=0)])
    np.testing.assert_allclose(pz, ref, atol=1e-18)
    # "zigzag" is ZigZag() (30°, 137.5°)
    np.testing.assert_array_equal(chain_positions(5, radius_m=1e-3, geometry="zigzag"),
                                  chain_positions(5, radius_m=1e-3, geometry=ZigZag()))
    with pytest.raises(ValueError, match=re.escape("n must be an integer ≥ 3, got 2")):
        chain_positions(2, radius_m=1e-3)
    with pytest.raises(ValueError, match=r"^radius_m must be finite and > 0, got -1"):
        chain_positions(3, radius_m=-1.0)
    with pytest.raises(ValueError, match="Unknown geometry 'ring'"):
        chain_positions(3, radius_m=1e-3, geometry="ring")


def test_force_chain_forwarded_options_and_fixed_ends():
    s = force_chain(5, radius_m=2e-3, material=STEEL, contact_force_N=0.2, mass_kg=0.25,
                    tangential="none", damping=ModalDamping(0.2))
    np.testing.assert_array_equal(s.fixed, [True, False, False, False, True])
    np.testing.assert_array_equal(s.contacts, [[0, 1], [1, 2], [2, 3], [3, 4]])
    np.testing.assert_array_equal(s.masses_kg, [0.25] * 5)
    np.testing.assert_array_equal(s.k_t_N_per_m, [0.0] * 4)
    np.testing.assert_allclose(s.k_n_N_per_m, _hertz_kn(0.2, 1e-3, _e_eff(STEEL)), rtol=1e-13)
    np.testing.assert_array_equal(s.contact_forces_N, [0.2] * 4)
    assert s.damping == ModalDamping(0.2)
    np.testing.assert_array_equal(s.positions_m[:, 2], [0, 4e-3, 8e-3, 12e-3, 16e-3])
    with pytest.raises(ValueError, match=r"^contact_force_N must be finite and > 0, got -2"):
        force_chain(4, contact_force_N=-2.0)
    with pytest.raises(ValueError, match=r"^radius_m must be finite and > 0, got 0"):
        force_chain(4, radius_m=0.0, contact_force_N=0.1)


def test_force_chain_default_radius_and_square_rule_on_straight_chain():
    s = force_chain(4, confining_stress_Pa=2e4)
    # straight chain: every contact along the axis carries W = σ (2R)² (1e-14: round-off)
    np.testing.assert_allclose(s.contact_forces_N, 2e4 * 4e-6, rtol=1e-14)
    np.testing.assert_array_equal(s.radii_m, [1e-3] * 4)
    np.testing.assert_allclose(s.k_t_N_per_m,
                               _mindlin_kt(0.08, 5e-4, _e_eff(GLASS), _g_eff(GLASS)), rtol=1e-13)


def test_force_chain_explicit_centres_and_stress_rule():
    # a bent chain along x with a kink: cosines to the end-to-end axis by hand
    pos = np.array([[0, 0, 0], [2e-3, 0, 0], [2e-3 + 2e-3 * 0.6, 2e-3 * 0.8, 0],
                    [4e-3 + 2e-3 * 0.6, 2e-3 * 0.8, 0]])
    s = force_chain(4, contact_force_N=None, confining_stress_Pa=1e3, geometry=pos,
                    area_rule="circle")
    axis = (pos[-1] - pos[0]) / np.linalg.norm(pos[-1] - pos[0])
    cos = np.abs(np.array([[1, 0, 0], [0.6, 0.8, 0], [1, 0, 0]]) @ axis)
    # 1e-14: round-off of the normalisations
    np.testing.assert_allclose(s.contact_forces_N, 1e3 * math.pi * 1e-6 / cos, rtol=1e-14)
    np.testing.assert_array_equal(s.positions_m, pos)
    # a contact perpendicular to the load axis
    perp_axis_bond = np.array([[0, 0, 0], [2e-3, 0, 0], [2e-3, 2e-3, 0], [4e-3, 2e-3, 0],
                               [4e-3, 0, 0], [6e-3, 0, 0]])
    with pytest.raises(ValueError, match=r"^a chain contact is perpendicular to the load axis$"):
        force_chain(6, confining_stress_Pa=1e3, geometry=perp_axis_bond)
    with pytest.raises(ValueError, match=re.escape(
            "geometry (explicit centres) must have shape (4, 3), got (4, 2)")):
        force_chain(4, contact_force_N=0.1, geometry=np.zeros((4, 2)))
    with pytest.raises(ValueError, match=re.escape("n must be an integer ≥ 3, got 2")):
        force_chain(2, contact_force_N=0.1, geometry=np.zeros((2, 3)))


# -- paper presets -------------------------------------------------------------------------
def test_paper_presets_assumptions():
    beta = 2 * 0.01 / (2 * math.pi * 50e3)  # ζ = 1 % at 50 kHz, C = β K
    t = paper_tetrahedron()
    F = 45e3 * (2 * 1.3e-3) ** 2 / math.sqrt(6.0)
    np.testing.assert_allclose(t.contact_forces_N, F, rtol=1e-14)
    np.testing.assert_array_equal(t.radii_m, [1.3e-3] * 4)
    assert isinstance(t.damping, RayleighDamping)
    assert t.damping.alpha_per_s == 0.0
    assert t.damping.beta_s == pytest.approx(beta, rel=1e-15)
    np.testing.assert_allclose(t.k_t_N_per_m,
                               _mindlin_kt(F, 6.5e-4, _e_eff(GLASS), _g_eff(GLASS)), rtol=1e-13)
    c = paper_force_chain()
    assert c.n_particles == 8
    np.testing.assert_array_equal(c.radii_m, [1.3e-3] * 8)
    assert c.damping.beta_s == pytest.approx(beta, rel=1e-15)
    assert c.damping.alpha_per_s == 0.0
    # bonds at 45° to the z axis, each turned 150° about it (1e-12: round-off of positions)
    d = np.diff(c.positions_m, axis=0) / 2.6e-3
    np.testing.assert_allclose(d, ZigZag(45.0, 150.0).bond_directions(7), atol=1e-12)
    axis = c.positions_m[-1] - c.positions_m[0]
    axis /= np.linalg.norm(axis)
    W = 45e3 * (2.6e-3) ** 2
    np.testing.assert_allclose(c.contact_forces_N * np.abs(c.normals @ axis), W, rtol=1e-13)
    assert np.all(c.k_t_N_per_m > 0)
    # overrides reach the builders
    t2 = paper_tetrahedron(30e3, radius_m=1e-3, tangential="none")
    np.testing.assert_allclose(t2.contact_forces_N, 30e3 * 4e-6 / math.sqrt(6.0), rtol=1e-14)
    np.testing.assert_array_equal(t2.k_t_N_per_m, 0.0)
    c2 = paper_force_chain(30e3, area_rule="circle", material=STEEL)
    assert c2.masses_kg[0] == pytest.approx(STEEL.sphere_mass_kg(1.3e-3), rel=1e-15)
    np.testing.assert_allclose(c2.contact_forces_N * np.abs(c2.normals @ (
        (c2.positions_m[-1] - c2.positions_m[0]) / np.linalg.norm(
            c2.positions_m[-1] - c2.positions_m[0]))), 30e3 * math.pi * 1.3e-3**2, rtol=1e-13)


def test_contact_and_shear_moduli_used_are_the_pair_moduli():
    # the helpers of the test agree with models.grain.contact's (so the hand values above
    # test the structures, not a shared mistake); 1e-15: a few float operations
    assert _e_eff(GLASS) == pytest.approx(contact_modulus(GLASS), rel=1e-15)
    assert _g_eff(GLASS) == pytest.approx(shear_contact_modulus(GLASS), rel=1e-15)
