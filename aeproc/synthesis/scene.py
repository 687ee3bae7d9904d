"""Scenes: declarative descriptions of synthetic shear experiments (TOML).

A scene says what a synthetic direct-shear test contains — grains, load, the
shear plane and its fiber bundle, the sensors and which of them to record, the
excitation mix, the fidelity knobs and a seed — and therefore which models
:func:`aeproc.synthesis.synth.synth` has to run (:meth:`Scene.plan`).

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
    convolution = "auto"              # "auto" | "fft" | "direct" (per-event templates)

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

from __future__ import annotations

import copy
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from aeproc.core.errors import AeprocError
from aeproc.synthesis._scene_fields import (
    _REQUIRED,
    CLASSES,
    EXCITATIONS,
    ROLES,
    STRUCTURES,
    BundleSpec,
    EventListSpec,
    ExcitationSpec,
    LoadSpec,
    MaterialSpec,
    PlaneSpec,
    PrecursorSpec,
    Role,
    SensorSpec,
    StructureSpec,
    SynthesisSpec,
    _choice,
    _int,
    _name,
    _names,
    _nonneg,
    _parse,
    _pos,
    _sensor,
    _table,
    _time,
    _tomlable,
)

__all__ = [
    "CLASSES", "EXCITATIONS", "ROLES", "STRUCTURES", "BundleSpec", "EventListSpec",
    "ExcitationSpec", "LoadSpec", "MaterialSpec", "Plan", "PlaneSpec", "PrecursorSpec",
    "Role", "Scene", "SensorSpec", "StructureSpec", "SynthesisSpec", "list_presets",
    "load_scene", "preset",
]


# --------------------------------------------------------------------------- plan


@dataclass(frozen=True)
class Plan:
    """Which models a scene needs — and nothing else runs.

    Attributes
    ----------
    sensors : tuple of str
        Sensor names that will be recorded.
    bundle : bool
        Run the fiber bundle (``models.shear_zone.fbm``).
    force : bool
        Build the shear-stress trace (needs the bundle).
    attenuation : bool
        Apply geometric spreading (``models.shear_zone.attenuation``) to AE sensors.
    structures : tuple of str
        Grain structures to build (``models.grain.structures``), only those whose fiber
        class can occur and only if an AE sensor is recorded.
    excitations : tuple of str
        Excitations to generate (``models.grain.excitation``).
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
    "seed": (_int(0), 0),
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
    >>> from aeproc.synthesis.scene import preset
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

        from aeproc.core._util import atomic_path

        with atomic_path(path) as tmp:
            head = f"# aeproc scene {self.name!r} (see aeproc.synthesis.scene for every key)\n"
            tmp.write_text(head + tomli_w.dumps(self.to_dict()))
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



# --------------------------------------------------------------------------- presets


def list_presets() -> list[str]:
    """Names of the shipped scene presets (``aeproc/synthesis/presets/*.toml``)."""
    root = resources.files("aeproc.synthesis") / "presets"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def preset(name: str) -> Scene:
    """Load the shipped scene preset ``name`` (see :func:`list_presets`)."""
    names = list_presets()
    if name not in names:
        raise AeprocError(f"Unknown scene preset {name!r}, must be one of: {', '.join(names)}")
    with resources.as_file(resources.files("aeproc.synthesis") / "presets" / f"{name}.toml") as p:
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
