"""Scenes: declarative descriptions of synthetic shear experiments (TOML).

A scene says what a synthetic direct-shear test contains — grains, load, the
shear plane and its fiber bundle, the sensors and which of them to record, the
excitation mix, the fidelity knobs and a seed — and therefore which models
:func:`aeproc.synth.synth` has to run (:meth:`Scene.plan`).

Scene file layout (every key is optional unless marked *required*; units in
the key names)::

    [scene]
    name = "glass-4mm-60kPa"          # required
    seed = 20140626                   # everything random derives from this
    duration_s = 10.0                 # required: length of the recording
    start_time = "2014-06-26T00:00:00Z"   # whole seconds keep MHz sample times exact
    start_displacement_m = 0.0        # record from this shear displacement on
    source = "bundle"                 # "bundle" (fiber-bundle events) | "list" ([events])
    channels = ["FORCE", "ACC", "PZT"]    # sensor names (or roles) to record; default all

    [material]                        # Sect. 4.1 soda-lime glass
    E_Pa = 63e9
    nu = 0.23
    density_kg_m3 = 2500.0
    grain_radius_m = 2.05e-3

    [load]
    normal_stress_Pa = 60e3           # required
    displacement_rate_m_per_s = 3.3e-5

    [plane]
    length_m = 0.15
    width_m = 0.15

    [bundle]                          # used when source = "bundle"
    N = 1225                          # required; a perfect square (lattice)
    m = 2.0                           # Weibull modulus
    lam = 1.0                         # Weibull scale of the strain thresholds
    rule = "range"                    # strong/weak rule: "range" | "quantile"
    strong_fraction = 0.1             # quantile rule
    range_factor = 0.9                # range rule: strong if t > 0.9 t_max
    displacement_per_strain_m = 2.4e-4    # strain scale: u = ε · this
    residual_stress_ratio = 0.4       # mean residual shear stress / normal stress

    [events]                          # used when source = "list"
    time_s = [0.1, 0.2]               # required; onset times
    source_energy = [1.0, 4.0]        # bundle energy units (E t²/2); scalar broadcasts
    fiber_class = ["weak", "strong"]  # "weak" | "strong"; scalar broadcasts
    x_m = 0.0                         # source position on the plane
    y_m = 0.0

    [structures]
    strong = "force_chain"            # structure excited by strong-fiber events
    weak = "tetrahedron"              # ... and by weak-fiber events
    radius_m = 1e-3                   # grains of the structures; 0: material.grain_radius_m

    [excitation]
    collision_fraction = 0.5          # share of events excited by a collision (rest: friction)
    impact_speed_m_s = 0.05           # collision speed of a reference-energy event
    friction_duration_s = 130e-6
    friction_rms_force_N = 0.1        # rms friction force of a reference-energy event
    friction_band_Hz = [1e3, 400e3]
    friction_window = "hamming"       # "hamming" | "none"
    reference_energy = 0.0            # 0: the mean source energy of the bundle (1 for lists)

    [synthesis]                       # fidelity knobs (see benchmarks/bench_synth.py)
    templates = "per_event"           # "per_event" (each event's own force) | "shared"
    friction_bank = 64                # friction realisations in the shared bank
    template_tol = 1e-4               # template ends where |w| stays below tol · peak
    max_template_s = 0.02             # longest template (ring-down of the force chain)
    filter_order = 4                  # causal Butterworth order of each sensor's band
    dtype = "float32"                 # "float32" | "float64"

    [[sensors]]
    name = "FORCE"                    # required; becomes the trace's channel code
    role = "force"                    # required: "force" | "lf" | "hf"
    fs_Hz = 1620.0                    # required
    calibration_N_per_V = 200.0       # force sensors only
    noise_rms_V = 5e-3

    [[sensors]]
    name = "ACC"
    role = "lf"
    fs_Hz = 50e3
    position_m = [0.0, 0.0, 0.05]     # z = height above the shear plane (r0)
    quantity = "acceleration"         # what the sensor converts: "acceleration" | "velocity"
    sensitivity = 0.92e-3             # V per unit of quantity (V/(m/s²) or V/(m/s))
    preamp_gain_dB = 0.0
    band_Hz = [0.0, 20e3]             # lo = 0: low-pass
    coupling = 1e-3                   # sensor / grain motion for an event at distance r0
    noise_rms_V = 2e-4
    threshold_V = 2e-3                # detection threshold (truth V·s uses its hit window)
    hdt_s = 2e-4                      # hit definition time of that hit window
    cone_half_angle_deg = 0.0         # 0: no detection cone
    lsb_V = 0.0                       # ADC step (V); 0: no quantisation (any role)

    [precursor]                       # optional: extra weak events before strong events
    window_s = 0.3
    rate_Hz = 100.0

A scene is validated on load: every error names the file, the key and what
is allowed. Presets for the paper's tests ship with the package
(:func:`list_presets`, :func:`preset`).
"""

