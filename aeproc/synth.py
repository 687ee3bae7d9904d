"""Synthetic shear experiments: scene → Stream + truth catalog + experiment file.

:func:`synth` runs only the models its scene's channels need (:meth:`aeproc.scene.Scene.plan`):

1. **Sources.** The annealed fiber bundle (``models.fbm.simulate``) up to the strain at
   the end of the record; bundle strain ε is shear displacement ``u = ε ·
   displacement_per_strain_m`` and time ``(u − start_displacement_m) / rate``. Each break
   is one source event at its fiber's lattice site, with energy E t²/2 and its class
   (strong/weak). Or an explicit list (``source = "list"``). An optional ``[precursor]``
   adds weak events at ``rate_Hz`` during the ``window_s`` before every strong event.
2. **Force channel** (role ``force``): the bundle stress τ(ε) = E(Nε − Σt) on the
   sample grid, scaled so that its residual mean is ``residual_stress_ratio ×
   normal_stress`` — a break of threshold t drops the stress by ``t × stress_scale_Pa``
   — times the shear area, divided by the force calibration (N/V), plus white noise.
3. **AE channels** (roles ``lf``, ``hf``): each event's received energy is its source
   energy × the spherical-spreading factor (r0/r)² (``models.attenuation``), zero outside
   the detection cone; its amplitude is √(received / reference energy) times the
   template of its structure (strong → force chain, weak → tetrahedron by default) and
   excitation (collision with probability ``collision_fraction``, else friction) for that
   sensor (:mod:`aeproc.synth_waveforms`: response, causal Butterworth band, coupling ×
   sensitivity × preamp gain). Onsets are placed on each sensor's sample grid
   (sample-exact); overlapping events add; band-limited Gaussian noise of rms
   ``noise_rms_V`` is added; an optional ADC step ``lsb_V`` quantises the record.
4. **Truth.** One row per source event and AE sensor: onset sample and ns, source and
   received energy, class, structure, excitation, the clean waveform's peak and SNR, and
   the features of the clean waveform over its own hit window (threshold ``threshold_V``,
   ``hdt_s``) — ``signal_strength_Vs`` (V·s), ``energy_V2s``, first threshold crossing —
   and whether the event is isolated from every other event that rises above the noise.

Randomness: one ``numpy.random.Generator`` (from ``scene.seed`` unless given) is split
into independent child streams for the bundle, the class/excitation draws, the
precursor, the friction bank, per-event draws and each sensor's noise, so that
recording one more channel leaves the others unchanged.

What it simplifies: sources are points on the plane Σ; propagation is spreading only
(Sect. 3.2: no travel time, no intrinsic absorption or scattering, no dispersion); the
force of an event scales with √energy (collision speed, friction rms) — each event gets its
own force (``templates = "per_event"``, default) or a shared template scaled by √energy
(``"shared"``); friction realisations of one event at two sensors differ when their
internal model rates differ.
"""

# ruff: noqa: N802, N815  (unit suffixes such as _Pa are the project convention)
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from aeproc import synth_waveforms as sw
from aeproc._util import get_logger
from aeproc._version import __version__
from aeproc.errors import AeprocError
from aeproc.scene import Plan, Scene, SensorSpec, load_scene

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Stream

log = get_logger(__name__)

__all__ = ["SynthResult", "synth", "write"]

#: Names of the child random streams, in spawn order (append only: keeps old seeds valid).
_STREAMS = ("bundle", "draws", "precursor", "bank", "per_event", "noise")
NETWORK, STATION = "SY", "SHEAR"


