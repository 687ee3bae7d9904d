"""Synthetic shear experiments: scene → Stream + truth catalog + experiment file.

:func:`synth` runs only the models its scene's channels need
(:meth:`aeproc.synthesis.scene.Scene.plan`):

1. **Sources.** The annealed fiber bundle (``models.shear_zone.fbm.simulate``) up to the strain at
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
   energy × the spherical-spreading factor (r0/r)² (``models.shear_zone.attenuation``), zero outside
   the detection cone; its amplitude is √(received / reference energy) times the
   template of its structure (strong → force chain, weak → tetrahedron by default) and
   excitation (collision with probability ``collision_fraction``, else friction) for that
   sensor (:mod:`aeproc.synthesis.waveforms`: response, causal Butterworth band, coupling ×
   sensitivity × preamp gain). Onsets are placed on each sensor's sample grid
   (sample-exact); overlapping events add; band-limited Gaussian noise of rms
   ``noise_rms_V`` is added; an optional ADC step ``lsb_V`` quantises the record.
4. **Truth.** One row per source event and AE sensor: onset sample and ns, source and
   received energy, class, structure, excitation, the clean waveform's peak and SNR, and
   the features of the clean waveform over its own hit window (threshold ``threshold_V``,
   ``hdt_s``) — ``signal_strength_Vs`` (V·s), ``energy_V2s``, first threshold crossing —
   and whether the event is isolated from every other event that rises above the noise.

Steps 1 and 2 are in :mod:`aeproc.synthesis.sources`, the waveform templates of step 3 in
:mod:`aeproc.synthesis.waveforms`, step 4 in :mod:`aeproc.synthesis.truth`; :func:`synth` puts
them together.

Speed: per-event waveforms are computed in batches of one structure, excitation and force
length — with the default ``[synthesis] convolution = "auto"`` per batch either compiled
sums at the kept samples only or batched FFTs against the kernel's spectrum (computed
once), whichever needs fewer operations — the friction forces of a channel in one draw,
the ADC step and the cast in one compiled pass, and the band noise of a channel in a
second thread (``workers``). With ``convolution = "fft"`` the records and the truth are
those of the event-by-event computation, bit for bit; ``"auto"`` differs from it by
round-off (~1e-15 of a trace's peak in float64) and gives the same float32 sample records
(``tests/aeproc/synthesis/test_fast_synth.py``, ``tests/aeproc/synthesis/test_samples.py``;
``benchmarks/bench_synth.py`` measures both).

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

# ruff: noqa: N815  (unit suffixes such as _Pa are the project convention)
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from aeproc.core._util import get_logger
from aeproc.core._version import __version__
from aeproc.core.errors import AeprocError
from aeproc.core.outputs import atomic_dir, check_owned_folder
from aeproc.synthesis import waveforms as sw
from aeproc.synthesis.scene import Plan, Scene, SensorSpec, load_scene
from aeproc.synthesis.sources import (
    _add_precursors,
    _bundle_sources,
    _draw_excitations,
    _force_volts,
    _list_sources,
    _stress_Pa,
    n_samples,
    stress_scale_Pa,
)
from aeproc.synthesis.truth import NETWORK, STATION, TRUTH_COLUMNS, _truth_frame, _truth_rows

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Stream

log = get_logger(__name__)

__all__ = ["TRUTH_COLUMNS", "SynthResult", "band_noise", "n_samples", "stress_scale_Pa", "synth",
           "write"]

#: Names of the child random streams, in spawn order (append only: keeps old seeds valid).
_STREAMS = ("bundle", "draws", "precursor", "bank", "per_event", "noise")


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


# --------------------------------------------------------------------------- public


def synth(
    scene: Scene | str | os.PathLike[str],
    *,
    out_dir: str | os.PathLike[str] | None = None,
    rng: np.random.Generator | int | None = None,
    compression: str | None = None,
    duration_s: float | None = None,
    progress: bool = False,
    workers: int | None = None,
) -> SynthResult:
    """Synthesize the experiment a scene describes.

    Parameters
    ----------
    scene : Scene, path or preset name
        What to synthesize (see :mod:`aeproc.synthesis.scene`).
    out_dir : path, optional
        Write ``waveforms.h5``, ``truth.h5``, ``sources.h5``, ``experiment.toml`` and
        ``scene.toml`` there (each atomically; see :func:`write`).
    rng : numpy.random.Generator or int, optional
        Source of randomness; default ``numpy.random.default_rng(scene.seed)``. An int
        becomes the scene's seed (so the ``scene.toml`` written records it).
    compression : {"gzip", "lzf"} or None
        HDF5 compression of the waveforms (lossless).
    duration_s : float, optional
        Override the scene's ``duration_s`` (validated as the scene's own value).
    progress : bool
        A progress bar over the stages: the sources, each recorded sensor, the writing.
    workers : int, optional
        Threads: the band noise of an AE channel is drawn in a second thread while its
        events are computed, and the events' FFTs run on ``workers`` threads
        (``scipy.fft``). Default 1: everything in the calling thread (on the shared
        2-core benchmark machine 2 was not faster, ``benchmarks/bench_synth.py``). Not a
        fidelity knob: the result is the same, bit for bit, for any number.

    Returns
    -------
    SynthResult

    Examples
    --------
    >>> from aeproc.synthesis.scene import preset
    >>> s = preset("glass-4mm-60kPa").updated(
    ...     {"scene": {"duration_s": 0.5, "channels": ["force"]}})
    >>> r = synth(s)
    >>> r.stream[0].stats.aeproc.role, r.stream[0].stats.npts
    ('force', 810)
    """
    scene = load_scene(scene)
    if duration_s is not None:
        scene = scene.updated({"scene": {"duration_s": duration_s}})
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        scene = scene.updated({"scene": {"seed": int(rng)}})
        rng = None
    plan = scene.plan()
    if out_dir is not None:  # a folder that cannot take the set is refused before the work
        check_owned_folder(out_dir, owned=SYNTH_FILES.values())
    if rng is None:
        rng = np.random.default_rng(scene.seed)
    if not isinstance(rng, np.random.Generator):
        raise AeprocError(f"rng must be a numpy.random.Generator or int, got {type(rng).__name__}")
    streams = dict(zip(_STREAMS, rng.spawn(len(_STREAMS)), strict=True))
    workers = 1 if workers is None else int(workers)
    if workers < 1:
        raise AeprocError(f"workers must be a whole number ≥ 1, got {workers!r}")
    timings: dict[str, float] = {}

    recorded = scene.recorded_sensors()
    bar = _bar(progress, scene.name, 1 + len(recorded) + (out_dir is not None))
    t0 = time.perf_counter()
    bundle_result = None
    _stage(bar, "sources")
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
    for sensor in recorded:
        _stage(bar, sensor.name)
        t1 = time.perf_counter()
        if sensor.role == "force":
            stress = _stress_Pa(scene, bundle_result, sensor)
            data = _force_volts(scene, stress, sensor, noise_rngs[sensor.name])
        else:
            data, rows = _ae_channel(scene, plan, sources, sensor, cache, streams,
                                     noise_rngs[sensor.name], workers)
            truth_parts.append(rows)
        traces.append(_trace(scene, sensor, data))
        timings[sensor.name] = time.perf_counter() - t1
    stream = Stream(traces)
    truth = _truth_frame(scene, truth_parts)
    experiment = _experiment(scene, stream)
    result = SynthResult(stream=stream, truth=truth, sources=sources, experiment=experiment,
                         scene=scene, plan=plan, stress_Pa=stress, timings_s=timings)
    if out_dir is not None:
        _stage(bar, "write")
        t2 = time.perf_counter()
        files = write(result, out_dir, compression=compression)
        result.files.update(files)
        timings["write"] = time.perf_counter() - t2
    _stage(bar, None)
    log.info("synthesized %s: %d sources, %d truth rows in %.2f s", scene.name, len(sources),
             len(truth), sum(timings.values()))
    return result


def _bar(enabled: bool, name: str, total: int) -> Any:
    """A tqdm bar over ``total`` stages (None when disabled)."""
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=f"synth {name}", unit="stage")


def _stage(bar: Any, name: str | None) -> None:
    """Mark the previous stage done and name the next (``None``: close the bar)."""
    if bar is None:
        return
    if name is None:
        bar.update(bar.total - bar.n)
        bar.close()
        return
    if bar.postfix:  # a stage was running: it is done
        bar.update(1)
    bar.set_postfix_str(name)


#: The set of files :func:`write` makes (kind -> name); an output folder holds nothing else.
SYNTH_FILES: dict[str, str] = {"waveforms": "waveforms.h5", "truth": "truth.h5",
                               "sources": "sources.h5", "scene": "scene.toml",
                               "experiment": "experiment.toml"}


def write(result: SynthResult, out_dir: str | os.PathLike[str], *,
          compression: str | None = None) -> dict[str, Path]:
    """Write a :class:`SynthResult` into ``out_dir`` as one set, atomically.

    The set is written into a hidden folder beside ``out_dir`` and exchanged with the old
    one in one step (:func:`aeproc.core.outputs.atomic_dir`): a kill at any moment leaves
    the whole old set or the whole new one, never new waveforms beside old truth. A folder
    that holds files other than these is refused; a previous set is replaced (also when
    the scene was read from it, as when the shipped sample is regenerated in place).

    Files: ``waveforms.h5`` (aeproc HDF5 layout: samples and int64 ns start times, exact
    for every rate; MiniSEED is sample-exact only for whole-µs periods — 500 kHz and 1 MHz,
    not the force sensor's 1 620 Hz, see ``docs/formats.md``), ``truth.h5`` and
    ``sources.h5`` (``aeproc.detection.catalog.save``), ``experiment.toml``, ``scene.toml``.
    """
    from aeproc.detection import catalog
    from aeproc.io import hdf5

    out = Path(out_dir)
    with atomic_dir(out, owned=SYNTH_FILES.values()) as tmp:
        hdf5.write_stream(result.stream, tmp / SYNTH_FILES["waveforms"], compression=compression)
        catalog.save(result.truth, tmp / SYNTH_FILES["truth"])
        catalog.save(result.sources, tmp / SYNTH_FILES["sources"])
        result.scene.dump(tmp / SYNTH_FILES["scene"])
        if result.experiment is not None:
            result.experiment.dump(tmp / SYNTH_FILES["experiment"])
    return {kind: out / name for kind, name in SYNTH_FILES.items()
            if kind != "experiment" or result.experiment is not None}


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
                noise_rng: np.random.Generator,
                workers: int = 1) -> tuple[np.ndarray, pd.DataFrame]:
    fs = sensor.fs_Hz
    n = n_samples(scene, sensor)
    if sensor.noise_rms_V <= 0:
        return _ae_events(scene, plan, src, sensor, cache, streams, workers, None)

    def noise() -> np.ndarray:
        return band_noise(n, sensor=sensor, fs=fs, order=scene.synthesis.filter_order,
                          rng=noise_rng)

    if workers < 2:
        return _ae_events(scene, plan, src, sensor, cache, streams, workers, noise())
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1) as pool:  # numpy and scipy release the GIL
        job = pool.submit(noise)
        return _ae_events(scene, plan, src, sensor, cache, streams, workers, job)


def _ae_events(scene: Scene, plan: Plan, src: pd.DataFrame, sensor: SensorSpec,
               cache: dict[str, Any], streams: dict[str, np.random.Generator], workers: int,
               noise: Any) -> tuple[np.ndarray, pd.DataFrame]:
    """The events of one AE channel placed in its record, plus ``noise`` (array or future)."""
    from models.shear_zone import attenuation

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
        waves = _per_event_waves(scene, src, sensor, cache, g * view, ev_rng, workers)
    record = np.zeros(n + max((w.size for w in waves), default=0))
    for o, w in zip(onset, waves, strict=True):
        if o < n and w.size:
            record[o:o + w.size] += w
    record = record[:n]
    rows = _truth_rows(scene, src, sensor, waves, onset, received, g, view)
    if noise is not None:  # the noise thread has run meanwhile
        record += noise if isinstance(noise, np.ndarray) else noise.result()
    return record, rows


def _per_event_waves(scene: Scene, src: pd.DataFrame, sensor: SensorSpec,
                     cache: dict[str, Any], gain: np.ndarray,
                     rng: np.random.Generator, workers: int = 1) -> list[np.ndarray]:
    """Each event's own force (collision speed ∝ √energy, a fresh friction draw), reused kernels.

    Events are computed in batches of one structure, excitation and force length
    (:meth:`~aeproc.synthesis.waveforms.SensorChain.shared_rows`); the friction draws are
    made in event order, as one ``friction_forces`` call per event would make them, so
    the waveforms are those of the event-by-event computation, bit for bit.
    """
    ex = scene.excitation
    structure = src["structure"].to_numpy(str)
    kind = src["excitation"].to_numpy(str)
    e_ratio = src["source_energy"].to_numpy(float) / scene.reference_energy
    gain = np.asarray(gain, dtype=float)
    live = gain > 0
    waves: list[np.ndarray] = [np.zeros(0)] * len(src)
    chains = {key: sw.SensorChain(_structure(key[0], scene, cache), sensor, scene, key[1],
                                  cache=cache)
              for key in dict.fromkeys(zip(structure, kind, strict=True))}
    if not chains:
        return waves
    fs_model = next(iter(chains.values())).fs_model
    forces: dict[int, np.ndarray] = {}
    fric = np.flatnonzero(live & (kind == "friction"))
    rows = sw.friction_force_rows(
        scene, rms_force_N=ex.friction_rms_force_N * np.sqrt(e_ratio[fric]), fs=fs_model,
        rng=rng)
    forces.update(zip(fric.tolist(), rows, strict=True))
    for i in np.flatnonzero(live & (kind == "collision")).tolist():
        forces[i] = _collision(scene, ex.impact_speed_m_s * math.sqrt(e_ratio[i]), fs_model,
                               cache)
    groups: dict[tuple[str, str, int], list[int]] = {}
    for i in np.flatnonzero(live).tolist():
        groups.setdefault((structure[i], kind[i], forces[i].size), []).append(i)
    for (st, kd, _), idx in groups.items():
        chain = chains[(st, kd)]
        w = chain.shared_rows(np.stack([forces[i] for i in idx]),
                              convolution=scene.synthesis.convolution, workers=workers)
        w *= np.sqrt(gain[idx])[:, None]  # reused kernels: exact, see SensorChain
        for i, wi in zip(idx, sw.trim_rows(w, tol=scene.synthesis.template_tol,
                                           n_full=chain.n_out), strict=True):
            waves[i] = wi
    return waves


def _collision(scene: Scene, speed_m_s: float, fs: float, cache: dict[str, Any]) -> np.ndarray:
    """The collision force at ``speed_m_s`` (computed once per speed and rate, then reused)."""
    key = f"collision:{speed_m_s!r}:{fs!r}"
    if key not in cache:
        cache[key] = sw.collision_force(scene, speed_m_s=speed_m_s, fs=fs)
    return cache[key]


def band_noise(n: int, *, sensor: SensorSpec, fs: float, order: int,
               rng: np.random.Generator) -> np.ndarray:
    """Gaussian noise of expected rms ``sensor.noise_rms_V`` in the sensor's band (V).

    White noise through the sensor's causal Butterworth band, divided by the filter's
    rms gain √Σh² (h its impulse response), so that the expected rms is exact. The band
    filter is ``scipy.signal.sosfilt``'s recursion, compiled and in place
    (:func:`aeproc.synthesis._conv_kernels.sosfilt_inplace`: the same samples).
    """
    from aeproc.synthesis._conv_kernels import sosfilt_inplace

    white = rng.standard_normal(n)
    sos = sw.band_sos(sensor.band_Hz, fs=fs, order=order)
    if sos is None:
        return sensor.noise_rms_V * white
    imp = np.zeros(1 << 16)
    imp[0] = 1.0
    gain = math.sqrt(float(np.sum(sosfilt_inplace(sos, imp) ** 2)))
    out = sosfilt_inplace(sos, white)
    out *= sensor.noise_rms_V / gain  # in place: the same products
    return out


# --------------------------------------------------------------------------- stream


def _trace(scene: Scene, sensor: SensorSpec, data: np.ndarray) -> Any:
    from obspy import Trace, UTCDateTime

    from aeproc.io._common import aeproc_meta

    if sensor.lsb_V > 0:  # the ADC step: (np.round(data / lsb) * lsb).astype(dtype), one pass
        from aeproc.synthesis import _conv_kernels

        data = _conv_kernels.quantized(np.ascontiguousarray(data, dtype=float),
                                       float(sensor.lsb_V),
                                       np.empty(data.size, dtype=scene.synthesis.dtype))
    data = data.astype(scene.synthesis.dtype, copy=False)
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
