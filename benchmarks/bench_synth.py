"""Speed and accuracy of aeproc.synthesis.synth: what reusing responses and templates costs.

Tables:

1. Kernel reuse. The structure's response to a unit force sample, computed once and convolved
   with each event's force, against a fresh ``models.grain.response.respond`` per event: error and
   time per event (same forces).
2. Template sharing (``templates = "shared"``) against per-event forces (``"per_event"``:
   each collision at its own speed v = v_ref √(E/E_ref), each friction event its own 1/f²
   realisation), both with reused kernels: per-event waveform and V·s differences and time.
   For friction the per-event difference is that of two independent realisations; what
   sharing can bias is the V·s *distribution*, measured by its KS distance (bank sizes 1–64).
3. Throughput of a whole preset scene (force + accelerometer + piezo), shared versus
   per-event, with peak traced memory.
4. The command users run, ``aeproc synth <scene> -o DIR`` in a fresh process (start-up,
   imports, compiled kernels and the write included), on the shipped sample's scene:
   the previous event-by-event code (run through the same command with the previous
   ``_per_event_waves`` patched in and one thread) against the current batched code,
   best of 3, alternating, with the real-time factor; and the inner API ``synth(scene)``
   in one warm process, both codes, ``workers`` 1 and 2, with the largest difference of
   the records (0: bit-identical).

5. With ``--baseline DIR`` (a folder holding another version's ``aeproc`` and ``models``
   packages, e.g. a ``git worktree`` of an older commit): that version against the current
   one on the sample scene, in fresh processes alternating (best of 3), the command and the
   warm inner API (``synth(scene)`` after one warm-up call in the same process), with the
   largest difference of the float32 records and of the float64 records without the ADC
   step, and the truth's largest relative difference.

Usage::

    .venv/bin/python benchmarks/bench_synth.py [--quick] [--baseline DIR]
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aeproc.reporting.demo import sample_scene
from aeproc.synthesis import waveforms as sw
from aeproc.synthesis.scene import Scene
from aeproc.synthesis.synth import synth

REPO = Path(__file__).resolve().parents[1]
SAMPLE_SCENE = REPO / "sample_waveforms" / "glass-4mm-60kPa" / "scene.toml"

#: The previous event-by-event ``_per_event_waves`` (one FFT convolution and one friction
#: draw per event), kept as source so that a fresh process can patch it in without
#: importing this module; ``use_previous()`` also pins ``workers=1`` (noise drawn inline).
PREVIOUS = '''
import functools, math
import numpy as np
from aeproc.synthesis import synth as _sm
from aeproc.synthesis import waveforms as _sw


def previous_per_event_waves(scene, src, sensor, cache, gain, rng, workers=1):
    ex = scene.excitation
    chains = {}
    waves = []
    e_ratio = src["source_energy"].to_numpy(float) / scene.reference_energy
    for st, kind, er, gn in zip(src["structure"], src["excitation"], e_ratio, gain,
                                strict=True):
        if (st, kind) not in chains:
            chains[(st, kind)] = _sw.SensorChain(_sm._structure(st, scene, cache), sensor,
                                                 scene, kind, cache=cache)
        chain = chains[(st, kind)]
        if gn <= 0:
            waves.append(np.zeros(0))
            continue
        if kind == "collision":
            f = _sw.collision_force(scene, speed_m_s=ex.impact_speed_m_s * math.sqrt(er),
                                    fs=chain.fs_model)
        else:
            f = _sw.friction_forces(scene, rms_force_N=ex.friction_rms_force_N * math.sqrt(er),
                                    fs=chain.fs_model, n=1, rng=rng)[0]
        w = chain.shared(f) * math.sqrt(gn)
        waves.append(_sw.trim(w, tol=scene.synthesis.template_tol)[0])
    return waves


def use_previous():
    """Patch the previous code into aeproc.synthesis.synth (undo with the returned call)."""
    saved = (_sm._per_event_waves, _sm.synth)
    _sm._per_event_waves = previous_per_event_waves
    _sm.synth = functools.partial(saved[1], workers=1)

    def undo():
        _sm._per_event_waves, _sm.synth = saved
    return undo
'''

#: A fresh process running the ``aeproc`` command; argv[1] "previous" patches PREVIOUS in.
_RUNNER = """
import sys
if sys.argv[1] == "previous":
    exec(compile(sys.argv[2], "previous", "exec"), ns := {})
    ns["use_previous"]()