@dataclass(frozen=True)
class SynthResult:
    """What :func:`synth` made.

    Attributes
    ----------
    stream : obspy.Stream
        One trace per recorded sensor (V), with ``stats.aeproc`` (role, sensor, gain_dB,
        calibration, unit).
    truth : pandas.DataFrame
        One row per source event and AE sensor (columns in the module docstring and
        :data:`TRUTH_COLUMNS`); ``attrs`` hold the scene name, seed and units.
    sources : pandas.DataFrame
        One row per source event (time, strain, displacement, fiber, position, energy,
        class, stress drop, structure, excitation, precursor).
    experiment : aeproc.io.experiment.Experiment or None
        The experiment description (when ``aeproc.io.experiment`` is available).
    scene : Scene
    plan : Plan
    stress_Pa : numpy.ndarray or None
        The noise-free shear stress on the force channel's sample grid.
    files : dict
        Written files by kind (empty unless ``out_dir`` was given).
    timings_s : dict
        Wall time of each stage.
    """

    stream: Stream
    truth: pd.DataFrame
    sources: pd.DataFrame
    experiment: Any
    scene: Scene
    plan: Plan
    stress_Pa: np.ndarray | None = None
    files: dict[str, Path] = field(default_factory=dict)
    timings_s: dict[str, float] = field(default_factory=dict)

    def summary(self) -> str:
        """A few lines on what was made (printed by ``aeproc synth``)."""
        s = self.scene
        src = self.sources
        n_strong = int((src["fiber_class"] == "strong").sum()) if len(src) else 0
        lines = [f"scene {s.name} (seed {s.seed}): {s.duration_s:g} s, {len(src)} source "
                 f"events ({n_strong} strong), {sum(self.timings_s.values()):.2f} s"]
        for tr in self.stream:
            line = f"  {tr.id}  {tr.stats.aeproc.role:5s} {tr.stats.sampling_rate:>10g} Hz " \
                   f"{tr.stats.npts:>10d} samples"
            if tr.stats.aeproc.role != "force" and len(self.truth):
                rows = self.truth[self.truth["trace_id"] == tr.id]
                above = int((rows["amplitude_V"] >= s.sensor(tr.stats.channel).threshold_V).sum())
                line += f"  {above} events above threshold"
            lines.append(line)
        for kind, path in self.files.items():
            size = Path(path).stat().st_size / 1e6
            lines.append(f"  {kind:10s} {path}  ({size:.2f} MB)")
        return "\n".join(lines)


TRUTH_COLUMNS = (
    "trace_id", "role", "sensor", "hit_id", "event_id", "onset_sample", "onset_ns", "onset_s",
    "displacement_m", "trigger_sample", "source_energy", "received_energy", "spreading_factor",
    "in_view", "fiber_class", "structure", "excitation", "variant", "amplitude_V", "snr",
    "signal_strength_Vs", "energy_V2s", "duration_s", "isolated", "precursor", "x_m", "y_m",
)


# --------------------------------------------------------------------------- public