# ruff: noqa: N815  (field names carry their SI unit: fs_Hz, noise_rms_V, ...)
from __future__ import annotations

import copy
import dataclasses
import os
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from aeproc.errors import AeprocError
from models import _checks

Role = Literal["force", "lf", "hf"]
ROLES: tuple[str, ...] = ("force", "lf", "hf")
STRUCTURES: tuple[str, ...] = ("tetrahedron", "force_chain")
EXCITATIONS: tuple[str, ...] = ("collision", "friction")
CLASSES: tuple[str, ...] = ("strong", "weak")

_REQUIRED = object()
_FieldMap = dict[str, tuple[Callable, Any]]


# --------------------------------------------------------------------------- converters
# Each converter takes (dotted key, value) and returns the checked value or raises
# ValueError naming the key, echoing the value and saying what is allowed.


def _pos(key: str, v: Any) -> float:
    return _checks.positive(key, _num(key, v))


def _nonneg(key: str, v: Any) -> float:
    return _checks.positive(key, _num(key, v), allow_zero=True)


def _num(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"{key} must be a number, got {v!r}")
    return float(v)


def _int(minimum: int) -> Callable[[str, Any], int]:
    def conv(key: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"{key} must be an integer ≥ {minimum}, got {v!r}")
        return _checks.positive_int(key, v, minimum=minimum)

    return conv


