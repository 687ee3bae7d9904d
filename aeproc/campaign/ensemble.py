"""Ensembles: many runs of the project's physics over seeds × parameters, on Dask.

An ensemble (the ``[ensemble]`` table of a TOML file, :class:`Ensemble`) is a base
configuration, a parameter grid ``{name: [values]}`` (the Cartesian product of the
lists: the parameter points) and a number of seeds. :func:`run_ensemble` runs one Dask
task per (parameter point, seed) on the campaign engine's cluster
(:func:`aeproc.campaign._cluster.client_of`: an embedded ``LocalCluster`` or an address) and
aggregates the runs of each point against the theory the models provide.

Kinds
-----
``"fbm"``
    :func:`models.shear_zone.fbm.simulate` (the annealed, strain-controlled bundle). A run
    keeps the stress per fiber on a common strain grid and the released energies
    ``E t²/2`` of the breaks in ``energy_window``. Aggregates: mean, std and the 5–95 %
    band of the stress curves, beside the renewal prediction
    (:func:`models.shear_zone.renewal.renewal`) of the mean and of the run-to-run std
    (``E · carried_strain_std / √N``: fibers are independent); the energy distribution
    in logarithmic bins beside :meth:`~models.shear_zone.renewal.RenewalPrediction.energy_pdf`,
    and ``log_energy_mean`` (the mean of ``ln U``) with its bootstrap error over runs
    beside the renewal value. The annealed bundle shares no load: every event is one
    fiber, so there is no burst-size power law (no mean-field 5/2 exponent) to compare
    with; the energies follow the renewal energy pdf, a stretched exponential, and that is
    what the ensemble is compared with.
``"scene"``
    :func:`aeproc.synthesis.synth.synth` of a preset or scene file (changed by the grid,
    the seed set per run), then :func:`aeproc.detection.detector.detect` on one AE sensor
    with the sensor's threshold. A run keeps, per true source at that sensor, its
    amplitude, received energy and whether a hit starts within ``match_window_s`` of its
    onset. Aggregates: completeness (fraction detected) per amplitude bin; the detected
    fraction beside the attenuation prediction
    (:func:`models.shear_zone.attenuation.predicted_received_distribution`, with the
    received-energy threshold implied by the amplitude threshold); and the power-law
    exponent of the detected received energies (:func:`aeproc.analysis.stats.fit_power_law`).

Seeds and resuming
------------------
Run ``i`` of every parameter point uses ``numpy.random.SeedSequence(base_seed).spawn(n)[i]``
(common random numbers across points), so a result depends on neither the number of
workers nor the order the runs finish in. Each run is saved atomically as
``OUT/runs/<key>.npz``, ``key`` the SHA-256 of (kind, the run's full parameters, base seed
and seed index, aeproc version); a run whose file exists is skipped. A failed run is
reported in :attr:`EnsembleResult.failed` with its one-line reason; the others finish and
are aggregated. Outputs: ``OUT/runs/``, and per aggregate ``OUT/<table>.csv``.
"""

from __future__ import annotations

import hashlib
import io
import itertools
import json
import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from aeproc.campaign.engine import summary_text
from aeproc.core._toml import read_toml
from aeproc.core._util import atomic_path, get_logger
from aeproc.core._version import __version__
from aeproc.core.errors import AeprocError

__all__ = ["Ensemble", "EnsembleResult", "run_ensemble", "run_one", "run_specs"]

log = get_logger(__name__)

Kind = Literal["fbm", "scene"]

#: Base parameters of an ``"fbm"`` ensemble and their defaults.
FBM_DEFAULTS: dict[str, Any] = {
    "N": 400, "m": 2.0, "lam": 1.0, "eps_max": 4.0, "E": 1.0, "rule": "quantile",
    "strong_fraction": 0.1, "range_factor": 0.9, "strain_points": 81,
    "energy_window": [2.0, 4.0], "energy_bins": 20,
}
#: Base parameters of a ``"scene"`` ensemble and their defaults (``preset`` or ``file``).
SCENE_DEFAULTS: dict[str, Any] = {
    "preset": "", "file": "", "sensor": "", "changes": {}, "match_window_s": 2e-4,
    "amplitude_bins": 12,
}
#: Base keys that change only the aggregates, not a run (not in the run key).
_AGGREGATE_ONLY = frozenset({"energy_bins", "amplitude_bins"})
_N_BOOT = 400  # bootstrap resamples of the runs (se of log_energy_mean: ~4 % relative)