def synth(
    scene: Scene | str | os.PathLike[str],
    *,
    out_dir: str | os.PathLike[str] | None = None,
    rng: np.random.Generator | int | None = None,
    compression: str | None = None,
) -> SynthResult:
    """Synthesize the experiment a scene describes.

    Parameters
    ----------
    scene : Scene, path or preset name
        What to synthesize (see :mod:`aeproc.scene`).
    out_dir : path, optional
        Write ``waveforms.h5``, ``truth.h5``, ``sources.h5``, ``experiment.toml`` and
        ``scene.toml`` there (each atomically; see :func:`write`).
    rng : numpy.random.Generator or int, optional
        Source of randomness; default ``numpy.random.default_rng(scene.seed)``.
    compression : {"gzip", "lzf"} or None
        HDF5 compression of the waveforms (lossless).

    Returns
    -------
    SynthResult

    Examples
    --------
    >>> from aeproc.scene import preset
    >>> s = preset("glass-4mm-60kPa").updated(
    ...     {"scene": {"duration_s": 0.5, "channels": ["force"]}})
    >>> r = synth(s)
    >>> r.stream[0].stats.aeproc.role, r.stream[0].stats.npts
    ('force', 810)
    """
    scene = load_scene(scene)
    plan = scene.plan()
    if rng is None or isinstance(rng, int | np.integer):
        rng = np.random.default_rng(scene.seed if rng is None else int(rng))
    if not isinstance(rng, np.random.Generator):
        raise AeprocError(f"rng must be a numpy.random.Generator or int, got {type(rng).__name__}")
    streams = dict(zip(_STREAMS, rng.spawn(len(_STREAMS)), strict=True))
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    bundle_result = None
    if plan.bundle:
        sources, bundle_result = _bundle_sources(scene, streams["bundle"])
    else:
        sources = _list_sources(scene)
    sources = _add_precursors(scene, sources, streams["precursor"])
    sources = _draw_excitations(scene, sources, streams["draws"])
    timings["sources"] = time.perf_counter() - t0

    from obspy import Stream

    traces = []
    truth_parts = []
    stress = None
    # one noise stream per sensor of the scene (recorded or not): channels stay independent
    names = [x.name for x in scene.sensors]
    noise_rngs = dict(zip(names, streams["noise"].spawn(len(names)), strict=True))
    cache: dict[str, Any] = {}
    for sensor in scene.recorded_sensors():
        t1 = time.perf_counter()
        if sensor.role == "force":
            stress = _stress_Pa(scene, bundle_result, sensor)
            data = _force_volts(scene, stress, sensor, noise_rngs[sensor.name])
        else:
            data, rows = _ae_channel(scene, plan, sources, sensor, cache, streams,
                                     noise_rngs[sensor.name])
            truth_parts.append(rows)
        traces.append(_trace(scene, sensor, data))
        timings[sensor.name] = time.perf_counter() - t1
    stream = Stream(traces)
    truth = _truth_frame(scene, truth_parts)
    experiment = _experiment(scene, stream)
    result = SynthResult(stream=stream, truth=truth, sources=sources, experiment=experiment,
                         scene=scene, plan=plan, stress_Pa=stress, timings_s=timings)
    if out_dir is not None:
        t2 = time.perf_counter()
        files = write(result, out_dir, compression=compression)
        result.files.update(files)
        timings["write"] = time.perf_counter() - t2
    log.info("synthesized %s: %d sources, %d truth rows in %.2f s", scene.name, len(sources),
             len(truth), sum(timings.values()))
    return result


def write(result: SynthResult, out_dir: str | os.PathLike[str], *,
          compression: str | None = None) -> dict[str, Path]:
    """Write a :class:`SynthResult` into ``out_dir``; every file atomically.

    Files: ``waveforms.h5`` (aeproc HDF5 layout: samples and int64 ns start times, exact
    for every rate; MiniSEED is sample-exact only for whole-µs periods — 500 kHz and 1 MHz,
    not the force sensor's 1 620 Hz, see ``docs/formats.md``), ``truth.h5`` and
    ``sources.h5`` (``aeproc.catalog.save``), ``experiment.toml``, ``scene.toml``.
    """
    from aeproc import catalog
    from aeproc.io import hdf5

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "waveforms": hdf5.write_stream(result.stream, out / "waveforms.h5",
                                       compression=compression),
        "truth": Path(catalog.save(result.truth, out / "truth.h5")),
        "sources": Path(catalog.save(result.sources, out / "sources.h5")),
        "scene": result.scene.dump(out / "scene.toml"),
    }
    if result.experiment is not None:
        result.experiment.dump(out / "experiment.toml")
        files["experiment"] = out / "experiment.toml"
    return files


# --------------------------------------------------------------------------- sources


def stress_scale_Pa(scene: Scene) -> float:
    """Pa of shear stress per unit of bundle stress (E = 1): residual mean = ratio × σ_n."""
    b = scene.bundle
    tau_res = b.residual_stress_ratio * scene.load.normal_stress_Pa
    return tau_res / (b.N * b.residual_stress_per_fiber)


def _strain_window(scene: Scene) -> tuple[float, float]:
    b = scene.bundle
    u0 = scene.start_displacement_m
    u1 = u0 + scene.load.displacement_rate_m_per_s * scene.duration_s
    return u0 / b.displacement_per_strain_m, u1 / b.displacement_per_strain_m