def _seed(key: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ValueError(f"{key} must be an integer ≥ 0, got {v!r}")
    return v


def _range(lo: float, hi: float, closed: str = "both") -> Callable[[str, Any], float]:
    def conv(key: str, v: Any) -> float:
        return _checks.in_range(key, _num(key, v), lo, hi, closed=closed)

    return conv


def _choice(allowed: tuple[str, ...]) -> Callable[[str, Any], str]:
    def conv(key: str, v: Any) -> str:
        return _checks.choice(key, v, allowed)

    return conv


def _str(key: str, v: Any) -> str:
    if not isinstance(v, str) or not v.strip():
        raise ValueError(f"{key} must be a non-empty string, got {v!r}")
    return v


def _name(key: str, v: Any) -> str:
    v = _str(key, v)
    if not all(c.isalnum() or c in "_-" for c in v):
        raise ValueError(f"{key} may hold letters, digits, '_' and '-' only, got {v!r}")
    return v


def _time(key: str, v: Any) -> str:
    from obspy import UTCDateTime

    if not isinstance(v, str):
        raise ValueError(f"{key} must be an ISO-8601 UTC time string, got {v!r}")
    try:
        UTCDateTime(v)
    except Exception:
        raise ValueError(f"{key} must be an ISO-8601 UTC time string, got {v!r}") from None
    return v


def _vec3(key: str, v: Any) -> tuple[float, float, float]:
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise ValueError(f"{key} must be a list of 3 numbers [x, y, z] in m, got {v!r}")
    x, y, z = (_num(f"{key}[{i}]", c) for i, c in enumerate(v))
    _checks.positive(f"{key}[2] (height above the shear plane)", z)
    return (x, y, z)


def _band(key: str, v: Any) -> tuple[float, float]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise ValueError(f"{key} must be a list [lo_Hz, hi_Hz], got {v!r}")
    lo = _nonneg(f"{key}[0]", v[0])
    hi = _pos(f"{key}[1]", v[1])
    if not lo < hi:
        raise ValueError(f"{key} must satisfy lo < hi, got {v!r}")
    return (lo, hi)


def _names(key: str, v: Any) -> tuple[str, ...]:
    if not isinstance(v, list | tuple) or not v:
        raise ValueError(f"{key} must be a non-empty list of sensor names or roles, got {v!r}")
    return tuple(_str(f"{key}[{i}]", c) for i, c in enumerate(v))


def _floats(key: str, v: Any) -> tuple[float, ...] | float:
    if isinstance(v, list | tuple):
        return tuple(_num(f"{key}[{i}]", c) for i, c in enumerate(v))
    return _num(key, v)


def _classes(key: str, v: Any) -> tuple[str, ...] | str:
    if isinstance(v, list | tuple):
        return tuple(_checks.choice(f"{key}[{i}]", c, CLASSES) for i, c in enumerate(v))
    return _checks.choice(key, v, CLASSES)


def _parse(cls: type, raw: Any, where: str, fields: dict[str, tuple[Callable, Any]]) -> Any:
    """Check one TOML table against ``fields`` and build ``cls`` from it."""
    if not isinstance(raw, Mapping):
        raise ValueError(f"[{where}] must be a table, got {raw!r}")
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        raise ValueError(
            f"[{where}] has unknown key {unknown[0]!r}; allowed keys: {', '.join(fields)}"
        )
    out = {}
    for key, (conv, default) in fields.items():
        if key in raw:
            out[key] = conv(f"{where}.{key}", raw[key])
        elif default is _REQUIRED:
            raise ValueError(f"[{where}] is missing the required key {key!r}")
        else:
            out[key] = default
    return cls(**out)


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class MaterialSpec:
    """Grain material and size (Sect. 4.1 soda-lime glass by default)."""

    E_Pa: float = 63e9
    nu: float = 0.23
    density_kg_m3: float = 2500.0
    grain_radius_m: float = 0.575e-3

    FIELDS: ClassVar[_FieldMap] = {
        "E_Pa": (_pos, 63e9),
        "nu": (_range(-1.0, 0.5, "neither"), 0.23),
        "density_kg_m3": (_pos, 2500.0),
        "grain_radius_m": (_pos, 0.575e-3),
    }


@dataclass(frozen=True)
class LoadSpec:
    """Normal stress (Pa) and shear displacement rate (m/s) of the test."""

    normal_stress_Pa: float
    displacement_rate_m_per_s: float = 3.3e-5

    FIELDS: ClassVar[_FieldMap] = {
        "normal_stress_Pa": (_pos, _REQUIRED),
        "displacement_rate_m_per_s": (_pos, 3.3e-5),
    }


@dataclass(frozen=True)
class PlaneSpec:
    """The shear plane Σ (m); its area is the shear area of the force channel."""

    length_m: float = 0.15
    width_m: float = 0.15

    FIELDS: ClassVar[_FieldMap] = {"length_m": (_pos, 0.15), "width_m": (_pos, 0.15)}

    @property
    def area_m2(self) -> float:
        """Shear area (m²)."""
        return self.length_m * self.width_m


@dataclass(frozen=True)
class BundleSpec:
    """The annealed fiber bundle and its mapping to displacement and stress.

    ``displacement_per_strain_m`` is the strain scale: bundle strain ε (dimensionless,
    thresholds in units of ``lam``) is shear displacement ``u = ε ·
    displacement_per_strain_m``, hence time ``u / displacement_rate``. The shear stress
    in Pa is the bundle stress τ(ε) = E(Nε − Σt) scaled so that its residual (N → ∞,
    ε → ∞) mean equals ``residual_stress_ratio × normal_stress``.
    """

    N: int
    m: float = 2.0
    lam: float = 1.0
    rule: Literal["range", "quantile"] = "range"
    strong_fraction: float = 0.1
    range_factor: float = 0.9
    displacement_per_strain_m: float = 2.4e-4
    residual_stress_ratio: float = 0.4

    FIELDS: ClassVar[_FieldMap] = {
        "N": (_int(1), _REQUIRED),
        "m": (_pos, 2.0),
        "lam": (_pos, 1.0),
        "rule": (_choice(("range", "quantile")), "range"),
        "strong_fraction": (_range(0.0, 1.0, "neither"), 0.1),
        "range_factor": (_range(0.0, 1.0, "neither"), 0.9),
        "displacement_per_strain_m": (_pos, 2.4e-4),
        "residual_stress_ratio": (_pos, 0.4),
    }

    @property
    def n_side(self) -> int:
        """Fibers per side of the square lattice."""
        return round(np.sqrt(self.N))

    @property
    def mean_energy(self) -> float:
        """Mean source energy per break, E⟨t²⟩/2 = λ² Γ(1 + 2/m)/2 (E = 1)."""
        from scipy.special import gamma

        return 0.5 * self.lam**2 * float(gamma(1.0 + 2.0 / self.m))

    @property
    def residual_stress_per_fiber(self) -> float:
        """Residual mean stress per fiber (E = 1): the mean renewal age ⟨t²⟩/(2⟨t⟩)."""
        from scipy.special import gamma

        return self.lam * float(gamma(1.0 + 2.0 / self.m) / (2.0 * gamma(1.0 + 1.0 / self.m)))


@dataclass(frozen=True)
class EventListSpec:
    """Explicit events (``source = "list"``): times, energies, classes, positions."""

    time_s: tuple[float, ...]
    source_energy: tuple[float, ...] | float = 1.0
    fiber_class: tuple[str, ...] | str = "weak"
    x_m: tuple[float, ...] | float = 0.0
    y_m: tuple[float, ...] | float = 0.0

    FIELDS: ClassVar[_FieldMap] = {
        "time_s": (_floats, _REQUIRED),
        "source_energy": (_floats, 1.0),
        "fiber_class": (_classes, "weak"),
        "x_m": (_floats, 0.0),
        "y_m": (_floats, 0.0),
    }

    def arrays(self) -> dict[str, np.ndarray]:
        """The events as equal-length arrays (scalars broadcast), sorted by time."""
        t = np.atleast_1d(np.asarray(self.time_s, dtype=float))
        n = t.size
        out = {"time_s": t}
        for key, dtype in (("source_energy", float), ("x_m", float), ("y_m", float),
                           ("fiber_class", object)):
            v = np.asarray(getattr(self, key), dtype=dtype)
            out[key] = np.broadcast_to(v, (n,)).copy() if v.ndim == 0 else v
        order = np.argsort(t, kind="stable")
        return {k: v[order] for k, v in out.items()}


@dataclass(frozen=True)
class StructureSpec:
    """Which grain structure each fiber class excites.

    Both are the paper presets of ``models.structures`` (tetrahedron of Fig. 1; the
    8-particle zig-zag force chain of Fig. 2) built with the scene's material and
    normal stress and grains of radius ``radius_m`` (0: ``material.grain_radius_m``);
    the colliding grains have the same radius. Frequencies scale as 1/R.
    """

    def grain_radius_m(self, material: MaterialSpec) -> float:
        """Radius (m) of the structures' grains."""
        return self.radius_m if self.radius_m > 0 else material.grain_radius_m

    strong: Literal["tetrahedron", "force_chain"] = "force_chain"
    weak: Literal["tetrahedron", "force_chain"] = "tetrahedron"
    radius_m: float = 0.0

    FIELDS: ClassVar[_FieldMap] = {
        "strong": (_choice(STRUCTURES), "force_chain"),
        "weak": (_choice(STRUCTURES), "tetrahedron"),
        "radius_m": (_nonneg, 0.0),
    }

    def for_class(self, fiber_class: str) -> str:
        """Structure name excited by ``fiber_class`` ("strong" or "weak")."""
        return self.strong if fiber_class == "strong" else self.weak


@dataclass(frozen=True)
class ExcitationSpec:
    """The excitation mix and the reference excitations (collision, friction)."""

    collision_fraction: float = 0.5
    impact_speed_m_s: float = 0.05
    friction_duration_s: float = 130e-6
    friction_rms_force_N: float = 0.1
    friction_band_Hz: tuple[float, float] = (1e3, 400e3)
    friction_window: Literal["hamming", "none"] = "hamming"
    reference_energy: float = 0.0

    FIELDS: ClassVar[_FieldMap] = {
        "collision_fraction": (_range(0.0, 1.0), 0.5),
        "impact_speed_m_s": (_pos, 0.05),
        "friction_duration_s": (_pos, 130e-6),
        "friction_rms_force_N": (_pos, 0.1),
        "friction_band_Hz": (_band, (1e3, 400e3)),
        "friction_window": (_choice(("hamming", "none")), "hamming"),
        "reference_energy": (_nonneg, 0.0),
    }

    @property
    def kinds(self) -> tuple[str, ...]:
        """Excitations with a non-zero share, in the order (collision, friction)."""
        kinds = []
        if self.collision_fraction > 0:
            kinds.append("collision")
        if self.collision_fraction < 1:
            kinds.append("friction")
        return tuple(kinds)


@dataclass(frozen=True)
class SynthesisSpec:
    """Fidelity knobs of the synthesis (measured in ``benchmarks/bench_synth.py``).

    ``templates = "per_event"`` (default, accurate) gives every event its own force — the
    Hertz collision at its own speed v_ref √(E/E_ref), a fresh friction realisation — all
    convolved with the reused (exact) structure kernels. ``"shared"`` scales one template
    per structure × excitation × sensor (friction: one of ``friction_bank`` realisations):
    faster for dense scenes, but a collision template ignores the speed dependence of the
    contact time (t_c ∝ v^-1/5), which changes HF V·s by ~10 % (median) for the energy
    spread of a bundle.
    """

    templates: Literal["shared", "per_event"] = "per_event"
    friction_bank: int = 64
    template_tol: float = 1e-4
    max_template_s: float = 0.02
    filter_order: int = 4
    dtype: Literal["float32", "float64"] = "float32"

    FIELDS: ClassVar[_FieldMap] = {
        "templates": (_choice(("per_event", "shared")), "per_event"),
        "friction_bank": (_int(1), 64),
        "template_tol": (_range(0.0, 1.0, "neither"), 1e-4),
        "max_template_s": (_pos, 0.02),
        "filter_order": (_int(1), 4),
        "dtype": (_choice(("float32", "float64")), "float32"),
    }


@dataclass(frozen=True)
class SensorSpec:
    """One sensor: role, sampling, position, conversion to volts, band, noise."""

    name: str
    role: Role
    fs_Hz: float
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.05)
    quantity: Literal["acceleration", "velocity"] = "acceleration"
    sensitivity: float = 1.0
    preamp_gain_dB: float = 0.0
    band_Hz: tuple[float, float] | None = None
    coupling: float = 1e-3
    noise_rms_V: float = 1e-4
    threshold_V: float = 1e-3
    hdt_s: float = 2e-4
    cone_half_angle_deg: float = 0.0
    lsb_V: float = 0.0
    calibration_N_per_V: float = 200.0

    _AE_KEYS: ClassVar[tuple[str, ...]] = (
        "position_m", "quantity", "sensitivity", "preamp_gain_dB", "band_Hz", "coupling",
        "threshold_V", "hdt_s", "cone_half_angle_deg",
    )
    FIELDS: ClassVar[_FieldMap] = {
        "name": (_name, _REQUIRED),
        "role": (_choice(ROLES), _REQUIRED),
        "fs_Hz": (_pos, _REQUIRED),
        "position_m": (_vec3, (0.0, 0.0, 0.05)),
        "quantity": (_choice(("acceleration", "velocity")), "acceleration"),
        "sensitivity": (_pos, 1.0),
        "preamp_gain_dB": (_range(-200.0, 200.0), 0.0),
        "band_Hz": (_band, None),
        "coupling": (_pos, 1e-3),
        "noise_rms_V": (_nonneg, 1e-4),
        "threshold_V": (_pos, 1e-3),
        "hdt_s": (_pos, 2e-4),
        "cone_half_angle_deg": (_range(0.0, 90.0, "left"), 0.0),
        "lsb_V": (_nonneg, 0.0),
        "calibration_N_per_V": (_pos, 200.0),
    }

    @property
    def gain(self) -> float:
        """Linear preamplifier gain 10^(dB/20)."""
        return float(10.0 ** (self.preamp_gain_dB / 20.0))

    @property
    def is_ae(self) -> bool:
        """True for acoustic sensors (roles lf and hf)."""
        return self.role != "force"


