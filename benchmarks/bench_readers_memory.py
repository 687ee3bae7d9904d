"""Peak memory of the readers that now read in blocks (issue 13), at two file sizes.

A fresh process reads one file and walks its samples in blocks (releasing the pages, as
the detector does); its peak RSS (``VmHWM``, :func:`benchmarks._common.peak_rss_mb`) is
reported with the peak of a process that only imports the readers (the fixed cost), for
two lengths of the same layout: flat means the peak above the import does not grow with
the file. Layouts:

- MiniSEED Steim-2 at 1 MHz whose records have two lengths (64 pieces alternating 512- and
  4096-byte records: the walk of :mod:`aeproc.io._mseed_blocks`; before, such a file was
  read whole), against the whole-file read (``lazy=False``) of the same file;
- CSV, one float column (``read_csv``: text decoded and rows parsed in blocks into a
  scratch map; before, the whole text, its lines and the parsed array were held);
- MISTRAS ``.DTA`` (``read_dta``: messages decoded from a map of the file, the waveforms'
  samples into one scratch map; before, the file's bytes, a copy of each waveform and its
  float64 volts were held): the real Express-8 file of the real-data folder
  (``$AEPROC_MISTRAS_DATA``, else ``../shared/data/mistras``) with its waveform messages
  repeated (a longer test of the same hits); skipped without it. One Trace per waveform:
  their headers (ObsPy ``Stats``) stay in memory, so the peak grows with the number of
  waveforms, by the per-trace figure the table gives, not with their samples.

Usage::

    .venv/bin/python benchmarks/bench_readers_memory.py [--quick]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

_WORKER = r"""
import sys, time
import numpy as np
from aeproc.core._pages import release
from benchmarks._common import peak_rss_mb
fmt, path, lazy = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
from aeproc.io.arrays import read_csv  # imported in every mode: the fixed cost
from aeproc.io.mseed import read_mseed
from aeproc.io.mistras import read_dta
import obspy.io.mseed.core
t0 = time.perf_counter()
total, n = 0.0, 0
if fmt != "none":
    if fmt == "dta":
        import warnings
        warnings.simplefilter("ignore")
        st = read_dta(path)
    else:
        st = (read_mseed(path, lazy=lazy) if fmt == "mseed"
              else read_csv(path, sampling_rate_Hz=1e6))
    for tr in st:
        x = tr.data
        for lo in range(0, len(x), 1 << 22):
            total += float(np.sum(x[lo:lo + (1 << 22)], dtype=np.float64))
            release(x)
        n += len(x)