def _bundle_sources(scene: Scene, rng: np.random.Generator) -> tuple[pd.DataFrame, Any]:
    from models import attenuation, fbm

    b = scene.bundle
    eps0, eps1 = _strain_window(scene)
    res = fbm.simulate(b.N, m=b.m, lam=b.lam, eps_max=eps1, rng=rng, rule=b.rule,
                       strong_fraction=b.strong_fraction, range_factor=b.range_factor)
    ev = res.events
    ev = ev[ev["strain"] >= eps0]
    u = ev["strain"] * b.displacement_per_strain_m
    t = (u - scene.start_displacement_m) / scene.load.displacement_rate_m_per_s
    keep = (t >= 0) & (t < scene.duration_s)
    ev, u, t = ev[keep], u[keep], t[keep]
    plane = attenuation.ShearPlane(scene.plane.length_m, scene.plane.width_m, b.n_side)
    xyz = plane.positions_m(ev["ix"], ev["iy"])
    df = pd.DataFrame({
        "time_s": t,
        "strain": ev["strain"].astype(float),
        "displacement_m": u,
        "fiber": ev["fiber"].astype(np.int64),
        "ix": ev["ix"].astype(np.int64),
        "iy": ev["iy"].astype(np.int64),
        "x_m": xyz[:, 0],
        "y_m": xyz[:, 1],
        "threshold": ev["threshold"].astype(float),
        "source_energy": ev["energy"].astype(float),
        "fiber_class": np.where(ev["strong"], "strong", "weak"),
        "stress_drop_Pa": ev["threshold"] * stress_scale_Pa(scene),
        "precursor": np.zeros(len(ev), dtype=bool),
    })
    return df, res


def _list_sources(scene: Scene) -> pd.DataFrame:
    a = scene.events.arrays()
    n = a["time_s"].size
    u = scene.start_displacement_m + a["time_s"] * scene.load.displacement_rate_m_per_s
    return pd.DataFrame({
        "time_s": a["time_s"], "strain": np.full(n, np.nan), "displacement_m": u,
        "fiber": np.full(n, -1, dtype=np.int64), "ix": np.full(n, -1, dtype=np.int64),
        "iy": np.full(n, -1, dtype=np.int64), "x_m": a["x_m"], "y_m": a["y_m"],
        "threshold": np.full(n, np.nan), "source_energy": a["source_energy"],
        "fiber_class": a["fiber_class"].astype(str), "stress_drop_Pa": np.full(n, np.nan),
        "precursor": np.zeros(n, dtype=bool),
    })


