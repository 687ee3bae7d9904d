"""Peak memory and throughput of ``aeproc detect`` and ``aeproc report`` on long records.

The commands users run, ``aeproc detect rec.h5 -o catalog.h5`` and ``aeproc report
exp.toml -o report.html``, in a fresh process per run (start-up, imports, reading,
detection, features, the catalog write; for the report also spectra, jumps, stacks,
coincidence, statistics, figures and the HTML), on records of a 1 MHz float32 AE channel
(white noise σ = 0.1 mV plus ~300 decaying 150 kHz bursts per second, 0.5–20 mV) with a
force channel at 1.62 kHz (a 7 s sawtooth: a stress jump every 7 s) and an LF channel at
40 kHz (noise plus one 5 kHz burst at each jump), in aeproc's HDF5 layout (uncompressed,
contiguous), with an experiment TOML naming the three channels. The records are generated
one second at a time straight into the file, so the generator stays bounded too.

The report runs with ``--n-boot 100 --n-null 100 --gof-boot 0`` (the bootstrap and null
realisations cost time, not memory that grows with the record: their arrays are
realisations × bins), ``--seed 0``; ``--xmin-candidates N`` adds that option (the power-law
fit's x_min scan on N candidates instead of every energy: the exact scan's time grows with
hits², see ``docs/performance.md``). ``--aeproc-path DIR`` runs the commands with another
checkout's ``aeproc`` (e.g. ``git archive`` of an earlier commit) for before/after rows in
one series. ``--workdir DIR`` writes the records there (default: the system temporary
folder; the 60-minute record is ~15 GB), each deleted after its rows.

Columns: minutes of record; path (``lazy`` = the default memory-mapped read; ``eager``
= the previous whole-record read, ``read_stream(lazy=False)``); peak RSS of the command's
process (``VmHWM`` read by the process itself at exit: it starts afresh at exec, unlike
``ru_maxrss``, see ``_common.peak_rss_mb``); wall time; throughput in MS/s of AE samples
(10⁶ samples of the 1 MHz channel per second of wall time); hits found; the 1-minute load
average when the run started (``os.getloadavg``: wall times of one series compare only at
similar load; peak RSS does not depend on it). The eager path
needs ~5 bytes of RAM per AE sample and more, so it is measured at the shortest length
only and its growth with length is stated, not run. The file is in the page cache (it was
just written); each command runs once (a minute-long run is long against the noise of
start-up).

Usage::

    .venv/bin/python benchmarks/bench_streaming.py [--quick] [--minutes 5,20,60] [--bursts-per-s N]
        [--commands detect,report] [--aeproc-path DIR] [--no-eager] [--workdir DIR]
        [--xmin-candidates N]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

FS_HF, FS_LF, FS_FORCE = 1_000_000.0, 40_000.0, 1620.0
BURSTS_PER_S = 300
SIGMA_V = 1e-4
#: Force sawtooth period (s): one stress jump per period; the LF burst at each jump.
JUMP_PERIOD_S = 7.0
#: The experiment's calibration and geometry (0.5 V drop -> 100 N -> 4.4 kPa).
CAL_N_PER_V, AREA_M2, RATE_M_PER_S = 200.0, 0.0225, 1e-5
#: Report options: realisations that cost time, not memory growing with the record.
REPORT_OPTIONS = ("--seed", "0", "--n-boot", "100", "--n-null", "100", "--gof-boot", "0")

#: Runs an ``aeproc`` command (aeproc.cli.main, what the console script calls) and writes the
#: process's own peak RSS (VmHWM, kB) to the file named by $AEPROC_BENCH_RSS at exit.
_RUNNER = """
import os, sys
eager = os.environ.get("AEPROC_BENCH_EAGER") == "1"
if eager:
    import aeproc.io.hdf5 as h
    h.read_stream.__kwdefaults__["lazy"] = False
from aeproc.cli import main
rc = main(sys.argv[1:])
with open("/proc/self/status") as fh:
    hwm = next(line.split()[1] for line in fh if line.startswith("VmHWM:"))
