"""Campaigns on dask.distributed: scaling from 1 to 2 workers, per-task overhead, memory.

Two campaigns of 8 synthetic experiments each: **long** experiments (20 s of 1 MHz AE
each; 10 s with ``--quick``), where the per-experiment work dominates as in a lab's
minutes-to-hours tests, and **short** ones (1 s each), where the fixed per-task costs do
(the per-task-overhead regime). Each campaign: two scenes synthesized with
:func:`aeproc.synthesis.synth.synth` (presets ``glass-1mm-30kPa`` and ``glass-4mm-60kPa``),
each listed by four experiment files (30–60 kPa) that read its ``waveforms.h5``; no
per-experiment HTML reports (the figures would dominate), small stacks (``n_boot = 50``,
``n_null = 50``) and no goodness-of-fit bootstrap. For 1 and 2 workers an embedded
``LocalCluster`` is started and warmed up (one experiment processed on every worker: the
numba kernels compiled, the modules imported), then the campaign is timed into a fresh
folder. The ratio of the two wall times is the speed-up (goal ≥ 1.8 on 2 cores).

Per-task overhead: the wall time of 200 no-op tasks through the same scheduler, per task;
and the time of a re-run where every experiment is done (the skip check), per experiment.
Memory: peak resident memory (``VmHWM``) of the scheduler and of each worker. Every timing
is the best of ``REPEAT`` (3), the 1- and 2-worker runs interleaved on two clusters open
at once, so a change in the machine's load hits both.

The split rows: one long synthetic 1 MHz record in an HDF5 file,
:func:`aeproc.campaign.split.detect_split` on 1 and 2 workers (each worker memory-maps the
file and reads its blocks), each catalog checked equal to serial ``detect`` bit for bit,
serial ``detect`` timed in this process for reference; once with the threshold detector,
once with STA/LTA (the default frozen recursive STA/LTA), for which the serial pre-pass
(:func:`aeproc.detection.stalta.onsets_and_states` over the whole record, what
``detect_split`` runs in the client before any block) is timed alone too. Two records:
**120 s in the default blocks of 10 s** (``[campaign] split_block_s``: what a user runs),
and **40 s in blocks of 2 s** (the per-block-overhead row: 20 tasks of ~50 ms of work
each); 40 s in blocks of 10 s and 12 s in blocks of 2 s with ``--quick``. Whole blocks
only (120 / 10, 40 / 2, 40 / 10 and 12 / 2), so that 2 workers get equal shares.

Each split is timed on two kinds of worker processes, both clusters of each kind open at
once: Dask's default workers (the nanny sets ``MALLOC_TRIM_THRESHOLD_=65536``, which also
fixes glibc's mmap threshold at 128 KiB, so every array above it is a fresh mapping the
kernel zeroes page by page), and workers given glibc's own steady-state thresholds at run
time (``mallopt``: mmap threshold 32 MiB, trim threshold 64 MiB, what a plain Python
process such as ``aeproc detect`` converges to), labelled "glibc malloc".

Usage::

    .venv/bin/python benchmarks/bench_campaign.py [--quick] [--split-only]
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

N_EXPERIMENTS = 8
SCENES = ("glass-1mm-30kPa", "glass-4mm-60kPa")
#: Timed runs per configuration (the best is reported: the machine is shared).
REPEAT = 3
#: Timed runs of the long-experiment campaign (each is minutes of CPU).
REPEAT_LONG = 1 if "--quick" in sys.argv[1:] else 2
#: Record length (s) of each experiment of the long and the short campaign.
LONG_S = 10.0 if "--quick" in sys.argv[1:] else 20.0
SHORT_S = 1.0
#: ``--split-only``: only the split row (for re-measuring it alone).
SPLIT_ONLY = "--split-only" in sys.argv[1:]
#: The split records: (record length s, nominal block s); the default block first.
SPLIT_ROWS = (((40.0, 10.0), (12.0, 2.0)) if "--quick" in sys.argv[1:]
              else ((120.0, 10.0), (40.0, 2.0)))


def _vmhwm_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _cpu_s() -> float:
    t = os.times()
    return t.user + t.system


def _noop(i: int) -> int:
    return i


def _glibc_malloc() -> bool:
    """Give this (worker) process glibc's own steady-state malloc thresholds: mmap above
    32 MiB, trim above 64 MiB (``mallopt``; False where there is no glibc)."""
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's malloc.h
    return bool(libc.mallopt(m_mmap_threshold, 32 << 20)
                and libc.mallopt(m_trim_threshold, 64 << 20))


def _experiments(root: Path, duration_s: float) -> Path:
    """Synthesize the scenes and write the 8 experiment files and the campaign file."""
    import tomllib

    import tomli_w

    from aeproc.synthesis.synth import synth

    for scene in SCENES:
        synth(scene, out_dir=root / "scenes" / scene, duration_s=duration_s)
    for i in range(N_EXPERIMENTS):
        scene = SCENES[i % 2]
        src = root / "scenes" / scene / "experiment.toml"
        doc = tomllib.loads(src.read_text(encoding="utf-8"))
        doc["experiment"].update(name=f"exp{i:02d}", normal_stress_Pa=30e3 + 10e3 * (i // 2))
        for ch in doc["channels"]:
            ch["file"] = str((src.parent / ch["file"]).resolve())
        (root / "exps").mkdir(parents=True, exist_ok=True)
        (root / "exps" / f"exp{i:02d}.toml").write_text(tomli_w.dumps(doc), encoding="utf-8")
    text = ('[campaign]\nname = "bench"\nexperiments = ["exps/*.toml"]\n'
            "experiment_reports = false\n[processing.stacks]\nn_boot = 50\nn_null = 50\n"
            "[processing.statistics]\ngof_boot = 0\n")
    (root / "campaign.toml").write_text(text, encoding="utf-8")
    warm = text.replace('"exps/*.toml"', '"exps/exp00.toml"').replace('"bench"', '"warm"')
    (root / "warm.toml").write_text(warm, encoding="utf-8")
    return root / "campaign.toml"


@contextlib.contextmanager
def _clusters(counts: tuple[int, ...]) -> Iterator[list[tuple[int, Any]]]:
    """One embedded LocalCluster per entry of ``counts`` (its workers), all open at once
    (runs interleave): ``[(workers, client), ...]``."""
    from distributed import Client, LocalCluster

    with contextlib.ExitStack() as stack:
        out = []
        for w in counts:
            cluster = stack.enter_context(LocalCluster(
                n_workers=w, threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.ERROR))
            out.append((w, stack.enter_context(Client(cluster))))
        yield out


def _warm(root: Path, client: Any, tag: str) -> None:
    """One experiment processed on every worker, outside the timing (numba, imports)."""
    from aeproc.campaign.config import Campaign
    from aeproc.campaign.engine import _specs
    from aeproc.campaign.tasks import run_task

    for k, a in enumerate(list(client.scheduler_info()["workers"])):
        spec = _specs(Campaign.load(root / "warm.toml"), root / f"warm-{tag}-{k}")[0]
        client.submit(run_task, spec, workers=[a], pure=False).result()


def _campaign_once(client: Any, campaign: Path, out: Path) -> tuple[float, float]:
    from aeproc.campaign.engine import run_campaign

    cpu0 = sum(client.run(_cpu_s).values())
    t0 = time.perf_counter()
    res = run_campaign(campaign, out, scheduler=client, progress=False)
    wall = time.perf_counter() - t0
    assert len(res.ran) == N_EXPERIMENTS, res.text()
    return wall, sum(client.run(_cpu_s).values()) - cpu0


def _overheads(client: Any, campaign: Path, out: Path) -> dict[str, float]:
    from aeproc.campaign.engine import run_campaign

    t0 = time.perf_counter()
    again = run_campaign(campaign, out, scheduler=client, progress=False)
    skip = time.perf_counter() - t0
    assert len(again.skipped) == N_EXPERIMENTS
    n = 200
    t0 = time.perf_counter()
    client.gather(client.map(_noop, range(n), pure=False))
    noop = (time.perf_counter() - t0) / n
    return {"skip": skip, "noop": noop, "worker_mb": max(client.run(_vmhwm_mb).values()),
            "scheduler_mb": client.run_on_scheduler(_vmhwm_mb)}


def _run_campaigns(root: Path, campaign: Path, clients: dict[int, Any], *, repeat: int
                   ) -> dict[int, dict[str, float]]:
    """Best of ``repeat`` campaign runs per worker count, the counts interleaved."""
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    for w, c in clients.items():
        _warm(root, c, str(w))
    best: dict[int, dict[str, float]] = {w: {"wall": float("inf")} for w in clients}
    for rep in range(repeat):
        for w, c in clients.items():
            wall, cpu = _campaign_once(c, campaign, root / f"out-{w}-{rep}")
            if wall < best[w]["wall"]:
                best[w] = {"wall": wall, "cpu": cpu}
    for w, c in clients.items():
        best[w].update(_overheads(c, campaign, root / f"out-{w}-0"))
    return best


def _long_record(path: Path, duration_s: float, seed: int = 0) -> Path:
    """A 1 MHz float32 record: noise σ = 1 mV and 300 decaying bursts per second (HDF5)."""
    import numpy as np
    from obspy import Stream, Trace, UTCDateTime

    from aeproc.io import write

    fs, rng = 1e6, np.random.default_rng(seed)
    n = int(duration_s * fs)
    x = rng.normal(0.0, 1e-3, n).astype(np.float32)
    k = np.arange(4000)
    for t0 in np.sort(rng.integers(0, n - 4000, rng.poisson(300 * duration_s))).tolist():
        amp, f, tau = 10 ** rng.uniform(-2, -0.5), rng.uniform(1e5, 3e5), rng.uniform(1e-4, 5e-4)
        x[t0:t0 + 4000] += (amp * np.sin(2 * np.pi * f * k / fs) * np.exp(-k / (tau * fs))
                            ).astype(np.float32)
    tr = Trace(x, header={"sampling_rate": fs, "starttime": UTCDateTime(2024, 1, 1)})
    return write(Stream([tr]), path)


def _prepass_s(path: Path, settings: Any, block_s: float) -> float:
    """The STA/LTA pre-pass ``detect_split`` runs in the client, timed alone (best of
    ``REPEAT``): the whole record read and run through the compiled kernel, with the states
    at the block starts."""
    from aeproc.campaign.split import stalta_state_samples
    from aeproc.detection.stalta import kernel_spec, onsets_and_states
    from aeproc.io import read

    best = float("inf")
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        tr = read(path)[0]
        fs, n = tr.stats.sampling_rate, len(tr.data)
        at = stalta_state_samples(n, settings, fs=fs, block_samples=round(block_s * fs))
        onsets_and_states(tr.data, kernel_spec(settings, fs=fs), at)
        best = min(best, time.perf_counter() - t0)
    return best


def _run_split(root: Path, duration_s: float, block_s: float, clients: dict[str, Any],
               settings: Any = None) -> dict[str, Any]:
    """One long record through ``detect_split`` (best of ``REPEAT``, the clusters
    interleaved), checked equal to serial ``detect``; serial ``detect`` timed in this
    process. ``clients``: label -> client, the label ``"<workers> <kind>"``."""
    import pandas as pd

    from aeproc.campaign.split import detect_split
    from aeproc.detection.detector import detect
    from aeproc.io import read

    path = root / f"long-{duration_s:g}.h5"
    if not path.exists():
        _long_record(path, duration_s)
    warm = root / "warm.h5"
    if not warm.exists():
        _long_record(warm, 0.3, seed=1)
    for c in clients.values():  # compile the kernels on every worker, outside the timing,
        detect_split(warm, settings, scheduler=c, block_s=0.05)
        detect_split(path, settings, scheduler=c, block_s=duration_s / 4)  # and open it
    serial_s, serial_cpu, serial = float("inf"), float("inf"), None
    for _ in range(REPEAT):
        t0, c0 = time.perf_counter(), time.thread_time()
        serial = detect(read(path), settings)
        serial_s = min(serial_s, time.perf_counter() - t0)
        serial_cpu = min(serial_cpu, time.thread_time() - c0)
    best = {k: float("inf") for k in clients}
    share, task_cpu = {}, {}
    for _ in range(REPEAT):
        for k, c in clients.items():
            w = len(c.scheduler_info()["workers"])
            cpu0 = sum(c.run(_cpu_s).values())
            t0 = time.perf_counter()
            cat = detect_split(path, settings, scheduler=c, block_s=block_s)
            wall = time.perf_counter() - t0
            cpu = sum(c.run(_cpu_s).values()) - cpu0
            if wall < best[k]:
                best[k], share[k], task_cpu[k] = wall, cpu / (wall * w), cpu
            pd.testing.assert_frame_equal(cat, serial, check_exact=True)
    n_blocks = len(range(0, int(duration_s * 1e6), int(block_s * 1e6)))
    out = {"serial": serial_s, "serial_cpu": serial_cpu, "walls": best, "share": share,
           "cpu": task_cpu,
           "hits": len(serial), "blocks": n_blocks, "mb": duration_s * 1e6 * 4 / 1e6,
           "duration_s": duration_s, "block_s": block_s,
           "method": "threshold" if settings is None else settings.method}
    if settings is not None and settings.method != "threshold":
        out["prepass"] = _prepass_s(path, settings, block_s)
    return out


def _split_text(sp: dict[str, Any]) -> str:
    walls = sp["walls"]
    rows = ["| run | wall (s) | MB/s of float32 samples | worker CPU per block (ms) | "
            "worker CPU / (wall × workers) |", "|---|---|---|---|---|",
            f"| serial `detect` (this process) | {sp['serial']:.2f} | "
            f"{sp['mb'] / sp['serial']:.1f} | {1e3 * sp['serial_cpu'] / sp['blocks']:.0f} "
            "(its CPU / blocks) | |"]
    for k, wall in walls.items():
        rows.append(f"| `detect_split`, {k} | {wall:.2f} | {sp['mb'] / wall:.1f} | "
                    f"{1e3 * sp['cpu'][k] / sp['blocks']:.0f} | {sp['share'][k]:.2f} |")
    pre = ""
    if "prepass" in sp:
        rows.append(f"| STA/LTA pre-pass alone (this process: read + kernel) | "
                    f"{sp['prepass']:.2f} | {sp['mb'] / sp['prepass']:.0f} | | |")
        pre = (f" The serial pre-pass is {sp['prepass'] / sp['serial']:.1%} of serial "
               "`detect`.")
    kinds = sorted({k.split(" ", 1)[1] for k in walls})
    ratios = "; ".join(
        f"{kind}: **{walls['1 ' + kind] / walls['2 ' + kind]:.2f}×** "
        f"(2 workers vs serial `detect`: {sp['serial'] / walls['2 ' + kind]:.2f}×)"
        for kind in kinds if f"1 {kind}" in walls and f"2 {kind}" in walls)
    return "\n\n".join([
        f"### split, {sp['method']}: {sp['duration_s']:g} s record, blocks of "
        f"{sp['block_s']:g} s",
        f"{sp['duration_s']:g} s of one 1 MHz float32 channel ({sp['mb']:.0f} MB in an HDF5 "
        f"file, memory-mapped by each worker), {sp['hits']} hits, nominal blocks of "
        f"{sp['block_s']:g} s ({sp['blocks']} tasks), method {sp['method']!r}, otherwise "
        f"default detection settings; best of {REPEAT}. Speed-up 1 → 2 workers, {ratios} "
        "(goal ≥ 1.8×); each split catalog was checked equal to the serial one "
        f"(`assert_frame_equal(check_exact=True)`).{pre}",
        "\n".join(rows)])


def _campaign_text(runs: dict[int, dict[str, float]], duration_s: float, synth_s: float,
                   repeat: int, what: str) -> str:
    one, two = runs[1], runs[2]
    rows = ["| workers | campaign wall (s) | per experiment (s) | worker CPU / (wall × workers) "
            "| no-op task (ms) | re-run, all done (s) | peak worker RSS (MB) | "
            "peak scheduler RSS (MB) |", "|---|---|---|---|---|---|---|---|"]
    for w, r in runs.items():
        rows.append(f"| {w} | {r['wall']:.1f} | {r['wall'] / N_EXPERIMENTS:.2f} | "
                    f"{r['cpu'] / (r['wall'] * w):.2f} | "
                    f"{1e3 * r['noop']:.2f} | {r['skip']:.2f} | {r['worker_mb']:.0f} | "
                    f"{r['scheduler_mb']:.0f} |")
    return "\n\n".join([
        f"### campaign, {what}",
        f"{N_EXPERIMENTS} experiments of {duration_s:g} s synthetic 1 MHz record each (scenes "
        f"{', '.join(SCENES)}; synthesis {synth_s:.0f} s, not timed). Speed-up 1 → 2 workers: "
        f"**{one['wall'] / two['wall']:.2f}×** (goal ≥ 1.8×; best of {repeat} run(s) each, "
        "the 1- and 2-worker runs interleaved, both clusters open in this process).",
        "\n".join(rows)])


def main(quick: bool = False) -> str:
    """Run the campaign benchmark and return the markdown section."""
    from aeproc.settings import Detection

    load0 = os.getloadavg()
    root = Path(tempfile.mkdtemp(prefix="aeproc-bench-campaign-"))
    sections, loads = [], [f"{load0[0]:.1f}"]
    try:
        with _clusters((1, 2, 1, 2)) as made:
            kinds = ("Dask workers", "glibc malloc")
            clients = {f"{w} {kinds[i // 2]}": c for i, (w, c) in enumerate(made)}
            for i, (_, c) in enumerate(made):
                if i >= 2:
                    assert all(c.run(_glibc_malloc).values())
            splits = []
            for dur, block in SPLIT_ROWS:
                for settings in (None, Detection().with_options(method="recursive_stalta")):
                    splits.append(_run_split(root, dur, block, clients, settings))
                    loads.append(f"{os.getloadavg()[0]:.1f}")
                    print(_split_text(splits[-1]), f"(load {loads[-1]})", file=sys.stderr,
                          flush=True)
            if SPLIT_ONLY:
                text = "\n\n".join([*map(_split_text, splits),
                                     f"load average (1 min): {' → '.join(loads)}"])
                print(text)
                return text
            clients = {1: made[0][1], 2: made[1][1]}
            for what, dur, rep in (("long experiments", LONG_S, REPEAT_LONG),
                                   ("short experiments (per-task overhead)", SHORT_S, REPEAT)):
                t0 = time.perf_counter()
                campaign = _experiments(root / f"c{dur:g}", dur)
                synth_s = time.perf_counter() - t0
                runs = _run_campaigns(root / f"c{dur:g}", campaign, clients, repeat=rep)
                loads.append(f"{os.getloadavg()[0]:.1f}")
                sections.append(_campaign_text(runs, dur, synth_s, rep, what))
                print(sections[-1], f"(load {loads[-1]})", file=sys.stderr, flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    text = "\n\n".join([
        "## campaign",
        f"{os.cpu_count()} cores; load average (1 min) before, between the parts and after: "
        f"{' → '.join(loads)}.",
        *sections,
        "Worker CPU / (wall × workers) is the share of the wall time the workers computed: "
        "near 1 when each worker had a core to itself, lower when other processes took "
        "the cores (then the speed-up says little about the engine).",
        "The no-op task time is the scheduler's round trip per task through "
        "`client.map`/`gather`; the re-run with every experiment done reads each manifest, "
        "hashes each experiment file (recordings by size and time only) and rewrites the "
        "summary and the campaign report. The embedded LocalCluster's scheduler runs in the "
        "client process, so its peak includes this script's synthesis of the scenes. The "
        "machine is shared with other work: "
        "absolute times are noisy, the ratio less so.",
        *map(_split_text, splits),
    ])
    print(text)
    return text


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