print(peak_rss_mb(), time.perf_counter() - t0, n, repr(total))
"""


def _run(fmt: str, path: Path | str, lazy: bool = True) -> tuple[float, float, int, str]:
    """(peak RSS MB, s, samples, checksum) of a fresh process reading and walking ``path``."""
    out = subprocess.run([sys.executable, "-c", _WORKER, fmt, str(path), "1" if lazy else "0"],
                         capture_output=True, text=True, check=True, cwd=str(ROOT)).stdout.split()
    return float(out[0]), float(out[1]), int(out[2]), out[3]


def _mseed_two_lengths(p: Path, n: int, rng: np.random.Generator) -> None:
    """``n`` samples of one 1 MHz trace in 64 pieces alternating 512- and 4096-byte records,
    written piece by piece (bounded memory)."""
    from obspy import Trace, UTCDateTime

    t0, block = UTCDateTime(2024, 1, 1), n // 64
    with open(p, "wb") as fh:
        for k in range(64):
            x = rng.integers(-30_000, 30_000, block).astype(np.int32)
            Trace(x, header={"sampling_rate": 1e6, "station": "AE", "channel": "HF1",
                             "starttime": t0 + k * block * 1e-6}).write(
                fh, format="MSEED", encoding="STEIM2", reclen=512 if k % 2 else 4096)


def _csv_column(p: Path, n: int, rng: np.random.Generator) -> None:
    """``n`` rows of one column (header ``hf``, 9 significant digits), block by block."""
    with open(p, "w") as fh:
        fh.write("hf\n")
        for lo in range(0, n, 1 << 20):
            np.savetxt(fh, rng.normal(size=min(1 << 20, n - lo)) * 1e-3, fmt="%.9g")


def _mistras_source() -> Path | None:
    import os

    d = Path(os.environ.get("AEPROC_MISTRAS_DATA") or ROOT.parent / "shared/data/mistras")
    p = d / "210527-CH1-15.DTA"
    return p if p.is_file() else None


def _dta_repeated(p: Path, copies: int, src: Path) -> int:
    """``src`` with its waveform messages (173) appended ``copies`` times; the waveforms."""
    raw = src.read_bytes()
    i, waves = 0, []
    while i + 3 <= len(raw):
        n = int.from_bytes(raw[i:i + 2], "little")
        if raw[i + 2] == 173:
            waves.append(raw[i:i + 2 + n])
        i += 2 + n
    with open(p, "wb") as fh:
        fh.write(raw)
        for _ in range(copies):
            fh.write(b"".join(waves))
    return len(waves) * (copies + 1)


def main(quick: bool = False) -> str:
    """Run the benchmark; return (and print) the markdown table."""
    rng = np.random.default_rng(5)
    sizes = {"mseed": (4_000_000, 16_000_000) if quick else (20_000_000, 80_000_000),
             "csv": (9_000_000, 18_000_000) if quick else (10_000_000, 30_000_000)}
    base = _run("none", "-")[0]
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for fmt, name in (("mseed", "MiniSEED, 512- and 4096-byte records"),
                          ("csv", "CSV, one float64 column")):
            for n in sizes[fmt]:
                p = Path(d) / f"x{n}.{fmt}"
                t = time.perf_counter()
                (_mseed_two_lengths if fmt == "mseed" else _csv_column)(p, n, rng)
                t_write = time.perf_counter() - t
                lazy = _run(fmt, p)
                eager = _run(fmt, p, lazy=False) if fmt == "mseed" else None
                size = p.stat().st_size / 2**20
                same = "" if eager is None else ("yes" if eager[2:] == lazy[2:] else "NO")
                rows.append(
                    f"| {name} | {n / 1e6:g} | {size:.0f} | {base:.0f} | {lazy[0]:.0f} | "
                    f"{lazy[0] - base:.0f} | "
                    + (f"{eager[0]:.0f} | {eager[0] - base:.0f} | " if eager else "– | – | ")
                    + f"{lazy[1]:.1f} | " + (f"{eager[1]:.1f}" if eager else "–")
                    + f" | {same or '–'} | {t_write:.0f} |")
                p.unlink()
        src = _mistras_source()
        for copies in ((50, 200) if quick else (200, 800)) if src is not None else ():
            p = Path(d) / f"x{copies}.DTA"
            t = time.perf_counter()
            n_wave = _dta_repeated(p, copies, src)
            t_write = time.perf_counter() - t
            got = _run("dta", p)
            size = p.stat().st_size / 2**20
            rows.append(f"| MISTRAS .DTA, {n_wave} waveforms | {got[2] / 1e6:.2g} | {size:.0f} | "
                        f"{base:.0f} | {got[0]:.0f} | {got[0] - base:.0f} | – | – | "
                        f"{got[1]:.1f} | – | – | {t_write:.0f} |")
            p.unlink()
        if src is None:
            rows.append("| MISTRAS .DTA | (skipped: no real-data folder, set "
                        "AEPROC_MISTRAS_DATA) | | | | | | | | | | |")
    text = "\n".join([
        "### Peak RSS of a fresh process reading + walking one file, two lengths", "",
        "| file | MS | MB | import-only peak MB | blocks peak MB | blocks − import MB |"
        " whole-file peak MB | whole − import MB | blocks s | whole s | same samples (sum) |"
        " write s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|", *rows, "",
        "Timings share 2 cores with other work: compare the columns of one run only."])
    print(text)
    return text


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller files")
    main(quick=ap.parse_args().quick)