with open(os.environ["AEPROC_BENCH_RSS"], "w") as fh:
    fh.write(hwm)
sys.exit(rc)
"""


#: ``aeproc report`` without the statistics step, through the API (``process(steps=...)`` and
#: ``report``), in a fresh process; prints the command's summary line, writes VmHWM as above.
#: The power-law fit's exhaustive x_min scan (``aeproc.analysis.stats``) costs O(hits²) time,
#: hours at 300 hits/s over 20 minutes, so the long rows leave it out.
_REPORT_NOSTATS_RUNNER = """
import os, sys
from aeproc.pipeline import process
from aeproc.reporting.report import report
res = process(sys.argv[1], steps=("detect", "spectra", "jumps", "stacks"), rng=0, n_boot=100,
              n_null=100)
report(res, sys.argv[2])
rows = getattr(res.catalogs, "rows", None)
n = {r: rows(r) if rows else len(res.catalogs[r]) for r in res.catalogs}
print(f"{res.name}: {len(res.jumps) if res.jumps is not None else 0} jumps, "
      f"{n.get('lf', 0)} LF hits, {n.get('hf', 0)} HF hits -> {sys.argv[2]}")
with open("/proc/self/status") as fh:
    hwm = next(line.split()[1] for line in fh if line.startswith("VmHWM:"))
with open(os.environ["AEPROC_BENCH_RSS"], "w") as fh:
    fh.write(hwm)
"""

#: Commands the benchmark runs.
COMMANDS = ("detect", "report", "report-nostats")


def _burst_block(rng: np.random.Generator, n: int, rate: float = BURSTS_PER_S) -> np.ndarray:
    """One block of the AE channel: noise plus bursts that lie wholly inside it."""
    x = rng.standard_normal(n, dtype=np.float32)
    x *= np.float32(SIGMA_V)
    k = np.arange(400)
    shape = (np.sin(2 * np.pi * 150e3 / FS_HF * k) * np.exp(-k / 50.0)).astype(np.float32)
    n_b = rng.poisson(rate * n / FS_HF)
    starts = np.sort(rng.integers(0, n - len(k), n_b))
    amps = np.exp(rng.uniform(np.log(5e-4), np.log(2e-2), n_b)).astype(np.float32)
    for s, a in zip(starts.tolist(), amps.tolist(), strict=True):
        x[s:s + len(k)] += a * shape
    return x


def _lf_block(s: int, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One second of the LF channel: noise and a decaying 5 kHz burst at each jump."""
    x = np.float32(1e-3) * rng.standard_normal(t.size, dtype=np.float32)
    for j in np.arange(np.ceil(s / JUMP_PERIOD_S), (s + 1) / JUMP_PERIOD_S) * JUMP_PERIOD_S:
        if j <= 0:
            continue
        dt = t - j
        on = dt >= 0
        x[on] += (0.05 * np.sin(2 * np.pi * 5e3 * dt[on]) * np.exp(-dt[on] / 2e-3)).astype(
            np.float32)
    return x


def write_record(path: Path, minutes: float, *, seed: int = 0,
                 rate: float = BURSTS_PER_S) -> Path:
    """Write the three-channel record of ``minutes`` to ``path``, one second at a time.

    ``rate``: mean bursts per second on the AE channel (whose samples do not depend on the
    other channels: it is drawn first).
    """
    import h5py
    from obspy import UTCDateTime
    from obspy.core.trace import Stats

    from aeproc.io._common import aeproc_meta
    from aeproc.io.hdf5 import create_waveform_group, write_trace_attrs

    rng = np.random.default_rng(seed)
    seconds = round(minutes * 60)
    chans = [("HF", FS_HF, "hf"), ("LF", FS_LF, "lf"), ("FRC", FS_FORCE, "force")]
    with h5py.File(path, "w") as h5:
        grp = create_waveform_group(h5, len(chans))
        for i, (cha, fs, role) in enumerate(chans):
            per_s = round(fs)
            ds = grp.create_dataset(f"{i:05d}", shape=(per_s * seconds,), dtype=np.float32)
            for s in range(seconds):
                t = s + np.arange(per_s) / fs
                if role == "hf":
                    block = _burst_block(rng, per_s, rate)
                elif role == "lf":
                    block = _lf_block(s, t, rng)
                else:
                    block = (np.float32(1e-3) * rng.standard_normal(per_s, dtype=np.float32)
                             + np.float32(0.5) * (t % JUMP_PERIOD_S / JUMP_PERIOD_S).astype(
                                 np.float32))
                ds[s * per_s:(s + 1) * per_s] = block
            st = Stats({"network": "XB", "station": "SHR", "channel": cha,
                        "sampling_rate": fs, "npts": per_s * seconds,
                        "starttime": UTCDateTime(2026, 1, 1)})
            st.aeproc = aeproc_meta(role=role, source=str(path))
            write_trace_attrs(ds, st)
    return path