from aeproc.cli import main
sys.exit(main(sys.argv[3:]))
"""

PZT = {"name": "PZT", "role": "hf", "fs_Hz": 1e6, "band_Hz": [30e3, 80e3],
       "position_m": [0.0, 0.0, 0.03], "quantity": "velocity", "sensitivity": 100.0,
       "preamp_gain_dB": 34.0, "coupling": 3e-4, "noise_rms_V": 0.0, "threshold_V": 6e-3}


def _events_scene(n: int, *, excitation: float, fiber_class: str, seed: int = 1,
                  templates: str = "shared", bank: int = 16) -> Scene:
    """n well-separated events at the foot point with bundle energies E = t²/2, t ~ Weibull(2)."""
    rng = np.random.default_rng(seed)
    t = rng.weibull(2.0, n)
    spacing = 0.03
    return Scene.from_dict({
        "scene": {"name": "bench", "duration_s": 0.01 + spacing * n, "source": "list",
                  "seed": seed},
        "load": {"normal_stress_Pa": 60e3},
        "structures": {"radius_m": 1e-3},
        "events": {"time_s": (0.005 + spacing * np.arange(n)).tolist(),
                   "source_energy": (0.5 * t**2 + 1e-6).tolist(), "fiber_class": fiber_class},
        "excitation": {"collision_fraction": excitation, "reference_energy": 0.5},
        "synthesis": {"templates": templates, "friction_bank": bank, "max_template_s": 0.02,
                      "dtype": "float64"},
        "sensors": [PZT],
    })


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _timed_cpu(fn):
    """``fn()``, its wall time and its CPU time (user + system of this process, s)."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def _segments(r, n_seg: int):
    x = r.stream[0].data
    on = r.truth["onset_sample"].to_numpy()
    return [x[o:o + n_seg] for o in on]


def table_kernels(quick: bool) -> str:
    s = _events_scene(2, excitation=1.0, fiber_class="weak")
    rows = ["| structure | excitation | events | fresh respond (ms/event) | reused kernel "
            "(ms/event) | speed-up | max rel. error |", "|---|---|---|---|---|---|---|"]
    n = 5 if quick else 20
    rng = np.random.default_rng(0)
    for st in ("tetrahedron", "force_chain"):
        structure = sw.build_structure(st, s)
        for kind in ("collision", "friction"):
            chain = sw.SensorChain(structure, s.sensor("PZT"), s, kind)
            chain.kernels  # noqa: B018 - computed once, outside the timing (that is the reuse)
            if kind == "collision":
                forces = [sw.collision_force(s, speed_m_s=v, fs=chain.fs_model)
                          for v in rng.uniform(0.01, 0.2, n)]
            else:
                forces = sw.friction_forces(s, rms_force_N=0.1, fs=chain.fs_model, n=n, rng=rng)
            fresh, t_fresh = _timed(lambda c=chain, fs=forces: [c.exact(f) for f in fs])
            reuse, t_reuse = _timed(lambda c=chain, fs=forces: [c.shared(f) for f in fs])
            err = max(np.linalg.norm(a - b) / np.linalg.norm(a)
                      for a, b in zip(fresh, reuse, strict=True))
            rows.append(f"| {st} | {kind} | {n} | {1e3 * t_fresh / n:.1f} | "
                        f"{1e3 * t_reuse / n:.2f} | {t_fresh / t_reuse:.0f}× | {err:.1e} |")
    return "\n".join(rows)


