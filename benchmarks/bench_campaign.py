"""Campaigns on dask.distributed: scaling from 1 to 2 workers, per-task overhead, memory.

A campaign of 8 synthetic experiments: two short scenes synthesized with
:func:`aeproc.synthesis.synth.synth` (presets ``glass-1mm-30kPa`` and ``glass-4mm-60kPa``),
each listed by four experiment files (30–60 kPa) that read its ``waveforms.h5``; no
per-experiment HTML reports (the figures would dominate), small stacks (``n_boot = 50``,
``n_null = 50``) and no goodness-of-fit bootstrap. For 1 and 2 workers an embedded
``LocalCluster`` is started and warmed up (one experiment processed on every worker: the
numba kernels compiled, the modules imported), then the campaign is timed into a fresh
folder. The ratio of the two wall times is the speed-up (goal ≥ 1.8 on 2 cores).

Per-task overhead: the wall time of 200 no-op tasks through the same scheduler, per task;
and the time of a re-run where every experiment is done (the skip check), per experiment.
Memory: peak resident memory (``VmHWM``) of the scheduler and of each worker.

Usage::

    .venv/bin/python benchmarks/bench_campaign.py [--quick]
"""

from __future__ import annotations

import logging
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

N_EXPERIMENTS = 8
SCENES = ("glass-1mm-30kPa", "glass-4mm-60kPa")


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


def _run(root: Path, campaign: Path, workers: int) -> dict[str, float]:
    import cloudpickle
    from distributed import Client, LocalCluster

    from aeproc.campaign.config import Campaign
    from aeproc.campaign.engine import _specs, run_campaign
    from aeproc.campaign.tasks import run_task

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        addrs = list(client.scheduler_info()["workers"])
        for k, a in enumerate(addrs):  # warm-up on every worker, outside the timing
            spec = _specs(Campaign.load(root / "warm.toml"), root / f"warm-{workers}-{k}")[0]
            client.submit(run_task, spec, workers=[a], pure=False).result()
        out = root / f"out-{workers}"
        cpu0 = sum(client.run(_cpu_s).values())
        t0 = time.perf_counter()
        res = run_campaign(campaign, out, scheduler=client, progress=False)
        wall = time.perf_counter() - t0
        cpu = sum(client.run(_cpu_s).values()) - cpu0
        assert len(res.ran) == N_EXPERIMENTS, res.text()
        t0 = time.perf_counter()
        again = run_campaign(campaign, out, scheduler=client, progress=False)
        skip = time.perf_counter() - t0
        assert len(again.skipped) == N_EXPERIMENTS
        n = 200
        t0 = time.perf_counter()
        client.gather(client.map(_noop, range(n), pure=False))
        noop = (time.perf_counter() - t0) / n
        worker_mb = max(client.run(_vmhwm_mb).values())
        scheduler_mb = client.run_on_scheduler(_vmhwm_mb)
    return {"wall": wall, "cpu": cpu, "skip": skip, "noop": noop, "worker_mb": worker_mb,
            "scheduler_mb": scheduler_mb}


def main(quick: bool = False) -> str:
    """Run the campaign benchmark and return the markdown section."""
    duration_s = 0.5 if quick else 1.0
    root = Path(tempfile.mkdtemp(prefix="aeproc-bench-campaign-"))
    try:
        t0 = time.perf_counter()
        campaign = _experiments(root, duration_s)
        synth_s = time.perf_counter() - t0
        runs = {w: _run(root, campaign, w) for w in (1, 2)}
    finally:
        shutil.rmtree(root, ignore_errors=True)
    one, two = runs[1], runs[2]
    rows = ["| workers | campaign wall (s) | per experiment (s) | worker CPU / (wall × workers) "
            "| no-op task (ms) | re-run, all done (s) | peak worker RSS (MB) | "
            "peak scheduler RSS (MB) |", "|---|---|---|---|---|---|---|---|"]
    for w, r in runs.items():
        rows.append(f"| {w} | {r['wall']:.1f} | {r['wall'] / N_EXPERIMENTS:.2f} | "
                    f"{r['cpu'] / (r['wall'] * w):.2f} | "
                    f"{1e3 * r['noop']:.2f} | {r['skip']:.2f} | {r['worker_mb']:.0f} | "
                    f"{r['scheduler_mb']:.0f} |")
    text = "\n\n".join([
        "## campaign",
        f"{N_EXPERIMENTS} experiments of {duration_s:g} s synthetic record (scenes "
        f"{', '.join(SCENES)}; synthesis {synth_s:.0f} s, not timed below), "
        f"{os.cpu_count()} cores. Speed-up 1 → 2 workers: **{one['wall'] / two['wall']:.2f}×** "
        "(goal ≥ 1.8×; the ratio of two runs in this process).",
        "\n".join(rows),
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
    ])
    print(text)
    return text


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
