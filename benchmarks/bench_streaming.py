"""Peak memory and throughput of ``aeproc detect`` on long records (streaming end to end).

The command users run, ``aeproc detect rec.h5 -o catalog.h5``, in a fresh process per
run (start-up, imports, reading, detection, features and the catalog write included), on
records of a 1 MHz float32 AE channel (white noise σ = 0.1 mV plus ~300 decaying 150 kHz
bursts per second, 0.5–20 mV) with a force channel at 1.62 kHz and an LF channel at
40 kHz, in aeproc's HDF5 layout (uncompressed, contiguous). The records are generated one
second at a time straight into the file, so the generator stays bounded too.

Columns: minutes of record; path (``lazy`` = the default memory-mapped read; ``eager``
= the previous whole-record read, ``read_stream(lazy=False)``); peak RSS of the command's
process (``VmHWM`` read by the process itself at exit: it starts afresh at exec, unlike
``ru_maxrss``, see ``_common.peak_rss_mb``); wall time; throughput in MS/s of AE samples
(10⁶ samples of the 1 MHz channel per second of wall time); hits found. The eager path
needs ~5 bytes of RAM per AE sample and more, so it is measured at the shortest length
only and its growth with length is stated, not run. The file is in the page cache (it was
just written); each command runs once (a minute-long run is long against the noise of
start-up).

Usage::

    .venv/bin/python benchmarks/bench_streaming.py [--quick] [--minutes 5,20,60] [--bursts-per-s N]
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

#: Runs ``aeproc detect`` (aeproc.cli.main, what the console script calls) and writes the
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


def write_record(path: Path, minutes: float, *, seed: int = 0,
                 rate: float = BURSTS_PER_S) -> Path:
    """Write the three-channel record of ``minutes`` to ``path``, one second at a time.

    ``rate``: mean bursts per second on the AE channel.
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
                if role == "hf":
                    block = _burst_block(rng, per_s, rate)
                else:
                    t = s + np.arange(per_s) / fs
                    block = (np.float32(1e-3) * rng.standard_normal(per_s, dtype=np.float32)
                             + np.float32(0.5) * (t % 7.0 / 7.0).astype(np.float32))
                ds[s * per_s:(s + 1) * per_s] = block
            st = Stats({"network": "XB", "station": "SHR", "channel": cha,
                        "sampling_rate": fs, "npts": per_s * seconds,
                        "starttime": UTCDateTime(2026, 1, 1)})
            st.aeproc = aeproc_meta(role=role, source=str(path))
            write_trace_attrs(ds, st)
    return path


def run_detect(record: Path, *, eager: bool) -> dict[str, float]:
    """Run ``aeproc detect`` on ``record`` in a fresh process; peak RSS, time, hits."""
    out = record.with_name(record.stem + ("-eager" if eager else "-lazy") + ".cat.h5")
    rss_file = record.with_name("rss.txt")
    env = {**os.environ, "AEPROC_BENCH_RSS": str(rss_file),
           "AEPROC_BENCH_EAGER": "1" if eager else "0"}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _RUNNER, "detect", str(record), "-o", str(out)],
                          env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"aeproc detect failed ({proc.returncode}): {proc.stderr[-2000:]}")
    hits = int(proc.stdout.split()[0])
    rss = int(rss_file.read_text()) / 1024.0
    out.unlink()
    rss_file.unlink()
    return {"rss_MB": rss, "wall_s": wall, "hits": hits}