def table_templates(quick: bool) -> str:
    n = 40 if quick else 150
    rows = ["| structure | excitation | events | shared (s) | per-event (s) | "
            "waveform rel. L2 diff. (median / 90 %) | V·s rel. diff. (median / 90 %) | "
            "V·s KS distance |", "|---|---|---|---|---|---|---|---|"]
    for cls, st in (("weak", "tetrahedron"), ("strong", "force_chain")):
        for kind, frac in (("collision", 1.0), ("friction", 0.0)):
            sh, t_sh = _timed(lambda c=cls, f=frac: synth(_events_scene(n, excitation=f,
                                                                        fiber_class=c)))
            pe, t_pe = _timed(lambda c=cls, f=frac: synth(_events_scene(
                n, excitation=f, fiber_class=c, templates="per_event")))
            seg = 20_000
            d = [np.linalg.norm(a - b) / np.linalg.norm(b)
                 for a, b in zip(_segments(sh, seg), _segments(pe, seg), strict=True)
                 if np.linalg.norm(b) > 0]
            vs_sh = sh.truth["signal_strength_Vs"].to_numpy()
            vs_pe = pe.truth["signal_strength_Vs"].to_numpy()
            ok = np.isfinite(vs_sh) & np.isfinite(vs_pe)
            rel = np.abs(vs_sh[ok] / vs_pe[ok] - 1)
            ks = _ks(vs_sh[ok] / np.sqrt(sh.truth["source_energy"].to_numpy()[ok]),
                     vs_pe[ok] / np.sqrt(pe.truth["source_energy"].to_numpy()[ok]))
            rows.append(f"| {st} | {kind} | {n} | {t_sh:.2f} | {t_pe:.2f} | "
                        f"{np.median(d):.3f} / {np.quantile(d, 0.9):.3f} | "
                        f"{np.median(rel):.3f} / {np.quantile(rel, 0.9):.3f} | {ks:.3f} |")
    return "\n".join(rows)


def _ks(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import ks_2samp

    return float(ks_2samp(a, b).statistic)


def table_bank(quick: bool) -> str:
    n = 60 if quick else 200
    ref = synth(_events_scene(n, excitation=0.0, fiber_class="weak", templates="per_event",
                              seed=2))
    v_ref = ref.truth["signal_strength_Vs"] / np.sqrt(ref.truth["source_energy"])
    rows = ["| friction bank | V·s/√E KS distance to per-event | 95 % KS critical value |",
            "|---|---|---|"]
    crit = 1.36 * np.sqrt(2.0 / n)
    for bank in (1, 4, 16, 64):
        r = synth(_events_scene(n, excitation=0.0, fiber_class="weak", bank=bank, seed=2))
        v = r.truth["signal_strength_Vs"] / np.sqrt(r.truth["source_energy"])
        rows.append(f"| {bank} | {_ks(v.dropna().to_numpy(), v_ref.dropna().to_numpy()):.3f} "
                    f"| {crit:.3f} |")
    return "\n".join(rows)


def table_throughput(quick: bool) -> str:
    duration = 1.0 if quick else 10.0
    rows = ["| scene | mode | record (s) | samples | source events | wall (s) | "
            "samples/s | × real time | peak traced memory (MB) |",
            "|---|---|---|---|---|---|---|---|---|"]
    base = sample_scene().updated({"scene": {"duration_s": duration}})
    t_shared = None
    for mode in ("shared", "per_event"):
        s = base.updated({"synthesis": {"templates": mode}})
        tracemalloc.start()
        r, dt = _timed(lambda sc=s: synth(sc))
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        n = sum(tr.stats.npts for tr in r.stream)
        if mode == "shared":
            t_shared = dt / s.duration_s
        ratio = "" if mode == "shared" else f" ({dt / s.duration_s / t_shared:.1f}× shared)"
        # (kernels, bundle and noise are computed in both modes: the ratio is of whole runs)
        rows.append(f"| {s.name} | {mode} | {s.duration_s:g} | {n:,} | {len(r.sources)} | "
                    f"{dt:.2f}{ratio} | {n / dt / 1e6:.2f} M | {s.duration_s / dt:.1f} | "
                    f"{peak:.0f} |")
    return "\n".join(rows)


def _previous():
    ns: dict = {}
    exec(compile(PREVIOUS, "previous", "exec"), ns)
    return ns["use_previous"]


def _command(code: str, scene: Path, out: Path, extra: list[str]) -> float:
    """Wall time (s) of one fresh ``aeproc synth`` process (start-up and write included)."""
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", _RUNNER, code, PREVIOUS, "synth", str(scene),
                    "-o", str(out), *extra], check=True, capture_output=True, cwd=REPO)
    return time.perf_counter() - t0