def write_experiment(record: Path) -> Path:
    """The experiment TOML of ``record`` (its three channels by SEED id, the force calibrated)."""
    import tomli_w

    chans = [{"file": record.name, "trace": "XB.SHR..FRC", "role": "force",
              "calibration_N_per_V": CAL_N_PER_V},
             {"file": record.name, "trace": "XB.SHR..LF", "role": "lf"},
             {"file": record.name, "trace": "XB.SHR..HF", "role": "hf"}]
    doc = {"experiment": {"name": record.stem, "normal_stress_Pa": 45e3,
                          "displacement_rate_m_per_s": RATE_M_PER_S, "shear_area_m2": AREA_M2},
           "channels": chans}
    toml = record.with_suffix(".toml")
    toml.write_text(tomli_w.dumps(doc), encoding="utf-8")
    return toml


def _run(args: list[str], *, rss_file: Path, eager: bool = False,
         aeproc_path: str | None = None,
         runner: str = _RUNNER) -> tuple[subprocess.CompletedProcess, float, float]:
    """``aeproc ARGS`` (or ``runner`` with ARGS) in a fresh process: (process, wall s, peak
    RSS MB)."""
    env = {**os.environ, "AEPROC_BENCH_RSS": str(rss_file),
           "AEPROC_BENCH_EAGER": "1" if eager else "0"}
    if aeproc_path:
        env["PYTHONPATH"] = os.pathsep.join([aeproc_path, env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep)
    t0 = time.perf_counter()
    # -P: no working directory at the head of sys.path (a run from a checkout would import
    # that checkout's aeproc before the PYTHONPATH of ``aeproc_path``)
    proc = subprocess.run([sys.executable, "-P", "-c", runner, *args], env=env,
                          capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"aeproc {args[0]} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    rss = int(rss_file.read_text()) / 1024.0
    rss_file.unlink()
    return proc, wall, rss


def run_detect(record: Path, *, eager: bool,
               aeproc_path: str | None = None) -> dict[str, float]:
    """Run ``aeproc detect`` on ``record`` in a fresh process; peak RSS, time, hits."""
    out = record.with_name(record.stem + ("-eager" if eager else "-lazy") + ".cat.h5")
    proc, wall, rss = _run(["detect", str(record), "-o", str(out)],
                           rss_file=record.with_name("rss.txt"), eager=eager,
                           aeproc_path=aeproc_path)
    hits = int(proc.stdout.split()[0])
    out.unlink()
    return {"rss_MB": rss, "wall_s": wall, "hits": hits}


def run_report(toml: Path, *, aeproc_path: str | None = None, stats: bool = True,
               options: tuple[str, ...] = REPORT_OPTIONS) -> dict[str, float]:
    """Run ``aeproc report`` on ``toml`` in a fresh process; peak RSS, time, HF hits, jumps.

    ``stats=False``: the same through the API without the statistics step
    (:data:`_REPORT_NOSTATS_RUNNER`)."""
    import re

    out = toml.with_name(toml.stem + ".report.html")
    args = (["report", str(toml), "-o", str(out), *options] if stats
            else [str(toml), str(out)])
    proc, wall, rss = _run(args, rss_file=toml.with_name("rss.txt"), aeproc_path=aeproc_path,
                           runner=_RUNNER if stats else _REPORT_NOSTATS_RUNNER)
    line = proc.stdout.splitlines()[0]  # "<name>: J jumps, L LF hits, H HF hits -> <out>"
    hf = re.search(r"(\d+) HF hits", line)
    jumps = re.search(r"(\d+) jumps", line)
    lf = re.search(r"(\d+) LF hits", line)
    out.unlink()
    return {"rss_MB": rss, "wall_s": wall, "hits": int(hf.group(1)) if hf else -1,
            "lf_hits": int(lf.group(1)) if lf else -1,
            "jumps": int(jumps.group(1)) if jumps else -1}


def _summary(cmd: str, rss: list[float], tp: list[float], hits: list[int]) -> str:
    """Spread of peak RSS and throughput across lengths, and the RSS slope per further hit."""
    spread = (max(rss) / min(rss) - 1) * 100 if rss else float("nan")
    # the memory each further hit costs: the slope between the shortest and longest record
    per_hit_kB = ((rss[-1] - rss[0]) * 1024 / (hits[-1] - hits[0])
                  if len(rss) > 1 and hits[-1] != hits[0] else float("nan"))
    tp_spread = (max(tp) / min(tp) - 1) * 100 if tp else float("nan")
    return (f"`aeproc {cmd}`, lazy path: peak RSS spread across lengths {spread:.1f} % (goal"
            f" ≤ 10 %, ≤ 600 MB); throughput spread {tp_spread:.1f} %; peak RSS per further"
            f" hit {per_hit_kB:+.4f} kB (slope from the shortest to the longest record).")


def main(quick: bool = False, minutes: list[float] | None = None,
         rate: float = BURSTS_PER_S, eager: bool = True,
         commands: tuple[str, ...] = ("detect", "report"),
         aeproc_path: str | None = None, workdir: str | None = None,
         xmin_candidates: int | None = None) -> str:
    """Run the benchmark; return (and print) the markdown table.

    ``minutes``: record lengths (default 5, 20, 60; ``quick``: 1, 2); ``rate``: bursts/s;
    ``eager``: also run the eager path of ``detect`` at the first length; ``commands``:
    which of :data:`COMMANDS` to run; ``aeproc_path``: run them with the ``aeproc``
    package of that folder (PYTHONPATH) instead of this checkout's; ``workdir``: the folder
    the records are written to (default the system temporary folder); ``xmin_candidates``:
    passed to ``aeproc report`` as ``--xmin-candidates`` (None: the exact scan).
    """
    lengths = minutes or ([1.0, 2.0] if quick else [5.0, 20.0, 60.0])
    if workdir is not None:
        Path(workdir).mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="aeproc-bench-stream-", dir=workdir))
    options = REPORT_OPTIONS + (("--xmin-candidates", str(xmin_candidates))
                                if xmin_candidates is not None else ())
    rows: list[str] = []
    lazy: dict[str, tuple[list[float], list[float], list[int]]] = {
        c: ([], [], []) for c in commands}
    code = f" ({aeproc_path})" if aeproc_path else ""
    try:
        for i, m in enumerate(lengths):
            need = m * 60 * (FS_HF + FS_LF + FS_FORCE) * 4 * 1.1
            if shutil.disk_usage(tmp).free < need:
                rows.append(f"| — | {m:g} | — | not run: {need / 1e9:.1f} GB of disk needed |"
                            " | | | |")
                continue
            rec = write_record(tmp / f"rec-{m:g}min.h5", m, rate=rate)
            toml = write_experiment(rec)
            for cmd in commands:
                paths = [False, True] if cmd == "detect" and i == 0 and eager else [False]
                for eager_path in paths:
                    load = os.getloadavg()[0]
                    r = (run_detect(rec, eager=eager_path, aeproc_path=aeproc_path)
                         if cmd == "detect" else
                         run_report(toml, aeproc_path=aeproc_path, stats=cmd == "report",
                                    options=options))
                    tp = m * 60 * FS_HF / 1e6 / r["wall_s"]
                    if not eager_path:
                        for lst, v in zip(lazy[cmd], (r["rss_MB"], tp, r["hits"]), strict=True):
                            lst.append(v)
                    extra = (f" ({r['lf_hits']} LF, {r['jumps']} jumps)"
                             if cmd.startswith("report") else "")
                    rows.append(f"| {cmd}{code} | {m:g} | {'eager' if eager_path else 'lazy'} | "
                                f"{r['rss_MB']:.0f} | {r['wall_s']:.1f} | {tp:.2f} | "
                                f"{r['hits']}{extra} | {load:.1f} |")
                    print(rows[-1], flush=True)  # each row as it is measured (long runs)
            rec.unlink()
            toml.unlink()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    text = "\n".join([
        "## streaming: `aeproc detect` and `aeproc report` on long records"
        " (`benchmarks/bench_streaming.py`)",
        "",
        f"1 MHz float32 AE channel (~{rate:g} bursts/s) + LF 40 kHz + force 1.62 kHz in aeproc"
        " HDF5 (uncompressed); `aeproc detect rec.h5 -o cat.h5` and `aeproc report exp.toml -o"
        f" report.html {' '.join(options)}` in a fresh process per run, start-up and"
        " reading included; peak RSS = the process's VmHWM. `eager` = the previous"
        " whole-record read (`read_stream(lazy=False)`), run at the first length only (it"
        " needs the record in memory: ~4 bytes per AE sample and more). Hits: HF hits (the"
        " report's LF hits and jumps in brackets).",
        "",
        "| command | minutes | path | peak RSS (MB) | wall (s) | MS/s (AE) | hits | load |",
        "|---|---:|---|---:|---:|---:|---:|---:|",
        *rows,
        "",
        *[_summary(c, *lazy[c]) for c in commands],
        "",
        "Recommendation: keep long records in uncompressed HDF5 (or 1-D `.npy`): they are"
        " mapped, not read; convert MiniSEED/TDMS once with `aeproc.io.write(..., 'rec.h5')`.",
    ])
    print(text)
    return text