def _err(where: str, msg: str) -> AeprocError:
    return AeprocError(f"{where}: {msg}")


def _number(where: str, key: str, v: Any, *, integer: bool = False, lo: float | None = None,
            hi: float | None = None) -> Any:
    ok = not isinstance(v, bool) and isinstance(v, int if integer else int | float)
    ok = ok and math.isfinite(v) and (lo is None or v > lo) and (hi is None or v <= hi)
    if not ok:
        what = "an integer" if integer else "a finite number"
        rng = "".join([f" > {lo:g}" if lo is not None else "",
                       f" and ≤ {hi:g}" if hi is not None else ""])
        raise _err(where, f"{key} = {v!r}: must be {what}{rng}")
    return int(v) if integer else float(v)


def _check_fbm(p: Mapping[str, Any], where: str) -> None:
    _number(where, "N", p["N"], integer=True, lo=0)
    for k in ("m", "lam", "eps_max", "E"):
        _number(where, k, p[k], lo=0)
    if p["rule"] not in ("quantile", "range"):
        raise _err(where, f"rule = {p['rule']!r}: must be one of 'quantile', 'range'")
    _number(where, "strong_fraction", p["strong_fraction"], lo=0, hi=1)
    _number(where, "range_factor", p["range_factor"], lo=0, hi=1)
    _number(where, "strain_points", p["strain_points"], integer=True, lo=1)
    _number(where, "energy_bins", p["energy_bins"], integer=True, lo=0)
    w = p["energy_window"]
    if not (isinstance(w, list | tuple) and len(w) == 2
            and all(not isinstance(x, bool) and isinstance(x, int | float) for x in w)
            and 0 <= w[0] < w[1] <= p["eps_max"]):
        raise _err(where, f"energy_window = {w!r}: must be [a, b] with 0 ≤ a < b ≤ eps_max "
                          f"({p['eps_max']!r})")


def _check_scene_base(p: Mapping[str, Any], where: str, folder: Path) -> None:
    from aeproc.synthesis.scene import list_presets

    if bool(p["preset"]) == bool(p["file"]):
        raise _err(where, f"preset = {p['preset']!r}, file = {p['file']!r}: give exactly "
                          "one of them (a preset name or a scene file)")
    if p["preset"] and p["preset"] not in list_presets():
        raise _err(where, f"preset = {p['preset']!r}: must be one of "
                          f"{', '.join(list_presets())}")
    if p["file"] and not (folder / p["file"]).is_file():
        raise _err(where, f"file = {p['file']!r}: no such scene file")
    if not isinstance(p["changes"], Mapping):
        raise _err(where, f"changes = {p['changes']!r}: must be a table")
    if not isinstance(p["sensor"], str):
        raise _err(where, f"sensor = {p['sensor']!r}: must be a sensor name")
    _number(where, "match_window_s", p["match_window_s"], lo=0)
    _number(where, "amplitude_bins", p["amplitude_bins"], integer=True, lo=0)


def _nested(name: str, value: Any) -> dict[str, Any]:
    """``"load.normal_stress_Pa"`` → ``{"load": {"normal_stress_Pa": value}}``; a sensor's
    key is ``"sensors.<NAME>.<key>"``."""
    *path, last = name.split(".")
    out: dict[str, Any] = {last: value}
    for part in reversed(path):
        out = {part: out}
    return out


def _merge(a: dict[str, Any], b: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), dict) \
            else v
    return out


