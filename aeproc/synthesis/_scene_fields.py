"""Scene table specs: the checked value converters and one frozen dataclass per section.

Each section of a scene file (``[material]``, ``[load]``, ``[[sensors]]``, ...; the
layout is in :mod:`aeproc.synthesis.scene`) is a dataclass whose ``FIELDS`` map every TOML key
to ``(converter, default)``; :func:`_parse` checks one table against them. A
converter takes ``(dotted key, value)`` and returns the checked value or raises
:class:`ValueError` naming the key, echoing the value and saying what is allowed
(the numeric checks are those of :mod:`models._checks`). Import the public names
from :mod:`aeproc.synthesis.scene`.
"""

# ruff: noqa: N815  (field names carry their SI unit: fs_Hz, noise_rms_V, ...)
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from aeproc.io._common import ROLES
from models import _checks

Role = Literal["force", "lf", "hf"]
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


_num = _checks.number


def _int(minimum: int) -> Callable[[str, Any], int]:
    def conv(key: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"{key} must be an integer ≥ {minimum}, got {v!r}")
        return _checks.positive_int(key, v, minimum=minimum)

    return conv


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

    Both are the paper presets of ``models.grain.structures`` (tetrahedron of Fig. 1; the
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

    ``convolution`` is how an event's force meets the kernels (per-event templates):
    ``"auto"`` (default: the cheaper of the two below per batch of events), ``"fft"`` (the
    FFT convolution of ``scipy.signal.fftconvolve``, whose round-off is ~1e-16 of a
    waveform's peak, on every sample) or ``"direct"`` (the sums themselves, at the kept
    samples only). The three agree to ~1e-15 of a trace's peak (float64) and gave the same
    float32 sample records (``docs/performance.md``, synth).
    """

    templates: Literal["shared", "per_event"] = "per_event"
    friction_bank: int = 64
    template_tol: float = 1e-4
    max_template_s: float = 0.02
    filter_order: int = 4
    dtype: Literal["float32", "float64"] = "float32"
    convolution: Literal["fft", "direct", "auto"] = "auto"

    FIELDS: ClassVar[_FieldMap] = {
        "templates": (_choice(("per_event", "shared")), "per_event"),
        "friction_bank": (_int(1), 64),
        "template_tol": (_range(0.0, 1.0, "neither"), 1e-4),
        "max_template_s": (_pos, 0.02),
        "filter_order": (_int(1), 4),
        "dtype": (_choice(("float32", "float64")), "float32"),
        "convolution": (_choice(("auto", "fft", "direct")), "auto"),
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


# --------------------------------------------------------------------------- tables in and out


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