def main(quick: bool = False, minutes: list[float] | None = None,
         rate: float = BURSTS_PER_S, eager: bool = True) -> str:
    """Run the benchmark; return (and print) the markdown table.

    ``minutes``: record lengths (default 5, 20, 60; ``quick``: 1, 2); ``rate``: bursts/s;
    ``eager``: also run the eager path at the first length.
    """
    lengths = minutes or ([1.0, 2.0] if quick else [5.0, 20.0, 60.0])
    tmp = Path(tempfile.mkdtemp(prefix="aeproc-bench-stream-"))
    rows, lazy_rss, lazy_tp, lazy_hits = [], [], [], []
    try:
        for i, m in enumerate(lengths):
            need = m * 60 * (FS_HF + FS_LF + FS_FORCE) * 4 * 1.1
            if shutil.disk_usage(tmp).free < need:
                rows.append(f"| {m:g} | — | not run: {need / 1e9:.1f} GB of disk needed |"
                            " | | |")
                continue
            rec = write_record(tmp / f"rec-{m:g}min.h5", m, rate=rate)
            paths = [False, True] if i == 0 and eager else [False]
            for eager_path in paths:
                r = run_detect(rec, eager=eager_path)
                tp = m * 60 * FS_HF / 1e6 / r["wall_s"]
                if not eager_path:
                    lazy_rss.append(r["rss_MB"])
                    lazy_tp.append(tp)
                    lazy_hits.append(r["hits"])
                rows.append(f"| {m:g} | {'eager' if eager_path else 'lazy'} | {r['rss_MB']:.0f} | "
                            f"{r['wall_s']:.1f} | {tp:.2f} | {r['hits']} |")
                print(rows[-1], flush=True)  # each row as it is measured (long runs)
            rec.unlink()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    spread = (max(lazy_rss) / min(lazy_rss) - 1) * 100 if lazy_rss else float("nan")
    # the memory each further hit costs: the slope between the shortest and longest record
    per_hit_kB = ((lazy_rss[-1] - lazy_rss[0]) * 1024 / (lazy_hits[-1] - lazy_hits[0])
                  if len(lazy_rss) > 1 and lazy_hits[-1] != lazy_hits[0] else float("nan"))
    tp_spread = (max(lazy_tp) / min(lazy_tp) - 1) * 100 if lazy_tp else float("nan")
    text = "\n".join([
        "## streaming: `aeproc detect` on long records (`benchmarks/bench_streaming.py`)",
        "",
        f"1 MHz float32 AE channel (~{rate:g} bursts/s) + LF 40 kHz + force 1.62 kHz in aeproc"
        " HDF5 (uncompressed); `aeproc detect rec.h5 -o cat.h5` in a fresh process per run,"
        " start-up and reading included; peak RSS = the process's VmHWM. `eager` = the"
        " previous whole-record read (`read_stream(lazy=False)`), run at the first length only"
        " (it needs the record in memory: ~4 bytes per AE sample and more). The catalog is"
        " measured and written a superblock (2^24 samples) at a time (`detect_to_file`,"
        " atomic): windows, onsets, tails, features and rows of one superblock in memory,"
        " one byte per hit (the returned `trace_id` codes) kept to the end.",
        "",
        "| minutes | path | peak RSS (MB) | wall (s) | MS/s (AE) | hits |",
        "|---:|---|---:|---:|---:|---:|",
        *rows,
        "",
        f"Lazy path: peak RSS spread across lengths {spread:.1f} % (goal ≤ 10 %, ≤ 600 MB);"
        f" throughput spread {tp_spread:.1f} %; peak RSS per further hit"
        f" {per_hit_kB:+.4f} kB (slope from the shortest to the longest record).",
        "",
        "Recommendation: keep long records in uncompressed HDF5 (or 1-D `.npy`): they are"
        " mapped, not read; convert MiniSEED/TDMS once with `aeproc.io.write(..., 'rec.h5')`.",
    ])
    print(text)
    return text


def _cli(argv: list[str] | None = None) -> None:
    """Command line: ``--quick``, ``--minutes 5,20``, ``--bursts-per-s 10``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", default=None, help="comma-separated lengths, e.g. 5,20")
    ap.add_argument("--bursts-per-s", type=float, default=BURSTS_PER_S,
                    help=f"mean bursts per second on the AE channel (default {BURSTS_PER_S})")
    ap.add_argument("--quick", action="store_true", help="1 and 2 minutes only")
    ap.add_argument("--no-eager", action="store_true", help="the lazy path only")
    args = ap.parse_args(argv)
    lengths = [float(v) for v in args.minutes.split(",")] if args.minutes else None
    main(quick=args.quick, minutes=lengths, rate=args.bursts_per_s, eager=not args.no_eager)


if __name__ == "__main__":
    _cli()