def _add_precursors(scene: Scene, src: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    """Append weak events at ``rate_Hz`` in the ``window_s`` before each strong event."""
    pre = scene.precursor
    if pre is None:
        return src.reset_index(drop=True)
    jumps = src.loc[src["fiber_class"] == "strong", "time_s"].to_numpy()
    counts = rng.poisson(pre.rate_Hz * pre.window_s, size=jumps.size)
    t = np.repeat(jumps, counts) - rng.uniform(0.0, pre.window_s, size=int(counts.sum()))
    t = t[t >= 0]
    n = t.size
    weak = src.loc[src["fiber_class"] == "weak", "source_energy"].to_numpy()
    energy = rng.choice(weak, size=n) if weak.size else np.full(n, scene.reference_energy)
    if scene.source == "bundle":
        from models import attenuation

        side = scene.bundle.n_side
        ix, iy = rng.integers(0, side, size=n), rng.integers(0, side, size=n)
        plane = attenuation.ShearPlane(scene.plane.length_m, scene.plane.width_m, side)
        xyz = plane.positions_m(ix, iy)
        x, y = xyz[:, 0], xyz[:, 1]
    else:
        ix = iy = np.full(n, -1, dtype=np.int64)
        x = rng.uniform(-0.5, 0.5, size=n) * scene.plane.length_m
        y = rng.uniform(-0.5, 0.5, size=n) * scene.plane.width_m
    u = scene.start_displacement_m + t * scene.load.displacement_rate_m_per_s
    extra = pd.DataFrame({
        "time_s": t, "displacement_m": u, "fiber": np.full(n, -1, dtype=np.int64),
        "ix": ix, "iy": iy, "x_m": x, "y_m": y, "source_energy": energy,
        "fiber_class": np.full(n, "weak"), "precursor": np.ones(n, dtype=bool),
    })
    if scene.source == "bundle":
        extra["strain"] = u / scene.bundle.displacement_per_strain_m
    out = pd.concat([src, extra], ignore_index=True)
    return out.sort_values("time_s", kind="stable").reset_index(drop=True)


def _draw_excitations(scene: Scene, src: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    n = len(src)
    collide = rng.random(n) < scene.excitation.collision_fraction
    variant = rng.integers(0, scene.synthesis.friction_bank, size=n)
    out = src.copy()
    out.insert(0, "event_id", np.arange(n, dtype=np.int64))
    out["structure"] = [scene.structures.for_class(c) for c in out["fiber_class"]]
    out["excitation"] = np.where(collide, "collision", "friction")
    out["variant"] = np.where(collide, 0, variant).astype(np.int64)
    return out


# --------------------------------------------------------------------------- force


def n_samples(scene: Scene, sensor: SensorSpec) -> int:
    """Samples of a sensor's trace: ``round(duration_s · fs_Hz)``."""
    return round(scene.duration_s * sensor.fs_Hz)


def _stress_Pa(scene: Scene, res: Any, sensor: SensorSpec) -> np.ndarray:
    n = n_samples(scene, sensor)
    b = scene.bundle
    t = np.arange(n) / sensor.fs_Hz
    u = scene.start_displacement_m + t * scene.load.displacement_rate_m_per_s
    return stress_scale_Pa(scene) * np.asarray(res.stress(u / b.displacement_per_strain_m))


def _force_volts(scene: Scene, stress: np.ndarray, sensor: SensorSpec,
                 rng: np.random.Generator) -> np.ndarray:
    volts = stress * scene.plane.area_m2 / sensor.calibration_N_per_V
    if sensor.noise_rms_V > 0:
        volts = volts + sensor.noise_rms_V * rng.standard_normal(volts.size)
    return volts


# --------------------------------------------------------------------------- AE


def _structure(name: str, scene: Scene, cache: dict[str, Any]) -> Any:
    key = f"structure:{name}"
    if key not in cache:
        cache[key] = sw.build_structure(name, scene)
    return cache[key]


def _templates(scene: Scene, plan: Plan, sensor: SensorSpec, cache: dict[str, Any],
               bank_rng: np.random.Generator) -> dict[tuple[str, str], np.ndarray]:
    """Shared templates of one sensor: {(structure, excitation): waveforms[variant, n]}."""
    ex = scene.excitation
    out = {}
    for st, kind, name in plan.templates:
        if name != sensor.name:
            continue
        chain = sw.SensorChain(_structure(st, scene, cache), sensor, scene, kind, cache=cache)
        if kind == "collision":
            forces = [sw.collision_force(scene, speed_m_s=ex.impact_speed_m_s,
                                         fs=chain.fs_model)]
        else:
            key = f"bank:{st}:{chain.fs_model!r}"
            if key not in cache:
                cache[key] = sw.friction_forces(
                    scene, rms_force_N=ex.friction_rms_force_N, fs=chain.fs_model,
                    n=scene.synthesis.friction_bank, rng=_bank_rng(bank_rng, st),
                )
            forces = cache[key]
        waves = np.stack([chain.shared(f) for f in forces])
        out[(st, kind)] = sw.trim(waves, tol=scene.synthesis.template_tol)
    return out


def _bank_rng(parent: np.random.Generator, structure: str) -> np.random.Generator:
    """A fresh generator for the friction bank of ``structure``: the same for every sensor.

    Derived from the bank stream's seed sequence (never from its state), so each call
    gives an identical generator.
    """
    ss = parent.bit_generator.seed_seq
    idx = sw.STRUCTURE_NAMES.index(structure)
    return np.random.default_rng(np.random.SeedSequence(ss.entropy,
                                                        spawn_key=(*ss.spawn_key, idx)))


def _ae_channel(scene: Scene, plan: Plan, src: pd.DataFrame, sensor: SensorSpec,
                cache: dict[str, Any], streams: dict[str, np.random.Generator],
                noise_rng: np.random.Generator) -> tuple[np.ndarray, pd.DataFrame]:
    from models import attenuation

    fs = sensor.fs_Hz
    n = n_samples(scene, sensor)
    s = attenuation.Sensor(
        sensor.position_m,
        cone_half_angle_rad=math.radians(sensor.cone_half_angle_deg)
        if sensor.cone_half_angle_deg > 0 else None,
    )
    xyz = np.column_stack([src["x_m"], src["y_m"], np.zeros(len(src))])
    g = np.asarray(attenuation.spreading_factor(xyz, s), dtype=float)
    view = np.asarray(attenuation.in_cone(xyz, s), dtype=bool)
    e_src = src["source_energy"].to_numpy(float)
    received = g * e_src
    amp = np.sqrt(received / scene.reference_energy) * view
    onset = np.rint(src["time_s"].to_numpy() * fs).astype(np.int64)

    waves: list[np.ndarray]
    if scene.synthesis.templates == "shared":
        tpl = _templates(scene, plan, sensor, cache, streams["bank"])
        waves = [tpl[(st, ex)][v] * a for st, ex, v, a in
                 zip(src["structure"], src["excitation"], src["variant"], amp, strict=True)]
    else:
        # the same per-event draws at every sensor: a fresh generator from one seed sequence
        ev_rng = np.random.default_rng(streams["per_event"].bit_generator.seed_seq)
        waves = _per_event_waves(scene, src, sensor, cache, g * view, ev_rng)
    record = np.zeros(n + max((w.size for w in waves), default=0))
    for o, w in zip(onset, waves, strict=True):
        if o < n and w.size:
            record[o:o + w.size] += w
    record = record[:n]
    if sensor.noise_rms_V > 0:
        record += band_noise(n, sensor=sensor, fs=fs, order=scene.synthesis.filter_order,
                             rng=noise_rng)
    rows = _truth_rows(scene, src, sensor, waves, onset, received, g, view)
    return record, rows


def _per_event_waves(scene: Scene, src: pd.DataFrame, sensor: SensorSpec,
                     cache: dict[str, Any], gain: np.ndarray,
                     rng: np.random.Generator) -> list[np.ndarray]:
    """Each event's own force (collision speed ∝ √energy, a fresh friction draw), reused kernels."""
    ex = scene.excitation
    chains = {}
    waves = []
    e_ratio = src["source_energy"].to_numpy(float) / scene.reference_energy
    for st, kind, er, gn in zip(src["structure"], src["excitation"], e_ratio, gain, strict=True):
        if (st, kind) not in chains:
            chains[(st, kind)] = sw.SensorChain(_structure(st, scene, cache), sensor, scene,
                                                 kind, cache=cache)
        chain = chains[(st, kind)]
        if gn <= 0:
            waves.append(np.zeros(0))
            continue
        if kind == "collision":
            f = sw.collision_force(scene, speed_m_s=ex.impact_speed_m_s * math.sqrt(er),
                                   fs=chain.fs_model)
        else:
            f = sw.friction_forces(scene, rms_force_N=ex.friction_rms_force_N * math.sqrt(er),
                                   fs=chain.fs_model, n=1, rng=rng)[0]
        w = chain.shared(f) * math.sqrt(gn)  # reused kernels: exact, see SensorChain
        waves.append(sw.trim(w, tol=scene.synthesis.template_tol)[0])
    return waves


def band_noise(n: int, *, sensor: SensorSpec, fs: float, order: int,
               rng: np.random.Generator) -> np.ndarray:
    """Gaussian noise of expected rms ``sensor.noise_rms_V`` in the sensor's band (V).

    White noise through the sensor's causal Butterworth band, divided by the filter's
    rms gain √Σh² (h its impulse response), so that the expected rms is exact.
    """
    from scipy.signal import sosfilt

    white = rng.standard_normal(n)
    sos = sw.band_sos(sensor.band_Hz, fs=fs, order=order)
    if sos is None:
        return sensor.noise_rms_V * white
    imp = np.zeros(1 << 16)
    imp[0] = 1.0
    gain = math.sqrt(float(np.sum(sosfilt(sos, imp) ** 2)))
    return sosfilt(sos, white) * (sensor.noise_rms_V / gain)


# --------------------------------------------------------------------------- truth


def _clean_hits(waves: list[np.ndarray], *, fs: float, threshold_V: float,
                hdt_s: float) -> dict[str, np.ndarray]:
    """Features of each clean waveform's first hit (NaN where it never crosses).

    The waveforms are laid end to end with zero gaps longer than the hit definition
    time, and the project's threshold detector and feature code run once over them.
    """
    from aeproc import features, hits

    m = len(waves)
    out = {k: np.full(m, np.nan) for k in ("signal_strength_Vs", "energy_V2s", "duration_s")}
    out["trigger"] = np.full(m, -1, dtype=np.int64)
    gap = round(hdt_s * fs) + 2
    lengths = np.array([w.size for w in waves], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths + gap)])
    cat = np.zeros(int(offsets[-1]) + gap)
    for o, w in zip(offsets[:-1], waves, strict=True):
        cat[o:o + w.size] = w
    win = hits.threshold_hits(cat, fs=fs, threshold_V=threshold_V, hdt_s=hdt_s,
                              chunk_samples=None)
    if win.trigger.size == 0:
        return out
    seg = np.searchsorted(offsets, win.trigger, side="right") - 1
    first = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])
    feats = features.hit_features(cat, win, fs=fs, threshold_V=threshold_V)
    idx = seg[first]
    for k in ("signal_strength_Vs", "energy_V2s", "duration_s"):
        out[k][idx] = feats[k].to_numpy()[first]
    out["trigger"][idx] = win.trigger[first] - offsets[idx]
    return out