@dataclass(frozen=True)
class Ensemble:
    """A validated ensemble: kind, base parameters, parameter grid and seeds.

    Parameters
    ----------
    kind : {"fbm", "scene"}
        What a run simulates (module docstring).
    base : dict
        Base parameters: for ``"fbm"`` the keys of :data:`FBM_DEFAULTS` (``N``, ``m``,
        ``lam``, ``eps_max``, ``E``, ``rule``, ``strong_fraction``, ``range_factor``,
        ``strain_points`` on ``[0, eps_max]``, ``energy_window`` ``[a, b]`` in strain,
        ``energy_bins``); for ``"scene"`` those of :data:`SCENE_DEFAULTS` (``preset`` or
        ``file``, ``sensor`` (default: the first recorded AE sensor), ``changes`` (a
        table merged into the scene, :meth:`aeproc.synthesis.scene.Scene.updated`),
        ``match_window_s``, ``amplitude_bins``). Missing keys take the defaults.
    grid : dict name -> list
        Values of each varied parameter; the points are the Cartesian product. For
        ``"fbm"`` a name is a base key; for ``"scene"`` a dotted scene key
        (``"load.normal_stress_Pa"``, ``"sensors.PZT.noise_rms_V"``).
    seeds : int
        Runs per parameter point, ≥ 1.
    base_seed : int
        Root of :class:`numpy.random.SeedSequence`, ≥ 0.
    name : str
    folder : pathlib.Path
        Where a relative scene ``file`` is looked up (the TOML file's folder).

    Raises
    ------
    AeprocError
        One line naming the key, the value and what is allowed.
    """

    kind: Kind
    base: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    seeds: int = 10
    base_seed: int = 0
    name: str = "ensemble"
    folder: Path = field(default=Path("."), compare=False)
    origin: str = field(default="[ensemble]", compare=False)

    def __post_init__(self) -> None:
        w = self.origin
        if self.kind not in ("fbm", "scene"):
            raise _err(w, f"kind = {self.kind!r}: must be one of 'fbm', 'scene'")
        _number(w, "seeds", self.seeds, integer=True, lo=0)
        if isinstance(self.base_seed, bool) or not isinstance(self.base_seed, int) \
                or self.base_seed < 0:
            raise _err(w, f"base_seed = {self.base_seed!r}: must be an integer ≥ 0")
        if not isinstance(self.name, str) or not self.name:
            raise _err(w, f"name = {self.name!r}: must be a non-empty string")
        defaults = FBM_DEFAULTS if self.kind == "fbm" else SCENE_DEFAULTS
        if not isinstance(self.base, Mapping):
            raise _err(w, f"[ensemble.{self.kind}] = {self.base!r}: must be a table")
        unknown = sorted(set(self.base) - set(defaults))
        if unknown:
            raise _err(w, f"[ensemble.{self.kind}] key {unknown[0]!r}: unknown; allowed: "
                          f"{', '.join(defaults)}")
        object.__setattr__(self, "base", {**defaults, **self.base})
        if not isinstance(self.grid, Mapping):
            raise _err(w, f"[ensemble.grid] = {self.grid!r}: must be a table")
        for k, v in self.grid.items():
            if not isinstance(v, list) or not v:
                raise _err(w, f"grid.{k} = {v!r}: must be a non-empty list of values")
            if self.kind == "fbm" and k not in FBM_DEFAULTS:
                raise _err(w, f"grid key {k!r}: unknown; allowed: {', '.join(FBM_DEFAULTS)}")
        object.__setattr__(self, "grid", {k: list(v) for k, v in self.grid.items()})
        for point in self.points():  # every point valid before any work
            self._check_point(point)

    def _check_point(self, point: Mapping[str, Any]) -> None:
        where = f"{self.origin} point {json.dumps(point, default=str)}"
        if self.kind == "fbm":
            _check_fbm({**self.base, **point}, where)
            return
        _check_scene_base(self.base, self.origin, self.folder)
        try:
            self.scene(point, 0)
        except (AeprocError, ValueError) as exc:
            raise _err(where, str(exc).splitlines()[0]) from None

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], *, origin: str = "[ensemble]",
                  folder: str | os.PathLike[str] = ".") -> Ensemble:
        """An ensemble from the ``[ensemble]`` table (a dict, as TOML reads it)."""
        if not isinstance(raw, Mapping):
            raise _err(origin, f"[ensemble] = {raw!r}: must be a table")
        allowed = ("name", "kind", "seeds", "base_seed", "grid", "fbm", "scene")
        unknown = sorted(set(raw) - set(allowed))
        if unknown:
            raise _err(origin, f"[ensemble] key {unknown[0]!r}: unknown; allowed: "
                               f"{', '.join(allowed)}")
        if "kind" not in raw:
            raise _err(origin, "[ensemble] has no kind: must be 'fbm' or 'scene'")
        kind = raw["kind"]
        if kind not in ("fbm", "scene"):
            raise _err(origin, f"kind = {kind!r}: must be one of 'fbm', 'scene'")
        other = "scene" if kind == "fbm" else "fbm"
        if other in raw:
            raise _err(origin, f"[ensemble.{other}] given for kind = {kind!r}: use "
                               f"[ensemble.{kind}]")
        return cls(kind=kind, base=raw.get(kind, {}), grid=raw.get("grid", {}),
                   seeds=raw.get("seeds", 10), base_seed=raw.get("base_seed", 0),
                   name=raw.get("name", "ensemble"), folder=Path(folder), origin=origin)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Ensemble:
        """Read the ``[ensemble]`` table of a TOML file."""
        p = Path(path)
        doc = read_toml(p, what="ensemble")
        if "ensemble" not in doc:
            raise AeprocError(f"{p}: no [ensemble] table")
        return cls.from_dict(doc["ensemble"], origin=str(p), folder=p.parent)

    def points(self) -> list[dict[str, Any]]:
        """The parameter points (grid order: the last name varies fastest)."""
        names = list(self.grid)
        return [dict(zip(names, vals, strict=True))
                for vals in itertools.product(*(self.grid[n] for n in names))]

    def scene(self, point: Mapping[str, Any], seed: int) -> Any:
        """The scene of one ``"scene"`` run: base, ``changes``, the point, the seed."""
        from aeproc.synthesis.scene import Scene, preset

        b = self.base
        s = preset(b["preset"]) if b["preset"] else Scene.from_toml(self.folder / b["file"])
        changes: dict[str, Any] = dict(b["changes"])
        for k, v in point.items():
            changes = _merge(changes, _nested(k, v))
        changes = _merge(changes, {"scene": {"seed": int(seed)}})
        return s.updated(changes)