@dataclass(frozen=True)
class PrecursorSpec:
    """Extra weak (HF) events at ``rate_Hz`` in the ``window_s`` before each strong event."""

    window_s: float = 0.3
    rate_Hz: float = 100.0

    FIELDS: ClassVar[_FieldMap] = {"window_s": (_pos, 0.3), "rate_Hz": (_pos, 100.0)}


# --------------------------------------------------------------------------- plan


@dataclass(frozen=True)
class Plan:
    """Which models a scene needs — and nothing else runs.

    Attributes
    ----------
    sensors : tuple of str
        Sensor names that will be recorded.
    bundle : bool
        Run the fiber bundle (``models.fbm``).
    force : bool
        Build the shear-stress trace (needs the bundle).
    attenuation : bool
        Apply geometric spreading (``models.attenuation``) to AE sensors.
    structures : tuple of str
        Grain structures to build (``models.structures``), only those whose fiber
        class can occur and only if an AE sensor is recorded.
    excitations : tuple of str
        Excitations to generate (``models.excitation``).
    templates : tuple of (structure, excitation, sensor)
        The waveform templates (impulse responses × excitation × sensor band).
    """

    sensors: tuple[str, ...]
    bundle: bool
    force: bool
    attenuation: bool
    structures: tuple[str, ...]
    excitations: tuple[str, ...]
    templates: tuple[tuple[str, str, str], ...]