def _isolated(onset: np.ndarray, span: np.ndarray, guard: int) -> np.ndarray:
    """No other *active* event (span > 0) overlaps ``[onset − guard, onset + span + guard)``.

    ``span`` is how long an event's clean waveform stays above the noise level; events
    whose waveform never reaches it (span 0) disturb nobody, but are themselves isolated
    only if no active event overlaps them.
    """
    start = onset - guard
    end = onset + np.maximum(span, 1) + guard
    active = np.flatnonzero(span > 0)
    iso = np.ones(onset.size, dtype=bool)
    if active.size == 0:
        return iso
    order = active[np.argsort(start[active], kind="stable")]
    a_start, a_end = start[order], end[order]
    # active events: compare with their sorted neighbours
    prev_end = np.maximum.accumulate(np.r_[-np.inf, a_end[:-1]])
    next_start = np.r_[a_start[1:], np.inf]
    iso[order] = (prev_end <= a_start) & (next_start >= a_end)
    # inactive events: any active interval starting before our end and ending after our start
    quiet = np.flatnonzero(span <= 0)
    if quiet.size:
        k = np.searchsorted(a_start, end[quiet], side="left")
        run_max = np.maximum.accumulate(a_end)
        latest = np.where(k > 0, run_max[np.maximum(k - 1, 0)], -np.inf)
        iso[quiet] = latest <= start[quiet]
    return iso