def run_seed(base_seed: int, index: int) -> np.random.SeedSequence:
    """Child ``index`` of ``SeedSequence(base_seed).spawn(...)`` (rebuilt from its key)."""
    return np.random.SeedSequence(base_seed, spawn_key=(index,))


def run_key(kind: str, params: Mapping[str, Any], *, base_seed: int, index: int) -> str:
    """SHA-256 of (kind, full parameters, base seed and index, aeproc version)."""
    doc = {"kind": kind, "params": params, "base_seed": base_seed, "index": index,
           "aeproc_version": __version__}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def run_specs(ensemble: Ensemble, out_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """One plain-data spec per (point, seed), in point-major order (what a worker gets)."""
    out = Path(out_dir).resolve()
    specs = []
    for ip, point in enumerate(ensemble.points()):
        if ensemble.kind == "fbm":
            params = {**ensemble.base, **point}
        else:  # keyed by the scene's content, not its file name
            params = {**ensemble.base, "point": point,
                      "scene": ensemble.scene(point, 0).to_dict()}
        keyed = {k: v for k, v in params.items() if k not in _AGGREGATE_ONLY}
        for i in range(ensemble.seeds):
            key = run_key(ensemble.kind, keyed, base_seed=ensemble.base_seed, index=i)
            specs.append({"kind": ensemble.kind, "point_id": ip, "point": point,
                          "params": params, "base_seed": ensemble.base_seed, "index": i,
                          "key": key, "path": str(out / "runs" / f"{key[:32]}.npz")})
    return specs


def _fbm_run(spec: Mapping[str, Any]) -> dict[str, np.ndarray]:
    from models.shear_zone.fbm import Classification, simulate

    p = spec["params"]
    rng = np.random.default_rng(run_seed(spec["base_seed"], spec["index"]))
    res = simulate(int(p["N"]), m=float(p["m"]), lam=float(p["lam"]),
                   eps_max=float(p["eps_max"]), E=float(p["E"]), rng=rng,
                   classification=Classification(p["rule"], float(p["strong_fraction"]),
                                                 float(p["range_factor"])))
    grid = np.linspace(0.0, float(p["eps_max"]), int(p["strain_points"]))
    a, b = (float(x) for x in p["energy_window"])
    ev = res.events
    sel = (ev["strain"] > a) & (ev["strain"] <= b)
    return {"strain": grid, "stress_per_fiber": res.stress_per_fiber(grid),
            "energy": ev["energy"][sel].copy(), "n_events": np.array(res.n_events)}


def _match(onset: np.ndarray, hits: np.ndarray, window: int) -> np.ndarray:
    """Whether a hit onset lies in ``[onset − 2, onset + window]`` (samples) of each truth."""
    on = np.sort(hits)
    i = np.searchsorted(on, onset - 2)
    j = np.minimum(i, max(on.size - 1, 0))
    return (i < on.size) & (on[j] <= onset + window) if on.size else np.zeros(onset.size, bool)


def _scene_run(spec: Mapping[str, Any]) -> dict[str, np.ndarray]:
    from aeproc.detection.detector import detect
    from aeproc.synthesis.scene import Scene
    from aeproc.synthesis.synth import synth
    from models.shear_zone import attenuation

    seed = int(run_seed(spec["base_seed"], spec["index"]).generate_state(1, np.uint32)[0])
    scene = Scene.from_dict(spec["params"]["scene"]).updated({"scene": {"seed": seed}})
    name = spec["params"]["sensor"] or next(
        s.name for s in scene.recorded_sensors() if s.role in ("hf", "lf"))
    sensor = scene.sensor(name)
    r = synth(scene)
    st = r.stream.select(channel=name)
    cat = detect(st, roles=None, threshold_V=sensor.threshold_V, hdt_s=sensor.hdt_s)
    truth = r.truth[r.truth["sensor"] == name]
    found = _match(truth["onset_sample"].to_numpy(), cat["onset_sample"].to_numpy(),
                   round(float(spec["params"]["match_window_s"]) * sensor.fs_Hz))
    amp, e_rx = truth["amplitude_V"].to_numpy(), truth["received_energy"].to_numpy()
    pos = amp > 0  # received-energy threshold implied by the amplitude one (U ∝ A²)
    e_thr = float(np.median(e_rx[pos] * (sensor.threshold_V / amp[pos]) ** 2)) if pos.any() \
        else 0.0
    plane = attenuation.ShearPlane(scene.plane.length_m, scene.plane.width_m,
                                   scene.bundle.n_side)
    pred = attenuation.predicted_received_distribution(
        r.sources["source_energy"].to_numpy(), plane,
        attenuation.Sensor(tuple(sensor.position_m), threshold=e_thr))
    return {"amplitude_V": amp, "received_energy": e_rx, "found": found,
            "isolated": truth["isolated"].to_numpy(dtype=bool),
            "predicted_detected_fraction": np.array(pred.detected_fraction),
            "energy_threshold": np.array(e_thr), "n_hits": np.array(len(cat))}


def _save(path: Path, arrays: Mapping[str, np.ndarray], spec: Mapping[str, Any]) -> None:
    buf = io.BytesIO()
    meta = json.dumps({"key": spec["key"], "point": spec["point"], "index": spec["index"]},
                      default=str)
    np.savez(buf, __meta__=np.array(meta), **arrays)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.getvalue())


