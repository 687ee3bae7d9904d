# ruff: noqa: N802, N815  (unit suffixes such as _N, _Hz are the project convention)
"""Grain structures: spheres joined by Hertz–Mindlin contacts (paper Sects. 2.3–2.4).

A :class:`Structure` holds particle positions, radii and masses, the contacts (particle
pairs with unit normals), which particles are fixed, the static contact forces and the
per-contact stiffnesses. Only translational degrees of freedom are kept (as the paper):
three per free particle, ordered by particle then (x, y, z).

With ``u`` the displacements of all particles, contact ``c`` between particles ``i`` and
``j`` (normal ``n`` from ``i`` to ``j``, tangents ``t1``, ``t2``) deforms by
``H_c u = Q_c (u_j − u_i)`` with ``Q_c = [n; t1; t2]``. The contact stiffness matrix is
``K_c = diag(k_n, k_t, k_t)`` per contact, and the stiffness is ``K = Hᵀ K_c H`` restricted
to the free degrees of freedom; ``M`` is diagonal. Damping is proportional: either modal
(one ratio ζ for every mode) or Rayleigh ``C = α M + β K`` — the paper's "damping
proportional to the contact stiffness" is ``α = 0``, ``β > 0``.

Modes solve ``K φ = ω² M φ`` (:mod:`models.grain.modes`), never by inverting ``M``.

Loads
-----
Builders take either the normal force on each contact, or a confining stress ``σ`` and a
named stress-to-force rule (``area_rule``):

- ``"square"``: the load carried by one grain column is ``W = σ (2R)²`` (the grain's square
  cell in a simple cubic arrangement of spheres of radius ``R``);
- ``"circle"``: ``W = σ π R²`` (the grain's cross-section).

``W`` acts along the structure's load axis (the tetrahedron's vertical, the chain's
end-to-end direction) and is carried by the contacts in static equilibrium: each of the
tetrahedron's three contacts carries ``W / (3 n_z)``; each chain contact carries
``W / |n · axis|`` (lateral components balanced by the surrounding packing).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from models._checks import choice, in_range, positive, positive_int
from models.grain import contact as _contact
from models.grain.modes import Modes, solve_modes

__all__ = [
    "ModalDamping",
    "Modes",
    "RayleighDamping",
    "Structure",
    "ZigZag",
    "force_chain",
    "load_from_stress",
    "paper_force_chain",
    "paper_tetrahedron",
    "tetrahedron",
]

AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class ModalDamping:
    """The same damping ratio ``zeta`` (dimensionless, ≥ 0) in every mode."""

    zeta: float = 0.01

    def __post_init__(self) -> None:
        positive("zeta", self.zeta, allow_zero=True)

    def modal_damping_per_s(self, omega_rad_s: np.ndarray) -> np.ndarray:
        """Modal damping coefficients ``c_r = 2 ζ ω_r`` (1/s)."""
        return 2.0 * self.zeta * np.asarray(omega_rad_s)


@dataclass(frozen=True)
class RayleighDamping:
    """``C = α M + β K``: modal damping ``ζ_r = α / (2 ω_r) + β ω_r / 2``.

    ``alpha_per_s`` (1/s) and ``beta_s`` (s), both ≥ 0.
    """

    alpha_per_s: float = 0.0
    beta_s: float = 0.0

    def __post_init__(self) -> None:
        positive("alpha_per_s", self.alpha_per_s, allow_zero=True)
        positive("beta_s", self.beta_s, allow_zero=True)

    def modal_damping_per_s(self, omega_rad_s: np.ndarray) -> np.ndarray:
        """Modal damping coefficients ``c_r = α + β ω_r²`` (1/s)."""
        w = np.asarray(omega_rad_s)
        return self.alpha_per_s + self.beta_s * w**2


Damping = ModalDamping | RayleighDamping


def _readonly(a, dtype=float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)  # a copy: the caller's array is never shared
    arr.setflags(write=False)
    return arr


def _tangents(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing each normal to a right-handed orthonormal frame."""
    helper = np.where(np.abs(normals[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(normals, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(normals, t1)


@dataclass(frozen=True, eq=False)
class Structure:
    """Spheres joined by linearised Hertz–Mindlin contacts.

    Build one with :meth:`from_contacts`, :func:`tetrahedron` or :func:`force_chain`.
    Arrays are stored as read-only copies.

    Attributes
    ----------
    positions_m : ndarray, shape (n, 3)
        Particle centres (m).
    radii_m, masses_kg : ndarray, shape (n,)
        Radii (m) and masses (kg).
    contacts : ndarray of int, shape (c, 2)
        Particle index pairs ``(i, j)``.
    normals : ndarray, shape (c, 3)
        Unit contact normals, from particle ``i`` to ``j``.
    fixed : ndarray of bool, shape (n,)
        Particles held in place.
    contact_forces_N : ndarray, shape (c,)
        Static normal force on each contact (N).
    k_n_N_per_m, k_t_N_per_m : ndarray, shape (c,)
        Normal and tangential contact stiffness (N/m).
    damping : ModalDamping or RayleighDamping
    """

    positions_m: np.ndarray
    radii_m: np.ndarray
    masses_kg: np.ndarray
    contacts: np.ndarray
    normals: np.ndarray
    fixed: np.ndarray
    contact_forces_N: np.ndarray
    k_n_N_per_m: np.ndarray
    k_t_N_per_m: np.ndarray
    damping: Damping = ModalDamping()
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "positions_m", _readonly(self.positions_m).reshape(-1, 3))
        n = self.positions_m.shape[0]
        for name, dtype in (("radii_m", float), ("masses_kg", float), ("fixed", bool),
                            ("contact_forces_N", float), ("k_n_N_per_m", float),
                            ("k_t_N_per_m", float)):
            set_(self, name, _readonly(getattr(self, name), dtype).ravel())
        set_(self, "contacts", _readonly(self.contacts, np.int64).reshape(-1, 2))
        set_(self, "normals", _readonly(self.normals).reshape(-1, 3))
        nc = self.contacts.shape[0]
        for name in ("radii_m", "masses_kg", "fixed"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} must have one entry per particle ({n}), "
                                 f"got shape {getattr(self, name).shape}")
        for name in ("normals", "contact_forces_N", "k_n_N_per_m", "k_t_N_per_m"):
            if getattr(self, name).shape[0] != nc:
                raise ValueError(f"{name} must have one entry per contact ({nc}), "
                                 f"got shape {getattr(self, name).shape}")
        if nc and (self.contacts.min() < 0 or self.contacts.max() >= n):
            raise ValueError(f"contacts must index particles 0..{n - 1}, got "
                             f"{self.contacts.min()}..{self.contacts.max()}")
        if np.any(self.masses_kg <= 0):
            raise ValueError(f"masses_kg must be > 0, got {float(self.masses_kg.min())!r}")
        if np.any(self.k_n_N_per_m < 0) or np.any(self.k_t_N_per_m < 0):
            raise ValueError("contact stiffnesses must be ≥ 0")
        if not np.allclose(np.linalg.norm(self.normals, axis=1), 1.0, rtol=1e-12, atol=0):
            raise ValueError("normals must be unit vectors")
        if self.fixed.all():
            raise ValueError("every particle is fixed: the structure has no degree of freedom")

    # -- construction --------------------------------------------------------------------
    @classmethod
    def from_contacts(
        cls,
        positions_m,
        contacts,
        *,
        radii_m,
        material: _contact.Material,
        contact_forces_N,
        fixed,
        masses_kg=None,
        tangential: Literal["mindlin", "none"] = "mindlin",
        damping: Damping = ModalDamping(),
    ) -> Structure:
        """Structure whose contact stiffnesses follow from Hertz (normal) and Mindlin.

        Normals point from ``contacts[:, 0]`` to ``contacts[:, 1]``; ``k_n`` is
        :func:`models.grain.contact.normal_stiffness` and, for ``tangential="mindlin"``, ``k_t``
        is the no-slip :func:`models.grain.contact.tangential_stiffness` (``"none"``: ``k_t = 0``).
        Masses default to the material density times the sphere volume.
        """
        tangential = choice("tangential", tangential, ("mindlin", "none"))
        pos = np.asarray(positions_m, dtype=float).reshape(-1, 3)
        pairs = np.asarray(contacts, dtype=np.int64).reshape(-1, 2)
        radii = np.broadcast_to(np.asarray(radii_m, dtype=float), (pos.shape[0],))
        F = np.broadcast_to(np.asarray(contact_forces_N, dtype=float), (pairs.shape[0],))
        d = pos[pairs[:, 1]] - pos[pairs[:, 0]]
        dist = np.linalg.norm(d, axis=1)
        if np.any(dist == 0):
            raise ValueError("two contacting particles share a position")
        normals = d / dist[:, None]
        if masses_kg is None:
            masses = np.array([material.sphere_mass_kg(r) for r in radii])
        else:
            masses = np.broadcast_to(np.asarray(masses_kg, dtype=float), (pos.shape[0],))
        E = _contact.contact_modulus(material)
        G = _contact.shear_contact_modulus(material)
        kn = np.empty(pairs.shape[0])
        kt = np.zeros(pairs.shape[0])
        for c, (i, j) in enumerate(pairs):
            Rr = _contact.reduced_radius(radii[i], radii[j])
            kw = dict(R_eff_m=Rr, E_eff_Pa=E, radius_m=min(radii[i], radii[j]))
            kn[c] = _contact.normal_stiffness(F[c], **kw)
            if tangential == "mindlin":
                kt[c] = _contact.tangential_stiffness(F[c], G_eff_Pa=G, **kw)
        return cls(pos, radii, masses, pairs, normals, fixed, F, kn, kt, damping)

    def with_damping(self, damping: Damping) -> Structure:
        """A copy with another damping model."""
        return dataclasses.replace(self, damping=damping, _cache={})

    # -- degrees of freedom ---------------------------------------------------------------
    @property
    def n_particles(self) -> int:
        return int(self.positions_m.shape[0])

    @property
    def free_particles(self) -> np.ndarray:
        """Indices of the particles that move."""
        return np.flatnonzero(~self.fixed)

    @property
    def free_dofs(self) -> np.ndarray:
        """Indices of the free DOFs within the 3n vector of all particles' displacements."""
        p = self.free_particles
        return (3 * p[:, None] + np.arange(3)[None, :]).ravel()

    @property
    def n_dof(self) -> int:
        return 3 * int(self.free_particles.size)

    def dof(self, particle: int, axis: int | Literal["x", "y", "z"]) -> int:
        """Index of ``particle``'s ``axis`` displacement in the free-DOF vector."""
        ax = AXES[axis] if isinstance(axis, str) and axis in AXES else axis
        if ax not in (0, 1, 2):
            raise ValueError(f"axis must be 0, 1, 2 or 'x', 'y', 'z', got {axis!r}")
        p = int(particle)
        if not 0 <= p < self.n_particles:
            raise ValueError(f"particle must lie in 0..{self.n_particles - 1}, got {particle!r}")
        if self.fixed[p]:
            raise ValueError(f"particle {p} is fixed and has no degree of freedom; free: "
                             f"{self.free_particles.tolist()}")
        return 3 * int(np.searchsorted(self.free_particles, p)) + int(ax)

    # -- matrices -------------------------------------------------------------------------
    def contact_matrix(self, *, sparse: bool = False):
        """Contact matrix ``H`` (3c × 3n, all particles): contact frame ← particle frame."""
        import scipy.sparse as sp

        nc = self.contacts.shape[0]
        t1, t2 = _tangents(self.normals)
        Q = np.stack([self.normals, t1, t2], axis=1)  # (c, 3 rows, 3 cols)
        rows = np.broadcast_to(3 * np.arange(nc)[:, None, None] + np.arange(3)[None, :, None],
                               (nc, 3, 3))
        cols_j = 3 * self.contacts[:, 1][:, None, None] + np.arange(3)[None, None, :]
        cols_i = 3 * self.contacts[:, 0][:, None, None] + np.arange(3)[None, None, :]
        H = sp.coo_matrix(
            (np.concatenate([Q.ravel(), -Q.ravel()]),
             (np.concatenate([rows.ravel(), rows.ravel()]),
              np.concatenate([np.broadcast_to(cols_j, Q.shape).ravel(),
                              np.broadcast_to(cols_i, Q.shape).ravel()]))),
            shape=(3 * nc, 3 * self.n_particles),
        ).tocsr()
        return H if sparse else H.toarray()

    def contact_stiffness(self) -> np.ndarray:
        """Diagonal of ``K_c``: ``(k_n, k_t, k_t)`` per contact (N/m)."""
        return np.stack([self.k_n_N_per_m, self.k_t_N_per_m, self.k_t_N_per_m], 1).ravel()

    def stiffness_matrix(self, *, sparse: bool = False):
        """``K = Hᵀ K_c H`` on the free DOFs (N/m), dense or ``scipy.sparse`` CSR."""
        if "K_sparse" not in self._cache:
            import scipy.sparse as sp

            H = self.contact_matrix(sparse=True)[:, self.free_dofs]
            K = (H.T @ sp.diags(self.contact_stiffness()) @ H).tocsr()
            self._cache["K_sparse"] = 0.5 * (K + K.T)  # exact symmetry
        K = self._cache["K_sparse"]
        return K.copy() if sparse else K.toarray()

    @property
    def H(self) -> np.ndarray:
        """Dense contact matrix (3c × 3n); see :meth:`contact_matrix`."""
        return self.contact_matrix()

    @property
    def K(self) -> np.ndarray:
        """Dense stiffness matrix on the free DOFs (N/m)."""
        return self.stiffness_matrix()

    @property
    def mass_vector(self) -> np.ndarray:
        """Diagonal of ``M`` on the free DOFs (kg)."""
        return np.repeat(self.masses_kg[self.free_particles], 3)

    @property
    def M(self) -> np.ndarray:
        """Diagonal mass matrix on the free DOFs (kg)."""
        return np.diag(self.mass_vector)

    @property
    def C(self) -> np.ndarray:
        """Damping matrix on the free DOFs (N·s/m).

        Rayleigh: ``α M + β K``. Modal: ``M Φ diag(2 ζ ω_r) Φᵀ M`` (Φ mass-normalised),
        which has exactly the ratio ζ in every mode.
        """
        d = self.damping
        if isinstance(d, RayleighDamping):
            return d.alpha_per_s * self.M + d.beta_s * self.K
        m = self.modes()
        MPhi = self.mass_vector[:, None] * m.shapes
        return (MPhi * m.damping_per_s) @ MPhi.T

    def modes(self, *, method: Literal["auto", "dense", "banded"] = "auto") -> Modes:
        """Eigenfrequencies and mass-normalised shapes of the undamped structure.

        Parameters
        ----------
        method : {"auto", "dense", "banded"}
            ``"dense"``: :func:`scipy.linalg.eigh` of ``(K, M)``. ``"banded"``: the DOFs are
            ordered to a narrow band (reverse Cuthill–McKee), ``M^{-1/2} K M^{-1/2}`` (exact
            for diagonal ``M``; it is the Cholesky reduction ``eigh`` performs) is solved by
            :func:`scipy.linalg.eig_banded`. ``"auto"`` picks ``"banded"`` from 600 DOFs
            (200 particles) when the band is narrow. Both give all modes; see
            ``benchmarks/bench_response.py``.

        Returns
        -------
        Modes
            Frequencies ascending; modes with ``ω² ≤ 1e-10 max ω²`` (rigid or
            mechanism modes, e.g. with ``k_t = 0``) are reported with frequency exactly 0.
        """
        method = choice("method", method, ("auto", "dense", "banded"))
        if method not in self._cache:
            self._cache[method] = solve_modes(
                self.stiffness_matrix(sparse=True), self.mass_vector, self.damping,
                method=method,
            )
        return self._cache[method]


# -- loads -------------------------------------------------------------------------------
def load_from_stress(
    confining_stress_Pa: float, *, radius_m: float, area_rule: Literal["square", "circle"]
) -> float:
    """Load ``W`` (N) one grain column carries under confining stress ``σ``.

    ``area_rule="square"``: ``W = σ (2R)²``; ``"circle"``: ``W = σ π R²``.
    """
    s = positive("confining_stress_Pa", confining_stress_Pa)
    R = positive("radius_m", radius_m)
    rule = choice("area_rule", area_rule, ("square", "circle"))
    return s * (4.0 * R * R if rule == "square" else math.pi * R * R)


def _column_load(contact_force_N, confining_stress_Pa, radius_m, area_rule) -> float | None:
    """``W`` from the stress, or ``None`` when a contact force is given (exactly one)."""
    if (contact_force_N is None) == (confining_stress_Pa is None):
        raise ValueError(
            "give exactly one of contact_force_N and confining_stress_Pa, got "
            f"contact_force_N={contact_force_N!r}, confining_stress_Pa={confining_stress_Pa!r}"
        )
    if confining_stress_Pa is None:
        return None
    return load_from_stress(confining_stress_Pa, radius_m=radius_m, area_rule=area_rule)


# -- builders ----------------------------------------------------------------------------
def tetrahedron(
    *,
    radius_m: float = 1e-3,
    material: _contact.Material = _contact.GLASS,
    contact_force_N: float | None = None,
    confining_stress_Pa: float | None = None,
    area_rule: Literal["square", "circle"] = "square",
    mass_kg: float | None = None,
    tangential: Literal["mindlin", "none"] = "mindlin",
    damping: Damping = ModalDamping(),
) -> Structure:
    """One free sphere resting on three fixed ones, a regular tetrahedron (paper Sect. 2.3).

    The three base spheres (particles 0–2) touch each other in the plane ``z = 0``; the
    free sphere (particle 3) sits on them at height ``2R √(2/3)``. Each contact normal
    makes ``cos θ = √(2/3)`` with the vertical, so a vertical load ``W`` gives each contact
    the normal force ``W / √6``. The free sphere's modes are, with ``m`` its mass,
    ``ω_z² = (2 k_n + k_t) / m`` and, twice, ``ω_xy² = (k_n + 5 k_t) / (2 m)``.

    Parameters
    ----------
    radius_m : float
        Sphere radius ``R`` (m).
    material : Material
    contact_force_N : float
        Normal force on each contact (N); or give
    confining_stress_Pa : float
        and ``area_rule`` (see the module notes): ``W = σ (2R)²`` or ``σ π R²``.
    mass_kg : float, optional
        Particle mass (default from density).
    tangential : {"mindlin", "none"}
    damping : ModalDamping or RayleighDamping

    Examples
    --------
    >>> from models.grain.structures import tetrahedron
    >>> s = tetrahedron(confining_stress_Pa=45e3, tangential="none")
    >>> s.modes().frequencies_Hz.round(-2).tolist()
    [27500.0, 27500.0, 55000.0]
    """
    R = positive("radius_m", radius_m)
    W = _column_load(contact_force_N, confining_stress_Pa, R, area_rule)
    F = positive("contact_force_N", contact_force_N) if W is None else W / math.sqrt(6.0)
    ang = 2.0 * np.pi * np.arange(3) / 3.0
    rho = 2.0 * R / math.sqrt(3.0)  # circumradius of the base triangle of side 2R
    base = np.stack([rho * np.cos(ang), rho * np.sin(ang), np.zeros(3)], axis=1)
    apex = np.array([[0.0, 0.0, 2.0 * R * math.sqrt(2.0 / 3.0)]])
    return Structure.from_contacts(
        np.vstack([base, apex]), [(3, 0), (3, 1), (3, 2)], radii_m=R, material=material,
        contact_forces_N=F, fixed=[True, True, True, False],
        masses_kg=mass_kg, tangential=tangential, damping=damping,
    )


@dataclass(frozen=True)
class ZigZag:
    """A three-dimensional zig-zag force chain along ``z``.

    Bond ``c`` (from particle ``c`` to ``c + 1``) has the direction
    ``(sin θ cos φ_c, sin θ sin φ_c, cos θ)`` with ``θ = angle_deg`` and
    ``φ_c = c · twist_deg``.

    Parameters
    ----------
    angle_deg : float
        Angle θ between each bond and the chain axis, in (0, 60) degrees (from 60° on a
        sphere may touch the next but one).
    twist_deg : float
        Turn of each bond about the axis from the last (degrees); the default golden angle
        makes the chain fully three-dimensional (no symmetry, so no degenerate modes).

    Examples
    --------
    >>> ZigZag(angle_deg=45.0).bond_directions(2).round(3)
    array([[ 0.707,  0.   ,  0.707],
           [-0.521,  0.478,  0.707]])
    """

    angle_deg: float = 30.0
    twist_deg: float = 137.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "angle_deg",
                           in_range("angle_deg", self.angle_deg, 0.0, 60.0, closed="neither"))
        object.__setattr__(self, "twist_deg",
                           in_range("twist_deg", self.twist_deg, -np.inf, np.inf,
                                    closed="neither"))

    def bond_directions(self, n_bonds: int) -> np.ndarray:
        """Unit vectors of the first ``n_bonds`` bonds, shape ``(n_bonds, 3)``."""
        th = math.radians(self.angle_deg)
        phi = np.radians(self.twist_deg) * np.arange(n_bonds)
        return np.stack([math.sin(th) * np.cos(phi), math.sin(th) * np.sin(phi),
                         np.full(n_bonds, math.cos(th))], axis=1)


ChainGeometry = Literal["straight", "zigzag"] | ZigZag


def chain_positions(
    n: int, *, radius_m: float, geometry: ChainGeometry = "straight"
) -> np.ndarray:
    """Centres (m) of ``n`` touching spheres along ``z``, the first at the origin.

    ``geometry`` is ``"straight"``, ``"zigzag"`` (``ZigZag()``, θ = 30°, golden-angle
    twist) or a :class:`ZigZag` with its angle and twist.
    """
    n = positive_int("n", n, minimum=3)
    R = positive("radius_m", radius_m)
    if not isinstance(geometry, ZigZag):
        geometry = choice("geometry", geometry, ("straight", "zigzag"))
    if geometry == "straight":
        bonds = np.tile([0.0, 0.0, 1.0], (n - 1, 1))
    else:
        bonds = (ZigZag() if geometry == "zigzag" else geometry).bond_directions(n - 1)
    return np.vstack([np.zeros(3), np.cumsum(2.0 * R * bonds, axis=0)])


def force_chain(
    n: int,
    *,
    radius_m: float = 1e-3,
    material: _contact.Material = _contact.GLASS,
    contact_force_N: float | None = None,
    confining_stress_Pa: float | None = None,
    area_rule: Literal["square", "circle"] = "square",
    geometry: ChainGeometry | np.ndarray = "straight",
    mass_kg: float | None = None,
    tangential: Literal["mindlin", "none"] = "mindlin",
    damping: Damping = ModalDamping(),
) -> Structure:
    """A chain of ``n`` touching spheres, first and last fixed (paper Sect. 2.4).

    Consecutive particles touch. The load axis is the end-to-end direction; a column load
    ``W`` (from ``confining_stress_Pa``) puts ``W / |n_c · axis|`` on contact ``c``; a given
    ``contact_force_N`` is used on every contact.

    Parameters
    ----------
    n : int
        Number of particles (≥ 3); ``3 (n − 2)`` DOFs.
    geometry : {"straight", "zigzag"}, ZigZag or array_like of shape (n, 3)
        Straight along ``z``, a zig-zag (``"zigzag"`` is ``ZigZag()``; a :class:`ZigZag`
        sets its angle and twist), see :func:`chain_positions`; or the explicit centres
        (m), consecutive ones in contact.
    Others as in :func:`tetrahedron`.

    Examples
    --------
    >>> from models.grain.structures import ZigZag, force_chain
    >>> s = force_chain(8, contact_force_N=0.1, geometry="zigzag")
    >>> s.n_dof, len(set(s.modes().frequencies_Hz.round(0)))
    (18, 18)
    >>> s = force_chain(8, contact_force_N=0.1, geometry=ZigZag(angle_deg=45, twist_deg=150))
    >>> bool(np.allclose(np.abs(s.normals[:, 2]), np.cos(np.radians(45))))
    True
    """
    R = positive("radius_m", radius_m)
    if isinstance(geometry, str | ZigZag):
        pos = chain_positions(n, radius_m=R, geometry=geometry)
    else:
        pos = np.asarray(geometry, dtype=float)
        if pos.shape != (positive_int("n", n, minimum=3), 3):
            raise ValueError(f"geometry (explicit centres) must have shape ({n}, 3), "
                             f"got {pos.shape}")
    pairs = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    W = _column_load(contact_force_N, confining_stress_Pa, R, area_rule)
    if W is None:
        F = positive("contact_force_N", contact_force_N)
    else:
        axis = pos[-1] - pos[0]
        axis /= np.linalg.norm(axis)
        d = pos[1:] - pos[:-1]
        cosines = np.abs(d @ axis) / np.linalg.norm(d, axis=1)
        if np.any(cosines < 1e-6):
            raise ValueError("a chain contact is perpendicular to the load axis")
        F = W / cosines
    fixed = np.zeros(n, dtype=bool)
    fixed[[0, -1]] = True
    return Structure.from_contacts(
        pos, pairs, radii_m=R, material=material, contact_forces_N=F, fixed=fixed,
        masses_kg=mass_kg, tangential=tangential, damping=damping,
    )


# -- paper presets -----------------------------------------------------------------------
PAPER_PRESET_NOTES = """\
Assumptions of the paper presets (the text leaves them open; see docs/errata.md):

- material: the Sect. 4.1 glass (E = 63 GPa, ν = 0.23, ρ = 2500 kg/m³);
- bead radius R = 1.3 mm: the paper reads its beads' sizes as radii (Sect. 2.1's
  "R = 1 mm", m = 11e-6 kg, is its "1 mm" bead), and 1.3 mm is the upper end of the
  Sect. 4.1 fraction "1.0–1.3 mm";
- tangential stiffness: Mindlin no-slip, k_t = 8 G* a (k_t / k_n = 2(1 − ν)/(2 − ν) = 0.87);
- stress-to-force: W = σ (2R)² ("square"), shared among the contacts by statics;
- damping: stiffness-proportional, C = β K (the paper's "proportional to the contact
  stiffness"), β chosen for ζ = 1 % at 50 kHz;
- force chain: 8 particles (6 free), a 3-D zig-zag with bonds at 45° to the axis, each
  turned 150° about it from the last (no symmetry, so 18 distinct frequencies).

Result: tetrahedron 45.7 / 45.7 / 47.4 kHz at 30 kPa, 48.9 / 48.9 / 50.7 kHz at 45 kPa,
51.3 / 51.3 / 53.1 kHz at 60 kPa (inside 30–60 kHz); chain 14.3–64.9 kHz at 30 kPa,
15.3–69.4 kHz at 45 kPa, 16.1–72.8 kHz at 60 kPa (18 distinct, closest pair 0.32 % apart).
Without tangential stiffness (``tangential="none"``, R = 1 mm) the two mode families sit an
exact factor 2 apart (ω_z² = 2 k_n/m, ω_xy² = k_n/(2m)): 25.7–57.7 kHz over 30–60 kPa, a
reading of "30 to 60 kHz" that puts the horizontal pair just below the band; no
assumption with k_t = 0 fits both families inside it at all three loads, since F^{1/6}
adds another 12 % to the factor 2.
"""


def _paper_damping() -> RayleighDamping:
    return RayleighDamping(alpha_per_s=0.0, beta_s=2 * 0.01 / (2 * math.pi * 50e3))


def paper_tetrahedron(confining_stress_Pa: float = 45e3, **overrides) -> Structure:
    """The tetrahedron of the paper's Fig. 1 under ``confining_stress_Pa``.

    See :data:`PAPER_PRESET_NOTES` for every assumption; any keyword of
    :func:`tetrahedron` may be overridden.
    """
    kw = dict(radius_m=1.3e-3, material=_contact.GLASS, area_rule="square",
              tangential="mindlin", damping=_paper_damping())
    kw.update(overrides)
    return tetrahedron(confining_stress_Pa=confining_stress_Pa, **kw)


def paper_force_chain(confining_stress_Pa: float = 45e3, **overrides) -> Structure:
    """The 8-particle force chain of the paper's Fig. 2 under ``confining_stress_Pa``.

    See :data:`PAPER_PRESET_NOTES`; any keyword of :func:`force_chain` may be overridden.
    """
    kw = dict(radius_m=1.3e-3, material=_contact.GLASS, area_rule="square",
              geometry=ZigZag(angle_deg=45.0, twist_deg=150.0),
              tangential="mindlin", damping=_paper_damping())
    kw.update(overrides)
    return force_chain(8, confining_stress_Pa=confining_stress_Pa, **kw)