def _truth_rows(scene: Scene, src: pd.DataFrame, sensor: SensorSpec, waves: list[np.ndarray],
                onset: np.ndarray, received: np.ndarray, g: np.ndarray,
                view: np.ndarray) -> pd.DataFrame:
    from aeproc import timing

    fs = sensor.fs_Hz
    peak = np.array([np.max(np.abs(w)) if w.size else 0.0 for w in waves])
    clean = _clean_hits(waves, fs=fs, threshold_V=sensor.threshold_V, hdt_s=sensor.hdt_s)
    level = sensor.noise_rms_V if sensor.noise_rms_V > 0 else sensor.threshold_V
    span = np.array([_last_above(w, level) + 1 for w in waves], dtype=np.int64)
    iso = _isolated(onset, span, guard=round(sensor.hdt_s * fs) + 1)
    snr = peak / sensor.noise_rms_V if sensor.noise_rms_V > 0 else np.full(peak.size, np.inf)
    trigger = np.where(clean["trigger"] >= 0, onset + clean["trigger"], -1)
    trace_id = f"{NETWORK}.{STATION}..{sensor.name}"
    return pd.DataFrame({
        "trace_id": trace_id,
        "role": sensor.role,
        "sensor": sensor.name,
        "event_id": src["event_id"].to_numpy(),
        "onset_sample": onset,
        "onset_ns": timing.onset_ns_from(scene.start_ns, onset, fs=fs),
        "onset_s": onset / fs,
        "displacement_m": scene.start_displacement_m
        + onset / fs * scene.load.displacement_rate_m_per_s,
        "trigger_sample": trigger.astype(np.int64),
        "source_energy": src["source_energy"].to_numpy(float),
        "received_energy": received,
        "spreading_factor": g,
        "in_view": view,
        "fiber_class": src["fiber_class"].to_numpy(str),
        "structure": src["structure"].to_numpy(str),
        "excitation": src["excitation"].to_numpy(str),
        "variant": src["variant"].to_numpy(np.int64),
        "amplitude_V": peak,
        "snr": snr,
        "signal_strength_Vs": clean["signal_strength_Vs"],
        "energy_V2s": clean["energy_V2s"],
        "duration_s": clean["duration_s"],
        "isolated": iso,
        "precursor": src["precursor"].to_numpy(bool),
        "x_m": src["x_m"].to_numpy(float),
        "y_m": src["y_m"].to_numpy(float),
    })