def load_run(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """The arrays one run saved (``OUT/runs/<key>.npz``)."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files if k != "__meta__"}


def run_one(spec: Mapping[str, Any]) -> dict[str, Any]:
    """Run one (point, seed) and save it atomically (what a worker runs); never raises.

    Returns
    -------
    dict
        ``key``, ``status`` (``"ran"`` or ``"failed"``) and ``reason`` (one line).
    """
    try:
        arrays = _fbm_run(spec) if spec["kind"] == "fbm" else _scene_run(spec)
        _save(Path(spec["path"]), arrays, spec)
    except Exception as exc:  # one run's failure is its own, reported, not raised
        line = (str(exc).strip().splitlines() or [""])[0]
        return {"key": spec["key"], "status": "failed", "reason": f"{type(exc).__name__}: {line}"}
    return {"key": spec["key"], "status": "ran", "reason": ""}


@dataclass
class EnsembleResult:
    """What :func:`run_ensemble` did and found.

    Attributes
    ----------
    ran, skipped : list of str
        Run keys computed now, and those already saved.
    failed : dict key -> str
        Failed runs with their one-line reason (their point is aggregated without them).
    tables : dict name -> pandas.DataFrame
        ``fbm``: ``stress`` (per point and strain), ``energy`` (per point),
        ``energy_pdf`` (per point and bin); ``scene``: ``completeness`` (per point and
        amplitude bin), ``detection`` (per point).
    files : dict name -> pathlib.Path
        ``OUT/<name>.csv`` of each table.
    """

    name: str
    out_dir: Path
    ran: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    tables: dict[str, Any] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)

    def text(self) -> str:
        """The end summary: ran / skipped / failed (with the reasons)."""
        return summary_text("ensemble", self, key_chars=16)


def run_ensemble(ensemble: Ensemble | str | os.PathLike[str], out_dir: str | os.PathLike[str],
                 *, scheduler: Any = None, workers: int | None = None,
                 progress: bool = False) -> EnsembleResult:
    """Run every (point, seed) of an ensemble on Dask, skip saved runs, aggregate.

    Parameters
    ----------
    ensemble : Ensemble or path
        An :class:`Ensemble` or a TOML file with an ``[ensemble]`` table.
    out_dir : path
        ``OUT``: ``runs/<key>.npz`` per run and ``<table>.csv`` per aggregate.
    scheduler : None, str or distributed.Client
        As for :func:`aeproc.campaign.engine.run_campaign`.
    workers : int, optional
        Worker processes of the embedded cluster.
    progress : bool
        A tqdm bar over the runs.

    Returns
    -------
    EnsembleResult
    """
    from aeproc.campaign._cluster import check_cluster_options
    from aeproc.core.outputs import check_output

    check_cluster_options(scheduler, workers)
    e = ensemble if isinstance(ensemble, Ensemble) else Ensemble.load(ensemble)
    out = Path(out_dir)
    inputs = [e.folder / e.base["file"]] if e.kind == "scene" and e.base["file"] else []
    check_output(out, inputs=inputs, what="ensemble output folder", folder=True)
    specs = run_specs(e, out)
    result = EnsembleResult(name=e.name, out_dir=out)
    todo = []
    for s in specs:
        (result.skipped.append(s["key"]) if Path(s["path"]).is_file() else todo.append(s))
    if todo:
        _submit(todo, scheduler, workers, result, progress=progress, desc=e.name)
    done = [s for s in specs if s["key"] not in result.failed and Path(s["path"]).is_file()]
    result.tables = aggregate(e, done)
    for name, df in result.tables.items():
        path = out / f"{name}.csv"
        with atomic_path(path) as tmp:
            df.to_csv(tmp, index=False)
        result.files[name] = path
    log.info(result.text())
    return result


def _submit(todo: list[dict[str, Any]], scheduler: Any, workers: int | None,
            result: EnsembleResult, *, progress: bool, desc: str) -> None:
    from distributed import as_completed
    from tqdm.auto import tqdm

    from aeproc.campaign._cluster import client_of

    show = bool(progress) and sys.stderr is not None
    with client_of(scheduler, workers) as client, \
            tqdm(total=len(todo), desc=desc, unit="run", disable=not show) as bar:
        futures = {client.submit(run_one, s, key=f"aeproc-ensemble-{s['key'][:24]}",
                                 pure=False): s for s in todo}
        for fut in as_completed(futures):
            key = futures[fut]["key"]
            if fut.status == "error":  # the worker died (run_one itself never raises)
                exc = fut.exception()
                result.failed[key] = f"{type(exc).__name__}: {exc}".splitlines()[0]
            else:
                r = fut.result()
                (result.ran.append(key) if r["status"] == "ran"
                 else result.failed.__setitem__(key, r["reason"]))
            bar.update(1)
    order = {s["key"]: i for i, s in enumerate(todo)}
    result.ran.sort(key=order.get)


# ------------------------------------------------------------------ aggregates

def aggregate(ensemble: Ensemble, specs: list[dict[str, Any]]) -> dict[str, Any]:
    """The aggregate tables of the saved runs ``specs`` (see :class:`EnsembleResult`)."""
    import pandas as pd

    by_point: dict[int, list[dict[str, np.ndarray]]] = {}
    for s in specs:
        by_point.setdefault(s["point_id"], []).append(load_run(s["path"]))
    points = ensemble.points()
    parts: dict[str, list[Any]] = {}
    for ip, runs in sorted(by_point.items()):
        point = points[ip]
        if ensemble.kind == "fbm":
            tabs = _fbm_tables({**ensemble.base, **point}, runs, ensemble.base_seed)
        else:
            tabs = _scene_tables(ensemble.base, runs)
        for name, df in tabs.items():
            parts.setdefault(name, []).append(df.assign(point_id=ip, **{
                k: (json.dumps(v) if isinstance(v, list | dict) else v)
                for k, v in point.items()}))
    return {k: pd.concat(v, ignore_index=True) for k, v in parts.items()}


def _bootstrap_se(values: list[np.ndarray], stat: Any, *, seed: int) -> float:
    """Std of ``stat`` over resamples of the runs (with replacement), ``_N_BOOT`` of them."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**31,)))
    n = len(values)
    if n < 2:
        return float("nan")
    reps = [stat(np.concatenate([values[i] for i in rng.integers(0, n, n)]))
            for _ in range(_N_BOOT)]
    return float(np.std(reps, ddof=1))


def _fbm_tables(p: Mapping[str, Any], runs: list[dict[str, np.ndarray]],
                seed: int) -> dict[str, Any]:
    import pandas as pd

    from models.shear_zone.renewal import renewal

    strain = runs[0]["strain"]
    S = np.stack([r["stress_per_fiber"] for r in runs])
    pred = renewal(m=float(p["m"]), lam=float(p["lam"]), E=float(p["E"]), strain=strain)
    n = S.shape[0]
    stress = pd.DataFrame({
        "strain": strain, "n_runs": n, "mean": S.mean(axis=0),
        "std": S.std(axis=0, ddof=1) if n > 1 else np.nan,
        "p05": np.percentile(S, 5, axis=0), "p95": np.percentile(S, 95, axis=0),
        "theory_mean": pred.mean_stress,
        # fibers independent: the per-fiber stress of N fibers fluctuates by E std(A)/√N
        "theory_std": float(p["E"]) * pred.carried_strain_std / math.sqrt(int(p["N"])),
    })
    window = tuple(float(x) for x in p["energy_window"])
    energies = [r["energy"] for r in runs]
    pooled = np.concatenate(energies)
    # E[ln U] of the renewal energy pdf, on a grid of thresholds t (U = E t²/2)
    t = np.geomspace(1e-6 * float(p["lam"]), 20.0 * float(p["lam"]), 4001)
    g = pred.threshold_pdf(t, window=window)
    ln_u = np.log(0.5 * float(p["E"]) * t * t)
    theory_ln = float(np.trapezoid(g * ln_u, t) / np.trapezoid(g, t))
    with np.errstate(divide="ignore"):
        mean_ln = float(np.mean(np.log(pooled))) if pooled.size else float("nan")
    se = _bootstrap_se([np.log(e) for e in energies], np.mean, seed=seed)
    energy = pd.DataFrame([{
        "n_runs": n, "n_events": int(pooled.size), "window_lo": window[0],
        "window_hi": window[1], "log_energy_mean": mean_ln, "log_energy_mean_se": se,
        "theory_log_energy_mean": theory_ln,
        "events_per_fiber": pooled.size / (n * int(p["N"])),
        "theory_events_per_fiber": pred.events_in_window(window),
    }])
    tables = {"stress": stress, "energy": energy}
    nb = int(p["energy_bins"])
    if nb and pooled.size:
        edges = np.geomspace(pooled.min(), pooled.max() * (1 + 1e-12), nb + 1)
        counts = np.histogram(pooled, edges)[0]
        fine = np.geomspace(edges[0], edges[-1], 64 * nb + 1)
        dens = pred.energy_pdf(fine, window=window)
        cum = np.concatenate([[0.0], np.cumsum(np.diff(fine) * 0.5 * (dens[1:] + dens[:-1]))])
        prob = np.diff(cum[:: 64])
        tables["energy_pdf"] = pd.DataFrame({
            "energy_lo": edges[:-1], "energy_hi": edges[1:], "count": counts,
            "fraction": counts / pooled.size, "theory_fraction": prob})
    return tables


def _scene_tables(base: Mapping[str, Any], runs: list[dict[str, np.ndarray]]) -> dict[str, Any]:
    import pandas as pd

    from aeproc.analysis.stats import fit_power_law

    amp = np.concatenate([r["amplitude_V"] for r in runs])
    found = np.concatenate([r["found"] for r in runs]).astype(bool)
    e_rx = np.concatenate([r["received_energy"] for r in runs])
    iso = np.concatenate([r["isolated"] for r in runs]).astype(bool)
    tables: dict[str, Any] = {}
    nb = int(base["amplitude_bins"])
    pos = amp > 0
    if nb and pos.sum() > 1:
        edges = np.geomspace(amp[pos].min(), amp[pos].max() * (1 + 1e-12), nb + 1)
        idx = np.clip(np.searchsorted(edges, amp[pos], side="right") - 1, 0, nb - 1)
        n_all = np.bincount(idx, minlength=nb)
        n_det = np.bincount(idx, weights=found[pos], minlength=nb).astype(int)
        n_iso = np.bincount(idx, weights=iso[pos], minlength=nb).astype(int)
        n_iso_det = np.bincount(idx, weights=(found & iso)[pos], minlength=nb).astype(int)
        with np.errstate(invalid="ignore", divide="ignore"):
            tables["completeness"] = pd.DataFrame({
                "amplitude_lo_V": edges[:-1], "amplitude_hi_V": edges[1:], "n_true": n_all,
                "n_detected": n_det, "completeness": n_det / n_all, "n_isolated": n_iso,
                "n_isolated_detected": n_iso_det,
                "completeness_isolated": n_iso_det / n_iso})
    det = e_rx[found & (e_rx > 0)]
    alpha = alpha_se = float("nan")
    if det.size >= 100:  # fit_power_law keeps ≥ 50 in the tail
        fit = fit_power_law(det, n_boot=0)
        alpha, alpha_se = float(fit.alpha), float(fit.alpha_se)
    pred = np.array([float(r["predicted_detected_fraction"]) for r in runs])
    obs = np.array([r["found"].mean() if r["found"].size else np.nan for r in runs])
    tables["detection"] = pd.DataFrame([{
        "n_runs": len(runs), "n_true": int(found.size), "n_detected": int(found.sum()),
        "detected_fraction": float(np.nanmean(obs)),
        "detected_fraction_std": float(np.nanstd(obs, ddof=1)) if len(runs) > 1 else np.nan,
        "theory_detected_fraction": float(pred.mean()),
        "energy_exponent": alpha, "energy_exponent_se": alpha_se,
    }])
    return tables
