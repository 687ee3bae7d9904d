"""Gaps of ``models/grain/contact.py`` named by issue 19 and mutation testing (docs/mutation.md).

Every expected value is computed here from the Hertz closed forms, with the reduced radius,
mass and contact modulus worked out in the test, never read from the object under test.
Tolerances: ``rel=1e-12`` where the module and the test evaluate the same closed form in a
different order (a few ulps of pow/sqrt/cbrt); exact ``==`` where nothing is computed.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.special import gamma

from models.grain.contact import (
    HertzValidityWarning,
    Material,
    collision,
    contact_modulus,
    contact_radius,
    elastic_energy,
    indentation,
    normal_force,
    normal_stiffness,
    peak_pressure,
    reduced_mass,
    reduced_radius,
    shear_contact_modulus,
    sphere_mass,
    tangential_stiffness,
)

REL = 1e-12  # same closed form, different evaluation order: a few ulps
C_T = 4.0 * math.sqrt(math.pi) * gamma(0.4) / (5.0 * gamma(0.9))  # ≈ 2.943 (Hertz 1882)
GLASS = Material(63e9, 0.23, 2500.0)
STEEL = Material(210e9, 0.30, 7850.0)


def hertz(m_eff, R_eff, E_eff, v):
    """δ_max, F_peak, a_max, t_c of a head-on Hertz impact, from energy conservation."""
    d = (15.0 * m_eff * v**2 / (16.0 * E_eff * math.sqrt(R_eff))) ** 0.4
    return d, 4.0 / 3.0 * E_eff * math.sqrt(R_eff) * d**1.5, math.sqrt(R_eff * d), C_T * d / v


def e_star(a: Material, b: Material) -> float:
    return 1.0 / ((1 - a.nu**2) / a.E_Pa + (1 - b.nu**2) / b.E_Pa)


def mass(mat: Material, r: float) -> float:
    return 4.0 / 3.0 * math.pi * r**3 * mat.density_kg_m3


def check(c, m_eff, R_eff, E_eff, v):
    d, F, a, t = hertz(m_eff, R_eff, E_eff, v)
    assert c.reduced_radius_m == pytest.approx(R_eff, rel=REL)
    assert c.reduced_mass_kg == pytest.approx(m_eff, rel=REL)
    assert c.contact_modulus_Pa == pytest.approx(E_eff, rel=REL)
    assert c.max_indentation_m == pytest.approx(d, rel=REL)
    assert c.peak_force_N == pytest.approx(F, rel=REL)
    assert c.max_contact_radius_m == pytest.approx(a, rel=REL)
    assert c.duration_s == pytest.approx(t, rel=REL)
    assert c.cutoff_Hz == pytest.approx(1.0 / t, rel=REL)
    assert c.impulse_Ns == pytest.approx(2.0 * m_eff * v, rel=REL)


def test_collision_of_unlike_spheres_uses_both_radii_masses_and_materials():
    R1, R2, v = 1e-3, 2.5e-3, 0.2
    c = collision(radius_m=R1, material=GLASS, speed_m_s=v, radius2_m=R2, material2=STEEL)
    m1, m2 = mass(GLASS, R1), mass(STEEL, R2)  # default masses from each density
    check(c, m1 * m2 / (m1 + m2), R1 * R2 / (R1 + R2), e_star(GLASS, STEEL), v)


def test_collision_with_explicit_masses_and_an_equal_partner():
    R, v = 1e-3, 0.1
    # explicit mass_kg, no second sphere: the partner has the same mass (not the density's)
    c = collision(radius_m=R, material=GLASS, speed_m_s=v, mass_kg=2e-5)
    check(c, 1e-5, R / 2, e_star(GLASS, GLASS), v)
    c = collision(radius_m=R, material=GLASS, speed_m_s=v, mass_kg=2e-5, mass2_kg=6e-5)
    check(c, 2e-5 * 6e-5 / 8e-5, R / 2, e_star(GLASS, GLASS), v)
    # same radius, other material: the partner's mass comes from its own density
    c = collision(radius_m=R, material=GLASS, speed_m_s=v, mass_kg=2e-5, material2=STEEL)
    m2 = mass(STEEL, R)
    check(c, 2e-5 * m2 / (2e-5 + m2), R / 2, e_star(GLASS, STEEL), v)


def test_collision_with_a_wall_of_default_mass():
    R, v = 1e-3, 0.05
    c = collision(radius_m=R, material=GLASS, speed_m_s=v, radius2_m=math.inf, material2=STEEL)
    check(c, mass(GLASS, R), R, e_star(GLASS, STEEL), v)  # m* = m1, R* = R1


def test_paper_convention_takes_sphere_one_and_keeps_material2():
    R, v = 1e-3, 0.05
    c = collision(radius_m=R, material=GLASS, speed_m_s=v, material2=STEEL, convention="paper")
    check(c, mass(GLASS, R), R, e_star(GLASS, STEEL), v)
    assert c.convention == "paper"


@pytest.mark.parametrize("nu", [0.5, -1.0, 0.7, math.nan])
def test_poisson_ratio_outside_the_open_interval_is_refused(nu):
    with pytest.raises(ValueError, match=r"^nu must lie in \(-1, 0.5\), got"):
        Material(63e9, nu, 2500.0)


@pytest.mark.parametrize("nu", [0.4999, -0.9999, 0.0])
def test_poisson_ratio_just_inside_is_accepted(nu):
    m = Material(63e9, nu, 2500.0)
    assert m.shear_modulus_Pa == pytest.approx(63e9 / (2 * (1 + nu)), rel=REL)


def test_zero_indentation_is_zero_force_and_energy_but_zero_force_is_refused():
    kw = dict(R_eff_m=5e-4, E_eff_Pa=3e10)
    assert normal_force(0.0, **kw) == 0.0
    assert elastic_energy(0.0, **kw) == 0.0
    with pytest.raises(ValueError, match=r"^delta_m must be finite and ≥ 0, got -1e-09"):
        normal_force(-1e-9, **kw)
    for f in (indentation, contact_radius, peak_pressure, normal_stiffness):
        with pytest.raises(ValueError, match=r"^force_N must be finite and > 0, got 0.0"):
            f(0.0, **kw)


def test_contact_functions_match_hertz_closed_forms():
    R, E, F = 4e-4, 3.3e10, np.array([1e-3, 0.1, 2.0])
    d = (9 * F**2 / (16 * E**2 * R)) ** (1 / 3)
    a = (3 * F * R / (4 * E)) ** (1 / 3)
    kw = dict(R_eff_m=R, E_eff_Pa=E)
    np.testing.assert_allclose(indentation(F, **kw), d, rtol=REL)
    np.testing.assert_allclose(normal_force(d, **kw), F, rtol=REL)
    np.testing.assert_allclose(elastic_energy(d, **kw), 0.4 * F * d, rtol=REL)  # ∫F dδ
    np.testing.assert_allclose(contact_radius(F, **kw), a, rtol=REL)
    np.testing.assert_allclose(peak_pressure(F, **kw), 3 * F / (2 * np.pi * a**2), rtol=REL)
    np.testing.assert_allclose(normal_stiffness(F, **kw), 2 * E * a, rtol=REL)  # k = 2 E* a
    G = shear_contact_modulus(GLASS, STEEL)
    want_g = 1 / ((2 - 0.23) / GLASS.shear_modulus_Pa + (2 - 0.3) / STEEL.shear_modulus_Pa)
    assert pytest.approx(want_g, rel=REL) == G
    np.testing.assert_allclose(tangential_stiffness(F, G_eff_Pa=G, **kw), 8 * G * a, rtol=REL)


@pytest.mark.parametrize("func", [contact_radius, peak_pressure, normal_stiffness])
def test_radius_m_sets_the_validity_reference(func):
    R, E, F = 1e-3, 1e9, 0.5  # a = (3·0.5·1e-3/(4e9))^(1/3) ≈ 7.2e-5 m
    a = (3 * F * R / (4 * E)) ** (1 / 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", HertzValidityWarning)
        func(F, R_eff_m=R, E_eff_Pa=E)  # a/R* ≈ 7 %: fine
        func(F, R_eff_m=R, E_eff_Pa=E, radius_m=a / 0.099)  # just under 10 %
    with pytest.warns(HertzValidityWarning, match=r"contact: contact radius .* % of the radius"):
        func(F, R_eff_m=R, E_eff_Pa=E, radius_m=a / 0.101)


def test_reduced_quantities_and_sphere_mass():
    assert reduced_radius(1e-3) == 5e-4
    assert reduced_radius(1e-3, math.inf) == 1e-3
    assert reduced_radius(1e-3, 3e-3) == pytest.approx(7.5e-4, rel=REL)
    assert reduced_mass(2.0, 6.0) == pytest.approx(1.5, rel=REL)
    assert reduced_mass(2.0) == 1.0
    assert contact_modulus(GLASS, STEEL) == pytest.approx(e_star(GLASS, STEEL), rel=REL)
    assert sphere_mass(1e-3, density_kg_m3=2500.0) == pytest.approx(
        4 / 3 * math.pi * 1e-9 * 2500.0, rel=REL)
    with pytest.raises(ValueError, match=r"R2_m must be finite and > 0"):
        reduced_radius(1e-3, 0.0)
    with pytest.raises(ValueError, match=r"speed_m_s must be finite and > 0"):
        collision(radius_m=1e-3, material=GLASS, speed_m_s=0.0)


KW = dict(R_eff_m=5e-4, E_eff_Pa=3e10)
NAMED = [
    (lambda: Material(0.0, 0.2, 2500.0), "E_Pa"),
    (lambda: Material(63e9, 0.2, -1.0), "density_kg_m3"),
    (lambda: sphere_mass(0.0, density_kg_m3=2500.0), "radius_m"),
    (lambda: sphere_mass(1e-3, density_kg_m3=0.0), "density_kg_m3"),
    *[(lambda f=f, k=k: f(0.1 if f is not normal_force and f is not elastic_energy else 1e-6,
                          **{**KW, k: -1.0}), k)
      for f in (normal_force, elastic_energy, indentation, contact_radius, normal_stiffness,
                peak_pressure)
      for k in ("R_eff_m", "E_eff_Pa")],
    *[(lambda f=f: f(0.1, **KW, radius_m=0.0), "radius_m")
      for f in (contact_radius, normal_stiffness, peak_pressure)],
    (lambda: tangential_stiffness(0.1, **KW, G_eff_Pa=0.0), "G_eff_Pa"),
    (lambda: tangential_stiffness(0.1, R_eff_m=0.0, E_eff_Pa=3e10, G_eff_Pa=1e10), "R_eff_m"),
    (lambda: tangential_stiffness(0.1, **KW, G_eff_Pa=1e10, radius_m=-1.0), "radius_m"),
    (lambda: tangential_stiffness(-0.1, **KW, G_eff_Pa=1e10), "force_N"),
    (lambda: elastic_energy(-1e-9, **KW), "delta_m"),
    (lambda: normal_force(np.nan, **KW), "delta_m"),
    (lambda: reduced_mass(0.0, 1.0), "m1_kg"),
    (lambda: reduced_mass(1.0, -1.0), "m2_kg"),
    (lambda: reduced_radius(-1.0), "R1_m"),
]


@pytest.mark.parametrize(("call", "name"), NAMED, ids=[f"{i}-{n}" for i, (_, n) in
                                                       enumerate(NAMED)])
def test_every_bad_value_names_its_parameter(call, name):
    # the message starts with the parameter's exact name (case and unit suffix included)
    with pytest.raises(ValueError, match=rf"^{name} must be finite and [>≥] 0, got"):
        call()


def test_scalars_come_back_as_python_floats_and_int_arrays_as_floats():
    assert type(normal_force(1e-6, **KW)) is float
    assert type(contact_radius(0.1, **KW)) is float
    # an int64 force array: F**2 would overflow int64 (1e20) if it were not made float
    got = indentation(np.array([10**10]), **KW)
    np.testing.assert_allclose(got, indentation(np.array([1e10]), **KW), rtol=0)
    np.testing.assert_allclose(normal_force(np.array([0, 1]), **KW),
                               [0.0, 4 / 3 * 3e10 * math.sqrt(5e-4)], rtol=REL)


def test_paper_convention_message_says_what_to_use_instead():
    with pytest.raises(ValueError, match=r"would ignore radius2_m=0\.002; use "
                                         r"convention='textbook' for unequal spheres or a wall"):
        collision(radius_m=1e-3, material=GLASS, speed_m_s=0.1, radius2_m=2e-3,
                  convention="paper")


def test_validity_warning_boundary_and_its_numbers():
    R, E, F = 1e-3, 1e9, 0.5
    a = float(np.cbrt(3.0 * F * R / (4.0 * E)))  # the input: a contact radius we can aim at
    ref = a / 0.1
    ratio = a / ref
    assert ratio == 0.1  # these numbers land exactly on the limit in float64
    with warnings.catch_warnings():  # at the limit is not above it: no warning
        warnings.simplefilter("error", HertzValidityWarning)
        contact_radius(F, R_eff_m=R, E_eff_Pa=E, radius_m=ref)
    ref = a / 0.25  # 25 %: the message gives the radius, the percentage and the limit
    with pytest.warns(HertzValidityWarning) as rec:
        contact_radius(F, R_eff_m=R, E_eff_Pa=E, radius_m=ref)
    want = (f"contact: contact radius {a:.3g} m is {100 * a / ref:.1f} % of the radius "
            f"{ref:.3g} m (> 10 %); Hertz theory is no longer valid")
    assert str(rec[0].message) == want
    assert rec[0].filename == __file__  # stacklevel: the warning points at the caller