def _last_above(w: np.ndarray, level: float) -> int:
    idx = np.flatnonzero(np.abs(w) >= level)
    return int(idx[-1]) if idx.size else -1


def _truth_frame(scene: Scene, parts: list[pd.DataFrame]) -> pd.DataFrame:
    if parts:
        df = pd.concat(parts, ignore_index=True)
        df = df.sort_values(["onset_ns", "trace_id"], kind="stable").reset_index(drop=True)
    else:
        df = pd.DataFrame({c: [] for c in TRUTH_COLUMNS if c != "hit_id"})
    df.insert(3, "hit_id", np.arange(len(df), dtype=np.int64))
    df.attrs.update({
        "kind": "aeproc synthetic truth",
        "scene": scene.name,
        "seed": scene.seed,
        "aeproc_version": __version__,
        "source_energy_unit": "bundle energy E t²/2 (E = 1, thresholds in units of lam)",
        "reference_energy": scene.reference_energy,
    })
    return df


# --------------------------------------------------------------------------- stream


def _trace(scene: Scene, sensor: SensorSpec, data: np.ndarray) -> Any:
    from obspy import Trace, UTCDateTime

    from aeproc.io._common import aeproc_meta

    if sensor.lsb_V > 0:
        data = np.round(data / sensor.lsb_V) * sensor.lsb_V
    data = data.astype(scene.synthesis.dtype)
    if sensor.role == "force":
        cal = {"calibration_N_per_V": sensor.calibration_N_per_V}
        gain_dB = 0.0
    else:
        key = "sensitivity_V_per_m_per_s2" if sensor.quantity == "acceleration" \
            else "sensitivity_V_per_m_per_s"
        cal = {key: sensor.sensitivity, "preamp_gain_dB": sensor.preamp_gain_dB}
        gain_dB = sensor.preamp_gain_dB
    tr = Trace(data=data, header={
        "network": NETWORK, "station": STATION, "location": "", "channel": sensor.name,
        "sampling_rate": sensor.fs_Hz, "starttime": UTCDateTime(ns=scene.start_ns),
    })
    tr.stats.aeproc = aeproc_meta(role=sensor.role, sensor=sensor.name, gain_dB=gain_dB,
                                  calibration=cal, unit="V", source=f"aeproc synth {scene.name}")
    tr.stats.processing = [f"aeproc {__version__}: synth scene {scene.name!r} seed {scene.seed}"]
    return tr


def _experiment(scene: Scene, stream: Any) -> Any:
    """The experiment description of the synthetic recording (None if io lacks it)."""
    try:
        from aeproc.io import experiment as exp
    except ImportError:  # pragma: no cover - until aeproc.io.experiment exists
        return None
    channels = []
    for tr in stream:
        meta = tr.stats.aeproc
        ch = {"file": "waveforms.h5", "trace": tr.id, "role": meta.role, "sensor": meta.sensor}
        ch.update(meta.calibration)
        channels.append(ch)
    return exp.Experiment.from_dict({
        "experiment": {
            "name": scene.name,
            "normal_stress_Pa": scene.load.normal_stress_Pa,
            "displacement_rate_m_per_s": scene.load.displacement_rate_m_per_s,
            "shear_area_m2": scene.plane.area_m2,
        },
        "channels": channels,
    })