# --------------------------------------------------------------------------- scene

_SCENE_FIELDS = {
    "name": (_name, _REQUIRED),
    "seed": (_seed, 0),
    "duration_s": (_pos, _REQUIRED),
    "start_time": (_time, "2014-06-26T00:00:00Z"),
    "start_displacement_m": (_nonneg, 0.0),
    "source": (_choice(("bundle", "list")), "bundle"),
    "channels": (_names, None),
}
_TABLES = ("scene", "material", "load", "plane", "bundle", "events", "structures",
           "excitation", "synthesis", "sensors", "precursor")


@dataclass(frozen=True)
class Scene:
    """A validated synthetic shear experiment; see the module docstring for the file.

    Build with :meth:`from_toml` (file), :func:`preset` (shipped) or :meth:`from_dict`;
    derive variants with :meth:`updated`. Immutable.

    Examples
    --------
    >>> from aeproc.scene import preset
    >>> s = preset("glass-4mm-60kPa")
    >>> s.bundle.N, s.load.normal_stress_Pa
    (1225, 60000.0)
    >>> s.updated({"scene": {"channels": ["force"]}}).plan().structures
    ()
    """

    name: str
    duration_s: float
    load: LoadSpec
    sensors: tuple[SensorSpec, ...]
    seed: int = 0
    start_time: str = "2014-06-26T00:00:00Z"
    start_displacement_m: float = 0.0
    source: Literal["bundle", "list"] = "bundle"
    channels: tuple[str, ...] | None = None
    material: MaterialSpec = field(default_factory=MaterialSpec)
    plane: PlaneSpec = field(default_factory=PlaneSpec)
    bundle: BundleSpec | None = None
    events: EventListSpec | None = None
    structures: StructureSpec = field(default_factory=StructureSpec)
    excitation: ExcitationSpec = field(default_factory=ExcitationSpec)
    synthesis: SynthesisSpec = field(default_factory=SynthesisSpec)
    precursor: PrecursorSpec | None = None
    origin: str = field(default="<dict>", compare=False)

    # ------------------------------------------------------------------ building
    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], *, origin: str = "<dict>") -> Scene:
        """Validate a scene given as nested dicts (the TOML structure)."""
        try:
            return cls._from_dict(raw, origin)
        except AeprocError:
            raise
        except ValueError as exc:
            raise AeprocError(f"scene {origin}: {exc}") from None

    @classmethod
    def _from_dict(cls, raw: Mapping[str, Any], origin: str) -> Scene:
        if not isinstance(raw, Mapping):
            raise ValueError(f"a scene must be a table of tables, got {type(raw).__name__}")
        unknown = sorted(set(raw) - set(_TABLES))
        if unknown:
            raise ValueError(f"unknown table [{unknown[0]}]; allowed tables: {', '.join(_TABLES)}")
        if "scene" not in raw:
            raise ValueError("missing the required table [scene]")
        if "load" not in raw:
            raise ValueError("missing the required table [load]")
        head = _parse(dict, raw["scene"], "scene", _SCENE_FIELDS)
        sensors_raw = raw.get("sensors")
        if not isinstance(sensors_raw, list) or not sensors_raw:
            raise ValueError("[[sensors]] must list at least one sensor")
        sensors = tuple(_sensor(s, i) for i, s in enumerate(sensors_raw))
        names = [s.name for s in sensors]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"sensors.name {dup[0]!r} is used twice; names must be unique")
        parts = {
            "material": MaterialSpec, "load": LoadSpec, "plane": PlaneSpec,
            "bundle": BundleSpec, "events": EventListSpec, "structures": StructureSpec,
            "excitation": ExcitationSpec, "synthesis": SynthesisSpec,
            "precursor": PrecursorSpec,
        }
        kw = {k: _parse(c, raw[k], k, c.FIELDS) for k, c in parts.items() if k in raw}
        for k in ("material", "plane", "structures", "excitation", "synthesis"):
            kw.setdefault(k, parts[k]())
        scene = cls(sensors=sensors, origin=origin, **head, **kw)
        scene._check_consistency()
        return scene

    def _check_consistency(self) -> None:
        if self.source == "bundle":
            if self.bundle is None:
                raise ValueError("scene.source = 'bundle' needs a [bundle] table (with N)")
            n = self.bundle.N
            if self.bundle.n_side**2 != n:
                raise ValueError(f"bundle.N must be a perfect square (square lattice), got {n}")
        else:
            if self.events is None:
                raise ValueError("scene.source = 'list' needs an [events] table (with time_s)")
            self._check_events()
        if self.channels is not None:
            known = {s.name for s in self.sensors} | set(ROLES)
            for c in self.channels:
                if c not in known:
                    raise ValueError(
                        f"scene.channels entry {c!r} names no sensor; allowed: "
                        f"{', '.join(sorted(known))}"
                    )
        recorded = self.recorded_sensors()
        if not recorded:
            raise ValueError("scene.channels selects no sensor")
        if self.source == "list" and any(s.role == "force" for s in recorded):
            raise ValueError(
                "a force channel needs the bundle stress: use scene.source = 'bundle' or drop "
                "the force sensor from scene.channels"
            )
        for s in recorded:
            if s.is_ae:
                nyq = s.fs_Hz / 2
                if s.band_Hz is not None and s.band_Hz[1] >= nyq:
                    raise ValueError(
                        f"sensors {s.name!r}: band_Hz upper edge {s.band_Hz[1]:g} Hz must lie "
                        f"below the Nyquist frequency fs_Hz/2 = {nyq:g} Hz"
                    )
        if self.duration_s * max(s.fs_Hz for s in recorded) > 2**31:
            raise ValueError(
                f"scene.duration_s = {self.duration_s:g} s gives more than 2³¹ samples; "
                "shorten it or lower fs_Hz"
            )

    def _check_events(self) -> None:
        ev = self.events
        lengths = {
            k: len(v) for k in ("source_energy", "fiber_class", "x_m", "y_m")
            if isinstance(v := getattr(ev, k), tuple)
        }
        n = len(ev.time_s)
        for k, m in lengths.items():
            if m != n:
                raise ValueError(f"events.{k} has {m} entries but events.time_s has {n}")
        a = ev.arrays()
        if np.any(a["time_s"] < 0) or np.any(a["time_s"] >= self.duration_s):
            raise ValueError(
                f"events.time_s must lie in [0, duration_s = {self.duration_s:g}) s"
            )
        if np.any(a["source_energy"] <= 0):
            raise ValueError("events.source_energy must be > 0")
        half_l, half_w = self.plane.length_m / 2, self.plane.width_m / 2
        if np.any(np.abs(a["x_m"]) > half_l) or np.any(np.abs(a["y_m"]) > half_w):
            raise ValueError(
                f"events.x_m / y_m must lie on the plane (|x| ≤ {half_l:g}, |y| ≤ {half_w:g} m)"
            )

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> Scene:
        """Read and validate a scene TOML file."""
        p = Path(path)
        try:
            with open(p, "rb") as fh:
                raw = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise AeprocError(f"scene {p}: not valid TOML: {exc}") from None
        return cls.from_dict(raw, origin=str(p))

    def to_dict(self) -> dict[str, Any]:
        """The scene as the nested dicts of its TOML file (None values left out)."""
        head = {k: getattr(self, k) for k in _SCENE_FIELDS}
        out: dict[str, Any] = {"scene": head}
        for k in _TABLES[1:]:
            v = getattr(self, k)
            if k == "sensors":
                out[k] = [_table(s) for s in v]
            elif v is not None:
                out[k] = _table(v)
        out["scene"] = {k: _tomlable(v) for k, v in head.items() if v is not None}
        return out

    def dump(self, path: str | os.PathLike[str]) -> Path:
        """Write the scene as TOML (atomically); return the path."""
        import tomli_w

        from aeproc._util import atomic_path

        with atomic_path(path) as tmp:
            tmp.write_text(f"# aeproc scene {self.name!r} (see aeproc.scene for every key)\n"
                           + tomli_w.dumps(self.to_dict()))
        return Path(path)

    def updated(self, changes: Mapping[str, Any]) -> Scene:
        """Return a new scene with ``changes`` deep-merged into its tables.

        ``changes`` has the TOML structure, e.g. ``{"scene": {"duration_s": 2.0}}``;
        a ``sensors`` entry may be a list (replaces all) or a dict keyed by sensor
        name (merged into that sensor).
        """
        raw = self.to_dict()
        for table, value in changes.items():
            if table == "sensors" and isinstance(value, Mapping):
                by_name = {s["name"]: s for s in raw["sensors"]}
                for name, upd in value.items():
                    if name not in by_name:
                        raise AeprocError(
                            f"scene {self.name}: no sensor {name!r} to update; sensors: "
                            f"{', '.join(by_name)}"
                        )
                    by_name[name].update(upd)
            elif isinstance(value, Mapping) and isinstance(raw.get(table), dict):
                raw[table].update(copy.deepcopy(dict(value)))
            elif value is None:
                raw.pop(table, None)
            else:
                raw[table] = copy.deepcopy(value)
        return Scene.from_dict(raw, origin=f"{self.origin} (updated)")

    # ------------------------------------------------------------------ queries
    @property
    def start_ns(self) -> int:
        """Start of the recording as integer ns since the epoch (exact)."""
        from obspy import UTCDateTime

        return UTCDateTime(self.start_time).ns

    def sensor(self, name: str) -> SensorSpec:
        """The sensor called ``name``."""
        for s in self.sensors:
            if s.name == name:
                return s
        raise AeprocError(
            f"scene {self.name}: no sensor {name!r}; sensors: "
            f"{', '.join(s.name for s in self.sensors)}"
        )

    def recorded_sensors(self) -> tuple[SensorSpec, ...]:
        """Sensors selected by ``scene.channels`` (by name or by role); all if unset."""
        if self.channels is None:
            return self.sensors
        want = set(self.channels)
        return tuple(s for s in self.sensors if s.name in want or s.role in want)

    def possible_classes(self) -> tuple[str, ...]:
        """Fiber classes that can occur: both for a bundle, the listed ones for a list."""
        if self.source == "bundle":
            return CLASSES
        fc = self.events.arrays()["fiber_class"]
        extra = ("weak",) if self.precursor is not None else ()
        return tuple(c for c in CLASSES if c in set(fc) | set(extra))

    def plan(self) -> Plan:
        """Which models the recorded channels need (see :class:`Plan`)."""
        rec = self.recorded_sensors()
        ae = [s for s in rec if s.is_ae]
        force = any(s.role == "force" for s in rec)
        structures: tuple[str, ...] = ()
        excitations: tuple[str, ...] = ()
        templates: tuple[tuple[str, str, str], ...] = ()
        if ae:
            used = {self.structures.for_class(c) for c in self.possible_classes()}
            structures = tuple(s for s in STRUCTURES if s in used)
            excitations = self.excitation.kinds
            templates = tuple(
                (st, ex, s.name) for st in structures for ex in excitations for s in ae
            )
        return Plan(
            sensors=tuple(s.name for s in rec),
            bundle=self.source == "bundle",
            force=force,
            attenuation=bool(ae),
            structures=structures,
            excitations=excitations,
            templates=templates,
        )

    @property
    def reference_energy(self) -> float:
        """Source energy that maps to the reference excitation (bundle energy units)."""
        if self.excitation.reference_energy > 0:
            return self.excitation.reference_energy
        return self.bundle.mean_energy if self.bundle is not None else 1.0


