"""Speed of the readers and writers of aeproc.io (float32 record at 5 MHz).

Tables:

1. Write and read throughput (MS/s = 10⁶ samples per second) of one float32 record for the
   aeproc HDF5 layout (uncompressed, lzf, gzip) against MiniSEED through plain ObsPy
   (FLOAT32 records, 4096 B) measured in the same run; ratio = read MS/s / MiniSEED read
   MS/s; file size; peak Python memory (tracemalloc) while reading; and whether the round
   trip is sample-exact (same samples and one trace with the exact start) — MiniSEED at
   5 MHz is not (docs/formats.md).
2. Vallen tradb decoding: float32 (default) against float64 and raw int16 on the real
   bearing.tradb (2.45 MS, FLAC) of the real-data folder (docs/features.md), given with
   ``--vallen-dir FOLDER`` or ``AEPROC_VALLEN_DATA=FOLDER``; without it the table says
   "skipped" and why.
3. Bounded reading (issue 13): a fresh process reads one long record and walks it in
   blocks (releasing the pages, as the detector does); its peak RSS (``VmHWM``) with the
   block readers (``lazy=True``, the default) against the whole-file read (``lazy=False``)
   of the same file in the same run, and against a process that only imports the readers
   (the fixed cost). Formats: TDMS as one segment (zero-copy map), TDMS in 64 segments
   with a mV → V conversion (copied in blocks to a scratch map), MiniSEED Steim-2 at
   1 MHz (decoded in chunks of records). File size: ~1.2 GB (``--quick``: ~120 MB).

Usage::

    .venv/bin/python benchmarks/bench_io.py [--quick] [--vallen-dir FOLDER]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from obspy import Stream, Trace, UTCDateTime

from aeproc.io.hdf5 import read_stream, write_stream
from aeproc.io.mseed import read_mseed
from benchmarks._common import peak_mb as _peak_mb
from benchmarks._common import timed as _timed


def _record(n, rng):
    x = (rng.normal(size=n) * 1e-3).astype(np.float32)
    t0 = UTCDateTime(ns=1_700_000_000_000_000_200)  # not a whole µs
    return Stream([Trace(x, header={"network": "XX", "station": "AE", "channel": "HF1",
                                    "sampling_rate": 5e6, "starttime": t0})])


def _exact(st, ref):
    return (len(st) == 1 and st[0].stats.starttime.ns == ref[0].stats.starttime.ns
            and np.array_equal(st[0].data, ref[0].data))


def table_formats(quick: bool) -> str:
    import obspy

    rng = np.random.default_rng(1)
    n = 2_000_000 if quick else 20_000_000
    repeat = 1 if quick else 3
    st = _record(n, rng)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        ms = d / "x.mseed"
        t_w, _ = _timed(lambda: st.write(str(ms), format="MSEED", encoding="FLOAT32",
                                         reclen=4096), repeat)
        t_r, back = _timed(lambda: obspy.read(str(ms)), repeat)
        base = n / t_r / 1e6
        rows.append(("MiniSEED via obspy.read (baseline)", n / t_w / 1e6, base, 1.0,
                     ms.stat().st_size / 2**20, _peak_mb(lambda: obspy.read(str(ms))),
                     _exact(back, st)))
        t_r2, back2 = _timed(lambda: read_mseed(ms), repeat)
        rows.append(("MiniSEED via aeproc read_mseed (rejoin)", float("nan"), n / t_r2 / 1e6,
                     n / t_r2 / 1e6 / base, ms.stat().st_size / 2**20,
                     _peak_mb(lambda: read_mseed(ms)), _exact(back2, st)))
        for comp in (None, "lzf", "gzip"):
            p = d / f"x_{comp}.h5"
            t_w, _ = _timed(lambda p=p, comp=comp: write_stream(st, p, compression=comp), repeat)
            t_r, back = _timed(lambda p=p: read_stream(p), repeat)
            rows.append((f"HDF5 compression={comp}", n / t_w / 1e6, n / t_r / 1e6,
                         n / t_r / 1e6 / base, p.stat().st_size / 2**20,
                         _peak_mb(lambda p=p: read_stream(p)), _exact(back, st)))
    lines = [f"### Write/read of one float32 record, {n / 1e6:g} MS at 5 MHz",
             "", "| format | write MS/s | read MS/s | read ratio | file MB | read peak MB |"
             " sample-exact |", "|---|---|---|---|---|---|---|"]
    for name, w, r, ratio, size, peak, exact in rows:
        lines.append(f"| {name} | {w:.0f} | {r:.0f} | {ratio:.2f} | {size:.1f} | {peak:.0f} |"
                     f" {'yes' if exact else 'no'} |")
    return "\n".join(lines)


#: the environment variable naming the real-data folder when ``--vallen-dir`` is not given
VALLEN_ENV = "AEPROC_VALLEN_DATA"


def table_vallen(quick: bool, vallen_dir: str | os.PathLike[str] | None = None) -> str:
    from aeproc.io.vallen import read_tradb

    folder = vallen_dir if vallen_dir is not None else os.environ.get(VALLEN_ENV)
    if not folder:
        return ("### Vallen tradb decoding\n\n(skipped: no real-data folder; pass --vallen-dir "
                f"FOLDER or set {VALLEN_ENV}, see docs/features.md)")
    p = Path(folder) / "bearing.tradb"
    if not p.is_file():
        return f"### Vallen tradb decoding\n\n(skipped: {p} not found)"
    repeat = 1 if quick else 3
    read_tradb(p)  # warm-up: imports, FLAC codec, pridb look-up
    rows = []
    base = None
    for dtype in ("float32", "float64", "int16"):
        t, st = _timed(lambda dtype=dtype: read_tradb(p, dtype=dtype), repeat)
        rate = st[0].stats.npts / t / 1e6
        base = base or rate
        rows.append(f"| {dtype} | {rate:.1f} | {rate / base:.2f} | "
                    f"{_peak_mb(lambda dtype=dtype: read_tradb(p, dtype=dtype)):.0f} |")
    return "\n".join(["### Vallen bearing.tradb (490 FLAC blocks, 2.45 MS)", "",
                      "| dtype | MS/s | ratio to float32 | peak MB |", "|---|---|---|---|",
                      *rows])


_WALKER = r"""
import sys, time
import numpy as np
from aeproc.core._pages import release
fmt, path, lazy = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
t0 = time.perf_counter()
total, n = 0.0, 0
from aeproc.io.mseed import read_mseed  # imported in every mode: the fixed cost
from aeproc.io.tdms import read_tdms
import obspy.io.mseed.core, nptdms
if fmt != "none":
    st = (read_tdms if fmt == "tdms" else read_mseed)(path, lazy=lazy)
    for tr in st:
        x = tr.data
        for lo in range(0, len(x), 1 << 22):
            total += float(np.sum(x[lo:lo + (1 << 22)], dtype=np.float64))
            release(x)
        n += len(x)
