# ruff: noqa: N802, N815  (unit suffixes such as _Pa, _N, _Hz are the project convention)
"""Hertz and Mindlin contacts between elastic spheres, and Hertz collisions.

All quantities are SI. Two spheres of radius ``R1``, ``R2``, mass ``m1``, ``m2``
and materials (``E1``, ``ν1``), (``E2``, ``ν2``) touch through the effective
quantities (Johnson, *Contact Mechanics*, 1985, ch. 4 and 7)::

    R* = R1 R2 / (R1 + R2)                      reduced radius
    m* = m1 m2 / (m1 + m2)                      reduced mass
    E* = [(1 − ν1²)/E1 + (1 − ν2²)/E2]⁻¹        contact modulus
    G* = [(2 − ν1)/G1 + (2 − ν2)/G2]⁻¹          tangential contact modulus, G = E / (2(1 + ν))

The paper (Sect. 2.1) calls these "harmonic means"; see ``docs/errata.md``. An infinite
radius or mass stands for a flat, immovable wall.

Hertz (normal, frictionless)::

    F(δ) = 4/3 E* √R* δ^{3/2}                   normal force at indentation δ
    U(δ) = 8/15 E* √R* δ^{5/2}                  stored elastic energy (paper Eq. 1)
    a    = √(R* δ) = (3 F R* / (4 E*))^{1/3}    contact radius
    p0   = 3 F / (2 π a²)                       peak pressure
    k_n  = dF/dδ = 2 E* a = (6 E*² R* F)^{1/3}  normal stiffness (corrected Eq. 3)

Mindlin (tangential, no slip): ``k_t = 8 G* a``.

A collision at approach speed ``v`` (corrected Eq. 2, see :func:`collision`) lasts
``t_c = C (m*² / ((16/15)² E*² R* v))^{1/5}`` with
``C = 4√π Γ(2/5) / (5 Γ(9/10)) ≈ 2.943``.

Hertz theory assumes a contact radius small against the radius; every function that
computes ``a`` warns with :class:`HertzValidityWarning` when ``a`` exceeds 10 % of the
reference radius (by default ``R*``, which is never larger than the smaller sphere's
radius, so the check is conservative).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.special import gamma

from models._checks import choice, positive

__all__ = [
    "COLLISION_CONSTANT",
    "GLASS",
    "GLASS_SECT21",
    "HERTZ_VALIDITY_LIMIT",
    "Collision",
    "ContactPreloadWarning",
    "HertzValidityWarning",
    "Material",
    "collision",
    "contact_modulus",
    "contact_radius",
    "elastic_energy",
    "indentation",
    "normal_force",
    "normal_stiffness",
    "peak_pressure",
    "reduced_mass",
    "reduced_radius",
    "shear_contact_modulus",
    "sphere_mass",
    "tangential_stiffness",
]

#: ``C = 4√π Γ(2/5) / (5 Γ(9/10))``: ``t_c = C δ_max / v`` for a Hertz collision.
COLLISION_CONSTANT: float = float(4.0 * math.sqrt(math.pi) * gamma(0.4) / (5.0 * gamma(0.9)))

#: Ratio contact radius / radius above which Hertz theory is flagged as invalid.
HERTZ_VALIDITY_LIMIT: float = 0.1


class HertzValidityWarning(UserWarning):
    """The contact radius is no longer small against the sphere radius."""


class ContactPreloadWarning(UserWarning):
    """A dynamic force changes a contact's force by more than its static preload.

    The structures linearise each Hertz contact about its static force: the contact
    stiffness ``k_n ∝ F^{1/3}`` holds for small changes of ``F`` only, and a change
    beyond the preload opens the contact (tension) or more than doubles its force.
    """


@dataclass(frozen=True)
class Material:
    """An isotropic elastic material.

    Parameters
    ----------
    E_Pa : float
        Young's modulus (Pa).
    nu : float
        Poisson's ratio, in (−1, 0.5).
    density_kg_m3 : float
        Mass density (kg/m³).

    Examples
    --------
    >>> from models.grain.contact import Material
    >>> glass = Material(63e9, 0.23, 2500.0)
    >>> round(glass.shear_modulus_Pa / 1e9, 2)
    25.61
    """

    E_Pa: float
    nu: float
    density_kg_m3: float

    def __post_init__(self) -> None:
        positive("E_Pa", self.E_Pa)
        positive("density_kg_m3", self.density_kg_m3)
        if not (-1.0 < float(self.nu) < 0.5):
            raise ValueError(f"nu must lie in (-1, 0.5), got {self.nu!r}")

    @property
    def shear_modulus_Pa(self) -> float:
        """Shear modulus ``G = E / (2 (1 + ν))`` (Pa)."""
        return self.E_Pa / (2.0 * (1.0 + self.nu))

    def sphere_mass_kg(self, radius_m: float) -> float:
        """Mass of a sphere of this material and radius ``radius_m`` (kg)."""
        return sphere_mass(radius_m, density_kg_m3=self.density_kg_m3)


def sphere_mass(radius_m: float, *, density_kg_m3: float) -> float:
    """Mass ``4/3 π R³ ρ`` of a sphere (kg)."""
    return 4.0 / 3.0 * math.pi * positive("radius_m", radius_m) ** 3 * positive(
        "density_kg_m3", density_kg_m3
    )


#: Soda-lime glass beads of the experiments (paper Sect. 4.1: E = 63 GPa, ρ = 2500 kg/m³).
GLASS = Material(E_Pa=63e9, nu=0.23, density_kg_m3=2500.0)

#: The bead of Sect. 2.1 (E = 65 GPa, ν = 0.23), with the density implied by m = 11e-6 kg
#: at R = 1 mm (≈ 2626 kg/m³).
GLASS_SECT21 = Material(
    E_Pa=65e9, nu=0.23, density_kg_m3=11e-6 / (4.0 / 3.0 * math.pi * 1e-3**3)
)


def _harmonic(name1: str, a: float, name2: str, b: float | None) -> float:
    """``a b / (a + b)`` with ``b = None`` meaning ``b = a`` and ``b = inf`` meaning ``a``."""
    a = positive(name1, a)
    if b is None:
        return a / 2.0
    if math.isinf(b):
        return a
    b = positive(name2, b)
    return a * b / (a + b)


def reduced_radius(R1_m: float, R2_m: float | None = None) -> float:
    """Reduced radius ``R* = R1 R2 / (R1 + R2)`` (m).

    ``R2_m=None`` means an equal sphere (``R* = R1/2``); ``math.inf`` a flat wall.
    """
    return _harmonic("R1_m", R1_m, "R2_m", R2_m)


def reduced_mass(m1_kg: float, m2_kg: float | None = None) -> float:
    """Reduced mass ``m* = m1 m2 / (m1 + m2)`` (kg).

    ``m2_kg=None`` means an equal mass (``m* = m1/2``); ``math.inf`` an immovable body.
    """
    return _harmonic("m1_kg", m1_kg, "m2_kg", m2_kg)


def contact_modulus(mat1: Material, mat2: Material | None = None) -> float:
    """Contact modulus ``E* = [(1 − ν1²)/E1 + (1 − ν2²)/E2]⁻¹`` (Pa).

    Examples
    --------
    >>> from models.grain.contact import GLASS, contact_modulus
    >>> round(contact_modulus(GLASS) / 1e9, 2)   # E / (2 (1 − ν²))
    33.26
    """
    mat2 = mat1 if mat2 is None else mat2
    return 1.0 / ((1.0 - mat1.nu**2) / mat1.E_Pa + (1.0 - mat2.nu**2) / mat2.E_Pa)


def shear_contact_modulus(mat1: Material, mat2: Material | None = None) -> float:
    """Tangential contact modulus ``G* = [(2 − ν1)/G1 + (2 − ν2)/G2]⁻¹`` (Pa) (Mindlin)."""
    mat2 = mat1 if mat2 is None else mat2
    return 1.0 / (
        (2.0 - mat1.nu) / mat1.shear_modulus_Pa + (2.0 - mat2.nu) / mat2.shear_modulus_Pa
    )


def _nonneg_array(name: str, value, *, strict: bool) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    bad = ~np.isfinite(arr) | ((arr <= 0) if strict else (arr < 0))
    if np.any(bad):
        v = float(arr.ravel()[int(np.flatnonzero(bad.ravel())[0])])  # not np.float64(...)
        bound = "> 0" if strict else "≥ 0"
        raise ValueError(f"{name} must be finite and {bound}, got {v!r}")
    return arr


def _out(arr: np.ndarray):
    """Return a Python float for 0-d results, an array otherwise."""
    return float(arr) if arr.ndim == 0 else arr


def _check_validity(a_m: np.ndarray, reference_radius_m: float, what: str) -> None:
    ratio = float(np.max(a_m)) / reference_radius_m
    if ratio > HERTZ_VALIDITY_LIMIT:
        warnings.warn(
            f"{what}: contact radius {float(np.max(a_m)):.3g} m is {100 * ratio:.1f} % of the "
            f"radius {reference_radius_m:.3g} m (> {100 * HERTZ_VALIDITY_LIMIT:.0f} %); "
            "Hertz theory is no longer valid",
            HertzValidityWarning,
            stacklevel=3,
        )


def normal_force(delta_m, *, R_eff_m: float, E_eff_Pa: float):
    """Hertz normal force ``F = 4/3 E* √R* δ^{3/2}`` (N) at indentation ``delta_m`` ≥ 0.

    Examples
    --------
    >>> from models.grain.contact import normal_force, indentation
    >>> d = indentation(0.1, R_eff_m=5e-4, E_eff_Pa=3.3e10)
    >>> round(normal_force(d, R_eff_m=5e-4, E_eff_Pa=3.3e10), 12)
    0.1
    """
    d = _nonneg_array("delta_m", delta_m, strict=False)
    R = positive("R_eff_m", R_eff_m)
    E = positive("E_eff_Pa", E_eff_Pa)
    return _out(4.0 / 3.0 * E * np.sqrt(R) * d**1.5)


def elastic_energy(delta_m, *, R_eff_m: float, E_eff_Pa: float):
    """Elastic energy ``U = 8/15 E* √R* δ^{5/2}`` (J) stored at indentation ``delta_m`` (Eq. 1)."""
    d = _nonneg_array("delta_m", delta_m, strict=False)
    R = positive("R_eff_m", R_eff_m)
    E = positive("E_eff_Pa", E_eff_Pa)
    return _out(8.0 / 15.0 * E * np.sqrt(R) * d**2.5)


def indentation(force_N, *, R_eff_m: float, E_eff_Pa: float):
    """Indentation ``δ = (9 F² / (16 E*² R*))^{1/3}`` (m) under normal force ``force_N`` > 0."""
    F = _nonneg_array("force_N", force_N, strict=True)
    R = positive("R_eff_m", R_eff_m)
    E = positive("E_eff_Pa", E_eff_Pa)
    return _out(np.cbrt(9.0 * F**2 / (16.0 * E**2 * R)))


def contact_radius(
    force_N, *, R_eff_m: float, E_eff_Pa: float, radius_m: float | None = None
):
    """Hertz contact radius ``a = (3 F R* / (4 E*))^{1/3}`` (m).

    Parameters
    ----------
    force_N : float or array_like
        Normal force (N), > 0.
    R_eff_m, E_eff_Pa : float
        Reduced radius (m) and contact modulus (Pa).
    radius_m : float, optional
        Radius the contact radius is compared with for the validity warning
        (default ``R_eff_m``, conservative).

    Warns
    -----
    HertzValidityWarning
        If ``a > 0.1 radius_m``.
    """
    F = _nonneg_array("force_N", force_N, strict=True)
    R = positive("R_eff_m", R_eff_m)
    E = positive("E_eff_Pa", E_eff_Pa)
    a = np.cbrt(3.0 * F * R / (4.0 * E))
    _check_validity(a, R if radius_m is None else positive("radius_m", radius_m), "contact")
    return _out(a)


def peak_pressure(force_N, *, R_eff_m: float, E_eff_Pa: float, radius_m: float | None = None):
    """Hertz peak contact pressure ``p0 = 3 F / (2 π a²)`` (Pa)."""
    F = _nonneg_array("force_N", force_N, strict=True)
    a = np.asarray(contact_radius(F, R_eff_m=R_eff_m, E_eff_Pa=E_eff_Pa, radius_m=radius_m))
    return _out(3.0 * F / (2.0 * np.pi * a**2))


def normal_stiffness(
    force_N, *, R_eff_m: float, E_eff_Pa: float, radius_m: float | None = None
):
    """Hertz normal contact stiffness ``k_n = dF/dδ = (6 E*² R* F)^{1/3}`` (N/m).

    This is the corrected paper Eq. 3; for equal spheres it reads
    ``(3 F R / 4)^{1/3} (E / (1 − ν²))^{2/3}``.

    Parameters
    ----------
    force_N : float or array_like
        Static normal force (N), > 0.
    R_eff_m, E_eff_Pa : float
        Reduced radius (m) and contact modulus (Pa).
    radius_m : float, optional
        Reference radius for the validity warning (default ``R_eff_m``).

    Examples
    --------
    >>> from models.grain.contact import GLASS, contact_modulus, normal_stiffness
    >>> k = normal_stiffness(0.1, R_eff_m=5e-4, E_eff_Pa=contact_modulus(GLASS))
    >>> round(k / 1e5, 2)
    6.92
    """
    F = _nonneg_array("force_N", force_N, strict=True)
    R = positive("R_eff_m", R_eff_m)
    E = positive("E_eff_Pa", E_eff_Pa)
    a = np.cbrt(3.0 * F * R / (4.0 * E))
    _check_validity(a, R if radius_m is None else positive("radius_m", radius_m), "contact")
    return _out(np.cbrt(6.0 * E**2 * R * F))


def tangential_stiffness(
    force_N,
    *,
    R_eff_m: float,
    E_eff_Pa: float,
    G_eff_Pa: float,
    radius_m: float | None = None,
):
    """Mindlin no-slip tangential stiffness ``k_t = 8 G* a`` (N/m).

    ``G_eff_Pa`` is :func:`shear_contact_modulus`; ``a`` the Hertz contact radius at
    ``force_N``. For equal spheres ``k_t / k_n = 2 (1 − ν) / (2 − ν)``.
    """
    G = positive("G_eff_Pa", G_eff_Pa)
    a = np.asarray(contact_radius(force_N, R_eff_m=R_eff_m, E_eff_Pa=E_eff_Pa, radius_m=radius_m))
    return _out(8.0 * G * a)


@dataclass(frozen=True)
class Collision:
    """Outcome of a head-on elastic Hertz collision (all SI).

    Attributes
    ----------
    duration_s : float
        Contact time ``t_c``.
    max_indentation_m : float
        ``δ_max = (15 m* v² / (16 E* √R*))^{2/5}``.
    peak_force_N : float
        ``F(δ_max)``.
    cutoff_Hz : float
        ``1 / t_c``, the upper end of the pulse's broadband content (paper Sect. 2.1).
    impulse_Ns : float
        Momentum transferred, ``2 m* v`` (elastic rebound).
    max_contact_radius_m : float
        ``√(R* δ_max)``.
    reduced_mass_kg, reduced_radius_m, contact_modulus_Pa : float
        The effective quantities used (they depend on ``convention``).
    speed_m_s : float
        Approach speed.
    convention : str
        ``"textbook"`` or ``"paper"``.
    """

    duration_s: float
    max_indentation_m: float
    peak_force_N: float
    cutoff_Hz: float
    impulse_Ns: float
    max_contact_radius_m: float
    reduced_mass_kg: float
    reduced_radius_m: float
    contact_modulus_Pa: float
    speed_m_s: float
    convention: str

    @property
    def half_sine_peak_force_N(self) -> float:
        """Peak of the half-sine of duration ``t_c`` with the same impulse: ``π I / (2 t_c)``."""
        return math.pi * self.impulse_Ns / (2.0 * self.duration_s)


def _paper_pair_is_equal(R1: float, m1: float, radius2_m, mass2_kg) -> None:
    """Refuse a second sphere that ``convention="paper"`` would silently ignore."""
    given = {k: v for k, v in (("radius2_m", radius2_m), ("mass2_kg", mass2_kg))
             if v is not None and v != (R1 if k == "radius2_m" else m1)}
    if given:
        names = ", ".join(f"{k}={v!r}" for k, v in given.items())
        raise ValueError(
            f"convention='paper' is defined for two equal spheres (m* = m1 = {m1!r} kg, "
            f"R* = R1 = {R1!r} m) and would ignore {names}; use convention='textbook' for "
            "unequal spheres or a wall"
        )


def collision(
    *,
    radius_m: float,
    material: Material,
    speed_m_s: float,
    mass_kg: float | None = None,
    radius2_m: float | None = None,
    mass2_kg: float | None = None,
    material2: Material | None = None,
    convention: Literal["textbook", "paper"] = "textbook",
) -> Collision:
    """Head-on elastic collision of two spheres under Hertz contact (corrected Eq. 2).

    The relative indentation obeys ``m* δ̈ = −4/3 E* √R* δ^{3/2}``; energy conservation
    gives ``δ_max`` and the contact time
    ``t_c = C δ_max / v = C (m*² / ((16/15)² E*² R* v))^{1/5}``,
    ``C = 4√π Γ(2/5) / (5 Γ(9/10)) ≈ 2.943``.

    Parameters
    ----------
    radius_m : float
        Radius of sphere 1 (m).
    material : Material
        Material of sphere 1.
    speed_m_s : float
        Approach (relative) speed (m/s), > 0.
    mass_kg : float, optional
        Mass of sphere 1 (default from density and radius).
    radius2_m, mass2_kg, material2 : optional
        Sphere 2 (default: equal to sphere 1; ``math.inf`` radius and mass: a wall).
        ``mass2_kg`` defaults to ``mass_kg`` when sphere 2 has the same radius and
        material, otherwise to its density times its volume.
    convention : {"textbook", "paper"}
        ``"textbook"`` uses the reduced quantities ``m* = m1 m2/(m1 + m2)``,
        ``R* = R1 R2/(R1 + R2)``. ``"paper"`` takes the paper's "harmonic means"
        literally as ``m* = m1``, ``R* = R1`` (with the contact modulus, for equal
        spheres ``E/(2(1 − ν²))``); it reproduces the paper's 13 µs / 77 kHz. It is
        defined for two equal spheres only (the paper's case, docs/errata.md): a
        ``radius2_m`` or ``mass2_kg`` other than sphere 1's raises ``ValueError``
        (``material2`` enters the contact modulus as in ``"textbook"``).

    Returns
    -------
    Collision

    Warns
    -----
    HertzValidityWarning
        If the largest contact radius exceeds 10 % of ``R*``.

    Examples
    --------
    >>> from models.grain.contact import GLASS_SECT21, collision
    >>> c = collision(radius_m=1e-3, mass_kg=11e-6, material=GLASS_SECT21, speed_m_s=0.05,
    ...               convention="paper")
    >>> round(c.duration_s * 1e6, 1), round(c.cutoff_Hz / 1e3)
    (13.2, 76)
    """
    convention = choice("convention", convention, ("textbook", "paper"))
    v = positive("speed_m_s", speed_m_s)
    R1 = positive("radius_m", radius_m)
    m1 = material.sphere_mass_kg(R1) if mass_kg is None else positive("mass_kg", mass_kg)
    mat2 = material if material2 is None else material2
    E_eff = contact_modulus(material, mat2)
    if convention == "paper":
        _paper_pair_is_equal(R1, m1, radius2_m, mass2_kg)
        m_eff, R_eff = m1, R1
    else:
        R2 = R1 if radius2_m is None else radius2_m
        if mass2_kg is not None:
            m2 = mass2_kg
        elif math.isinf(R2):
            m2 = math.inf
        elif R2 == R1 and mat2 == material:
            m2 = m1
        else:
            m2 = mat2.sphere_mass_kg(R2)
        R_eff = reduced_radius(R1, R2)
        m_eff = reduced_mass(m1, m2)
    k = 4.0 / 3.0 * E_eff * math.sqrt(R_eff)
    d_max = (5.0 * m_eff * v**2 / (4.0 * k)) ** 0.4
    t_c = COLLISION_CONSTANT * d_max / v
    a_max = math.sqrt(R_eff * d_max)
    _check_validity(np.asarray(a_max), R_eff, "collision")
    return Collision(
        duration_s=t_c,
        max_indentation_m=d_max,
        peak_force_N=k * d_max**1.5,
        cutoff_Hz=1.0 / t_c,
        impulse_Ns=2.0 * m_eff * v,
        max_contact_radius_m=a_max,
        reduced_mass_kg=m_eff,
        reduced_radius_m=R_eff,
        contact_modulus_Pa=E_eff,
        speed_m_s=v,
        convention=convention,
    )