def _max_diff(a, b) -> float:
    return max(float(np.max(np.abs(x.data.astype(float) - y.data.astype(float))))
               for x, y in zip(a, b, strict=True))


def table_command(quick: bool) -> str:
    """The command users run, fresh processes, previous against current code."""
    from aeproc.io import hdf5

    repeat = 2 if quick else 3
    duration = 10.0
    rows = [f"| code | record (s) | wall, best of {repeat} (s) | × real time | speed-up vs "
            "previous | max abs. difference of the records (V) |",
            "|---|---:|---:|---:|---:|---:|"]
    with tempfile.TemporaryDirectory() as tmp:
        outs = {c: Path(tmp) / c for c in ("previous", "current")}
        best = {c: float("inf") for c in outs}
        for _ in range(repeat):  # alternating: a burst of load hits both
            for code, out in outs.items():
                best[code] = min(best[code], _command(code, SAMPLE_SCENE, out, []))
        diff = _max_diff(hdf5.read_stream(outs["previous"] / "waveforms.h5"),
                         hdf5.read_stream(outs["current"] / "waveforms.h5"))
        start = min(_command("current", SAMPLE_SCENE, Path(tmp) / "short",
                             ["--duration-s", "0.01"]) for _ in range(repeat))
    for code in outs:
        ratio = best["previous"] / best[code]
        d = "—" if code == "previous" else f"{diff:.1e}"
        rows.append(f"| {code} | {duration:g} | {best[code]:.2f} | {duration / best[code]:.2f} "
                    f"| {ratio:.2f}× | {d} |")
    rows.append(f"| current, `--duration-s 0.01` (the fixed start-up cost) | 0.01 | {start:.2f} "
                f"| — | — | — |")
    marginal = max(best["current"] - start, 1e-9)
    rows.append("")
    rows.append(f"Beyond the fixed start-up cost ({start:.1f} s: Python, numpy, scipy.signal, "
                f"pandas, ObsPy, h5py, numba's cached kernels, the bundle), the current command "
                f"makes the 10 s record in {marginal:.2f} s: {duration / marginal:.1f}× real time "
                f"(previous: {duration / max(best['previous'] - start, 1e-9):.1f}×).")
    return "\n".join(rows)


#: A fresh process timing ``synth(scene)`` warm (argv: scene, repeats, output .npz path):
#: one warm-up call, then the best of ``repeats``; it saves the records (float32 as
#: synthesised, and float64 without the ADC step) and the truth's numeric columns.
_API_RUNNER = """
import json, sys, time
import numpy as np
from aeproc.synthesis.scene import load_scene
from aeproc.synthesis.synth import synth
scene = load_scene(sys.argv[1])
raw = scene.updated({"synthesis": {"dtype": "float64"},
                     "sensors": {x.name: {"lsb_V": 0.0} for x in scene.sensors}})
synth(scene)
best, best_cpu, stages = float("inf"), float("inf"), {}
for _ in range(int(sys.argv[2])):
    t0, c0 = time.perf_counter(), time.process_time()
    r = synth(scene)
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    best_cpu = min(best_cpu, cpu)
    if dt < best:
        best, stages = dt, dict(r.timings_s)
r64 = synth(raw)
arrays = {f"f32:{tr.id}": tr.data for tr in r.stream}
arrays.update({f"f64:{tr.id}": tr.data for tr in r64.stream})
arrays.update({f"truth:{c}": r.truth[c].to_numpy() for c in r.truth.columns
               if r.truth[c].dtype.kind in "fiub"})
np.savez(sys.argv[3], **arrays)
print(json.dumps({"best_s": best, "best_cpu_s": best_cpu, "stages_s": stages}))
"""