def _cli(argv: list[str] | None = None) -> None:
    """Command line: ``--quick``, ``--minutes 5,20``, ``--bursts-per-s 10``, ``--commands``,
    ``--aeproc-path``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", default=None, help="comma-separated lengths, e.g. 5,20")
    ap.add_argument("--bursts-per-s", type=float, default=BURSTS_PER_S,
                    help=f"mean bursts per second on the AE channel (default {BURSTS_PER_S})")
    ap.add_argument("--quick", action="store_true", help="1 and 2 minutes only")
    ap.add_argument("--no-eager", action="store_true", help="the lazy path only")
    ap.add_argument("--commands", default="detect,report",
                    help="comma-separated commands to run: detect, report, report-nostats "
                    "(the report without the statistics step, through the API); default "
                    "detect,report")
    ap.add_argument("--aeproc-path", default=None, metavar="DIR",
                    help="run the commands with the aeproc package in DIR (before/after rows)")
    ap.add_argument("--workdir", default=None, metavar="DIR",
                    help="write the records under DIR (default: the system temporary folder)")
    ap.add_argument("--xmin-candidates", type=int, default=None, metavar="N",
                    help="pass --xmin-candidates N to aeproc report (default: the exact scan)")
    args = ap.parse_args(argv)
    lengths = [float(v) for v in args.minutes.split(",")] if args.minutes else None
    commands = tuple(c.strip() for c in args.commands.split(",") if c.strip())
    for c in commands:
        if c not in COMMANDS:
            ap.error(f"--commands: unknown command {c!r}; allowed: {', '.join(COMMANDS)}")
    main(quick=args.quick, minutes=lengths, rate=args.bursts_per_s, eager=not args.no_eager,
         commands=commands, aeproc_path=args.aeproc_path, workdir=args.workdir,
         xmin_candidates=args.xmin_candidates)


if __name__ == "__main__":
    _cli()