with open("/proc/self/status") as fh:
    hwm = next(int(line.split()[1]) for line in fh if line.startswith("VmHWM:"))
print(hwm, time.perf_counter() - t0, n, repr(total))
"""


def _walk(fmt: str, path: Path | str, lazy: bool) -> tuple[float, float, int, str]:
    """(peak RSS MB, s, samples, checksum) of a fresh process reading and walking ``path``."""
    import subprocess

    out = subprocess.run([sys.executable, "-c", _WALKER, fmt, str(path), "1" if lazy else "0"],
                         capture_output=True, text=True, check=True,
                         cwd=str(Path(__file__).resolve().parents[1])).stdout.split()
    return int(out[0]) / 1024, float(out[1]), int(out[2]), out[3]


def _write_long(d: Path, n: int, rng: np.random.Generator) -> dict[str, Path]:
    """The three long files of table 3, written block by block (bounded memory)."""
    from nptdms import ChannelObject, TdmsWriter

    paths = {"TDMS, one segment (zero-copy map)": d / "one.tdms",
             "TDMS, 64 segments, mV (scratch map)": d / "many.tdms",
             "MiniSEED Steim-2, 1 MHz (chunks)": d / "long.mseed"}
    props = {"wf_increment": 1e-6}
    block = n // 64
    with TdmsWriter(paths["TDMS, one segment (zero-copy map)"]) as w:
        w.write_segment([ChannelObject("ae", "hf", np.memmap(d / "x.f32", dtype=np.float32,
                                                              mode="w+", shape=(n,)),
                                       properties=props)])
    with TdmsWriter(paths["TDMS, 64 segments, mV (scratch map)"]) as w:
        for _ in range(64):
            w.write_segment([ChannelObject("ae", "hf", rng.normal(size=block).astype(np.float32),
                                           properties={**props, "unit_string": "mV"})])
    t0 = UTCDateTime(2024, 1, 1)
    with open(paths["MiniSEED Steim-2, 1 MHz (chunks)"], "wb") as fh:
        for k in range(64):  # contiguous pieces: one trace on reading
            x = rng.integers(-30_000, 30_000, block).astype(np.int32)
            Trace(x, header={"sampling_rate": 1e6, "station": "AE", "channel": "HF1",
                             "starttime": t0 + k * block * 1e-6}).write(
                fh, format="MSEED", encoding="STEIM2", reclen=4096)
    (d / "x.f32").unlink()
    return paths


def table_bounded(quick: bool) -> str:
    """Table 3: peak RSS of a fresh process reading + walking a long file (module docstring)."""
    rng = np.random.default_rng(3)
    n = 30_000_000 if quick else 300_000_000  # float32: 120 MB / 1.2 GB
    base_mb = _walk("none", "-", True)[0]
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for name, p in _write_long(Path(d), n, rng).items():
            fmt = "tdms" if p.suffix == ".tdms" else "mseed"
            lazy, eager = _walk(fmt, p, True), _walk(fmt, p, False)
            size = p.stat().st_size / 2**20
            rows.append(f"| {name} | {size:.0f} | {lazy[2] / 1e6:.0f} | {base_mb:.0f} | "
                        f"{lazy[0]:.0f} | {eager[0]:.0f} | {(lazy[0] - base_mb) / size:.3f} | "
                        f"{(eager[0] - base_mb) / size:.2f} | {lazy[1]:.1f} | {eager[1]:.1f} | "
                        f"{'yes' if lazy[2:] == eager[2:] else 'NO'} |")
    return "\n".join([
        "### Bounded reading: peak RSS of a fresh process reading + walking one long record",
        "", "| file | MB | MS | import-only peak MB | blocks peak MB | whole-file peak MB |"
        " blocks (peak − import) / file | whole (peak − import) / file | blocks s | whole s |"
        " same samples (sum) |", "|---|---|---|---|---|---|---|---|---|---|---|", *rows, "",
        "Timings share 2 cores with other work: compare the two columns of one row only."])


def main(quick: bool = False, vallen_dir: str | os.PathLike[str] | None = None) -> str:
    """Run the benchmark; return (and print) the markdown tables.

    ``vallen_dir``: the real-data folder holding ``bearing.tradb`` (default
    ``$AEPROC_VALLEN_DATA``); without one the Vallen table is skipped.
    """
    text = "\n\n".join([
        table_formats(quick),
        table_vallen(quick, vallen_dir),
        table_bounded(quick),
        "Recommendation: store long MHz records in aeproc's HDF5 layout (uncompressed for"
        " speed, gzip for size): it is the only format here that keeps sample-exact start"
        " times at 2–5 MHz, and it reads faster than MiniSEED; write MiniSEED only at"
        " 500 kHz or 1 MHz with whole-µs starts (aeproc.io.mseed refuses the rest).",
    ])
    print(text)
    return text


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller record, one repeat")
    ap.add_argument("--vallen-dir", metavar="FOLDER", default=None,
                    help=f"real-data folder holding bearing.tradb (default: ${VALLEN_ENV})")
    args = ap.parse_args()
    main(quick=args.quick, vallen_dir=args.vallen_dir)