def _baseline_env(baseline: Path | None) -> dict[str, str]:
    import os

    env = dict(os.environ)
    if baseline is not None:  # the baseline's packages shadow the editable install
        env["PYTHONPATH"] = str(baseline)
    return env


def _records_diff(a: dict, b: dict, prefix: str) -> float:
    return max(float(np.max(np.abs(a[k].astype(float) - b[k].astype(float))))
               for k in a if k.startswith(prefix))


def _truth_rel_diff(a: dict, b: dict) -> float:
    out = 0.0
    for k in a:
        if not k.startswith("truth:"):
            continue
        x, y = a[k].astype(float), b[k].astype(float)
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            return float("inf")
        ok = ~np.isnan(x)
        scale = np.maximum(np.abs(x[ok]), np.finfo(float).tiny)
        out = max(out, float(np.max(np.abs(x[ok] - y[ok]) / scale, initial=0.0)))
    return out


def table_baseline(quick: bool, baseline: Path) -> str:
    """A baseline version against the current one: the command and the warm API."""
    import json

    from aeproc.io import hdf5

    repeat = 2 if quick else 3
    duration = 10.0
    codes = {"baseline": Path(baseline).resolve(), "current": None}
    best_cmd = {c: float("inf") for c in codes}
    best_api = {c: float("inf") for c in codes}
    best_start = {c: float("inf") for c in codes}
    best_cpu = {c: float("inf") for c in codes}
    stages: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        arrays = {}
        for _ in range(repeat):  # alternating rounds: a burst of load hits both
            for code, path in codes.items():
                out = Path(tmp) / f"cmd-{code}"
                shutil.rmtree(out, ignore_errors=True)
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-c", _RUNNER, "current", "", "synth",
                                str(SAMPLE_SCENE), "-o", str(out)], check=True,
                               capture_output=True, cwd=tmp, env=_baseline_env(path))
                best_cmd[code] = min(best_cmd[code], time.perf_counter() - t0)
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-c", _RUNNER, "current", "", "synth",
                                str(SAMPLE_SCENE), "-o", str(Path(tmp) / f"short-{code}"),
                                "--duration-s", "0.01"],
                               check=True, capture_output=True, cwd=tmp,
                               env=_baseline_env(path))
                best_start[code] = min(best_start[code], time.perf_counter() - t0)
                npz = Path(tmp) / f"api-{code}.npz"
                res = subprocess.run([sys.executable, "-c", _API_RUNNER, str(SAMPLE_SCENE),
                                      str(repeat), str(npz)], check=True, capture_output=True,
                                     text=True, cwd=tmp, env=_baseline_env(path))
                info = json.loads(res.stdout.strip().splitlines()[-1])
                best_cpu[code] = min(best_cpu[code], info["best_cpu_s"])
                if info["best_s"] < best_api[code]:
                    best_api[code], stages[code] = info["best_s"], info["stages_s"]
                with np.load(npz) as z:
                    arrays[code] = {k: z[k] for k in z.files}
        files = {c: hdf5.read_stream(Path(tmp) / f"cmd-{c}" / "waveforms.h5") for c in codes}
        cmd_diff = _max_diff(files["baseline"], files["current"])
    a, b = arrays["baseline"], arrays["current"]
    rows = [f"| code | command, wall best of {repeat} (s) | command × real time | command "
            f"`--duration-s 0.01` (start-up, s) | warm `synth(scene)`, best of {repeat} (s) | "
            "API × real time | API CPU time, best (s) | API × real time in CPU time | "
            "API speed-up (wall / CPU) | max abs. difference, float32 records (V) | "
            "float64 records, no ADC step (V) | truth max rel. difference |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    diffs = {"baseline": ("—", "—", "—"),
             "current": (f"{cmd_diff:.1e}", f"{_records_diff(a, b, 'f64:'):.1e}",
                         f"{_truth_rel_diff(a, b):.1e}")}
    for code in codes:
        d32, d64, dtr = diffs[code]
        rows.append(
            f"| {code} | {best_cmd[code]:.2f} | {duration / best_cmd[code]:.2f} | "
            f"{best_start[code]:.2f} | {best_api[code]:.2f} | {duration / best_api[code]:.1f} | "
            f"{best_cpu[code]:.2f} | {duration / best_cpu[code]:.1f} | "
            f"{best_api['baseline'] / best_api[code]:.2f}× / "
            f"{best_cpu['baseline'] / best_cpu[code]:.2f}× | {d32} | {d64} | {dtr} |")
    rows.append("")
    for code in codes:
        st = ", ".join(f"{k} {v:.2f} s" for k, v in stages[code].items())
        rows.append(f"Stages of the best warm run, {code}: {st}.  ")
    rows.append(f"float32 records of the warm API identical: "
                f"{'yes' if _records_diff(a, b, 'f32:') == 0 else 'no'}.")
    return "\n".join(rows)