def _sensor(raw: Any, i: int) -> SensorSpec:
    where = f"sensors.{i}" if not (isinstance(raw, Mapping) and "name" in raw) else \
        f"sensors.{raw['name']}"
    s = _parse(SensorSpec, raw, where, SensorSpec.FIELDS)
    if s.role == "force":
        bad = [k for k in SensorSpec._AE_KEYS if k in raw]
        if bad:
            raise ValueError(
                f"[{where}] key {bad[0]!r} applies to lf/hf sensors only; a force sensor takes "
                "name, role, fs_Hz, calibration_N_per_V, noise_rms_V"
            )
    elif "calibration_N_per_V" in raw:
        raise ValueError(f"[{where}] key 'calibration_N_per_V' applies to force sensors only")
    return s


def _tomlable(v: Any) -> Any:
    if isinstance(v, tuple):
        return [_tomlable(x) for x in v]
    return v


def _table(obj: Any) -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if v is not None:
            out[f.name] = _tomlable(v)
    if isinstance(obj, SensorSpec) and obj.role == "force":
        out = {k: v for k, v in out.items() if k not in SensorSpec._AE_KEYS}
    elif isinstance(obj, SensorSpec):
        out.pop("calibration_N_per_V", None)
    return out


# --------------------------------------------------------------------------- presets


def list_presets() -> list[str]:
    """Names of the shipped scene presets (``aeproc/presets/*.toml``)."""
    root = resources.files("aeproc") / "presets"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def preset(name: str) -> Scene:
    """Load the shipped scene preset ``name`` (see :func:`list_presets`)."""
    names = list_presets()
    if name not in names:
        raise AeprocError(f"Unknown scene preset {name!r}, must be one of: {', '.join(names)}")
    with resources.as_file(resources.files("aeproc") / "presets" / f"{name}.toml") as p:
        return Scene.from_toml(p)


def load_scene(scene: str | os.PathLike[str] | Scene) -> Scene:
    """A :class:`Scene` from a scene, a TOML path or a preset name."""
    if isinstance(scene, Scene):
        return scene
    p = Path(scene)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise FileNotFoundError(f"scene file not found: {p}")
        return Scene.from_toml(p)
    return preset(str(scene))