def _truth_diff(a, b) -> str:
    """Largest relative difference of two truth tables' float columns ("no" if any other
    column or the NaN pattern differs)."""
    if list(a.columns) != list(b.columns) or len(a) != len(b):
        return "no"
    worst = 0.0
    for c in a.columns:
        x, y = a[c].to_numpy(), b[c].to_numpy()
        if a[c].dtype.kind != "f":
            if not a[c].equals(b[c]):
                return "no"
            continue
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            return "no"
        ok = ~np.isnan(x)
        scale = np.maximum(np.abs(x[ok]), np.finfo(float).tiny)
        worst = max(worst, float(np.max(np.abs(x[ok] - y[ok]) / scale, initial=0.0)))
    return f"{worst:.1e}"


def table_api(quick: bool) -> str:
    """``synth(scene)`` in one warm process: previous against current code, workers 1 and 2."""
    from aeproc.synthesis.scene import load_scene

    repeat = 2 if quick else 3
    scene = load_scene(SAMPLE_SCENE)
    use_previous = _previous()
    synth(scene)  # warm: imports, compiled kernels
    runs = {}
    for _ in range(repeat):  # alternating rounds
        undo = use_previous()
        try:
            runs.setdefault("previous (event by event, 1 thread)", []).append(
                _timed(lambda: synth(scene, workers=1)))
        finally:
            undo()
        for w in (1, 2):
            runs.setdefault(f"current, workers={w}", []).append(
                _timed(lambda w=w: synth(scene, workers=w)))
    ref_name = "previous (event by event, 1 thread)"
    ref = runs[ref_name][0][0]
    t_ref = min(t for _, t in runs[ref_name])
    rows = [f"| code | wall, best of {repeat} (s) | × real time | speed-up vs previous | "
            "max abs. difference of the records (V) | truth: max rel. difference (other "
            "columns identical) |", "|---|---:|---:|---:|---:|:---:|"]
    for name, res in runs.items():
        r, t = res[0][0], min(t for _, t in res)
        rows.append(f"| {name} | {t:.2f} | {scene.duration_s / t:.1f} | {t_ref / t:.2f}× | "
                    f"{_max_diff(ref.stream, r.stream):.1e} | {_truth_diff(ref.truth, r.truth)} |")
    r = runs["current, workers=2"][0][0]
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in r.timings_s.items())
    rows += ["", f"Stages of the current code (workers=2, one run): {stages}."]
    return "\n".join(rows)


def table_convolution(quick: bool) -> str:
    """The ``convolution`` knob: time and difference of the records, fft / direct / auto."""
    from aeproc.synthesis.scene import load_scene

    repeat = 1 if quick else 3
    base = load_scene(SAMPLE_SCENE)
    raw = base.updated({"synthesis": {"dtype": "float64"},
                        "sensors": {x.name: {"lsb_V": 0.0} for x in base.sensors}})
    synth(raw)  # warm
    runs, f32 = {}, {}
    for _ in range(repeat):  # alternating rounds
        for m in ("fft", "direct", "auto"):
            sc = raw.updated({"synthesis": {"convolution": m}})
            runs.setdefault(m, []).append(_timed_cpu(lambda sc=sc: synth(sc)))
    for m in runs:
        f32[m] = synth(base.updated({"synthesis": {"convolution": m}})).stream
    rows = [f"| convolution | wall, best of {repeat} (s) | CPU, best of {repeat} (s) | CPU time "
            "/ fft | max abs. difference vs fft / trace peak (float64, no ADC step) | vs direct "
            "| float32 sample record identical to fft |", "|---|---:|---:|---:|---:|---:|:---:|"]
    t_fft = min(c for _, _, c in runs["fft"])

    def rel(a, b):
        return max(float(np.max(np.abs(x.data - y.data)) / np.max(np.abs(x.data)))
                   for x, y in zip(a, b, strict=True))

    ref, direct = runs["fft"][0][0].stream, runs["direct"][0][0].stream
    for m, res in runs.items():
        r, t, c = res[0][0], min(x[1] for x in res), min(x[2] for x in res)
        same = all(np.array_equal(x.data, y.data) for x, y in zip(f32["fft"], f32[m],
                                                                   strict=True))
        rows.append(f"| {m} | {t:.2f} | {c:.2f} | {c / t_fft:.2f} | {rel(ref, r.stream):.1e} | "
                    f"{rel(direct, r.stream):.1e} | {'yes' if same else 'no'} |")
    return "\n".join(rows)


def main(quick: bool = False, baseline: Path | None = None) -> str:
    """Run the synth benchmarks; return the markdown section (``baseline``: table 5)."""
    extra = []
    if baseline is not None:
        extra = ["### Baseline against current: the sample scene, command and warm API "
                 f"(baseline `{baseline}`)", table_baseline(quick, baseline), ""]
    parts = [
        "## synth: reuse of responses and templates",
        "",
        "Times are wall times on a shared machine; compare the rows of one table (measured "
        "in the same run, alternating, best of 3), not absolute times across runs. The whole-"
        "scene table at the end runs under tracemalloc, which slows allocation-heavy code.",
        "",
        "### The command users run: `aeproc synth sample_waveforms/glass-4mm-60kPa/scene.toml "
        "-o DIR` (fresh process, write included)",
        table_command(quick),
        "",
        "### Inner API: `synth(scene)` on the sample's scene, warm process",
        table_api(quick),
        "",
        "### `[synthesis] convolution`: FFT against the direct sums (sample scene)",
        table_convolution(quick),
        "",
        "### Kernel reuse (exact) vs a fresh `respond` per event, piezo at 1 MHz",
        table_kernels(quick),
        "",
        "### Shared templates vs per-event forces (reference), 4 mm / 60 kPa structures",
        table_templates(quick),
        "",
        "### Friction bank size: V·s distribution against per-event realisations",
        table_bank(quick),
        "",
        "### Whole scene (sample scene: force 1.62 kHz, accelerometer 50 kHz, piezo 500 kHz)",
        table_throughput(quick),
        "",
        "Recommendation: `templates = \"per_event\"` (default): each event's own force "
        "convolved with the reused kernels, which are exact (table 1) — it costs about as much "
        "as sharing for sparse scenes. `\"shared\"` (with `friction_bank = 64`) is the knob "
        "for dense scenes (1 mm beads): it ignores the speed dependence of the Hertz contact "
        "time (t_c ∝ v^-1/5), which table 2 shows as the V·s difference of collision events; "
        "a small friction bank biases the V·s distribution (table 3). "
        "`convolution = \"auto\"` (default) takes per batch of events the cheaper of the "
        "compiled direct sums and the batched FFTs; it differs from `\"fft\"` (the previous "
        "event-by-event code, bit for bit) by ~1e-15 of a trace's peak (float64) and gives the "
        "same float32 sample records. `workers` changes no bit; keep 1 (default) on a shared "
        "machine.",
    ]
    parts[4:4] = extra  # after the introduction
    return "\n".join(parts)


if __name__ == "__main__":
    _base = sys.argv[sys.argv.index("--baseline") + 1] if "--baseline" in sys.argv else None
    print(main(quick="--quick" in sys.argv, baseline=None if _base is None else Path(_base)))
