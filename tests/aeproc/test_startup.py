"""Start-up: ``aeproc detect`` imports neither ``obspy.signal`` nor matplotlib, and
``aeproc detect --help`` none of the libraries the detection needs; an HDF5 catalog is
written without pandas.

``obspy.signal`` pulls in scipy.signal and matplotlib (seconds of start-up) and the
detector needs neither: the STA/LTA is compiled in aeproc (``aeproc.detection.stalta``).
The help is the parser alone: numpy, pandas, numba, scipy, h5py, ObsPy and pyarrow (about
1 s of CPU together, ``docs/performance.md``) are imported only by the commands that run.
A fact about the modules a fresh interpreter ends up with, not a timing (the timings are
``benchmarks/bench_detect.py --startup``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aeproc.detection.catalog import load

HEAVY = ("obspy.signal", "matplotlib", "scipy.signal")
#: What the detection needs and its parser does not (top-level packages).
LIBRARIES = ("numpy", "pandas", "numba", "llvmlite", "scipy", "h5py", "obspy", "pyarrow")

SCRIPT = """
import json, sys
import aeproc.cli
out = []
for argv in json.loads(sys.argv[1]):
    rc = aeproc.cli.main(argv)
    out.append({{"rc": rc, "heavy": sorted(m for m in sys.modules if m.startswith({heavy!r})),
                "libraries": sorted(m for m in sys.modules
                                    if m.split(".")[0] in {libraries!r})}})
print(json.dumps(out))
"""


def _run(argvs: list[list[str]]) -> list[dict]:
    """Run ``aeproc.cli.main`` on each argv in one fresh interpreter; modules after each."""
    out = subprocess.run([sys.executable, "-c", SCRIPT.format(heavy=HEAVY, libraries=LIBRARIES),
                          json.dumps(argvs)],
                         capture_output=True, text=True, check=False, timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow  # one fresh interpreter: the whole parser (seconds while the settings'
# option lookups are uncached), numba, pandas, h5py and one STA/LTA detection
def test_detect_imports_no_plotting_or_signal_processing(tmp_path: Path):
    rng = np.random.default_rng(0)
    x = rng.normal(scale=1e-3, size=50_000)
    x[20_000:20_300] += 0.05 * np.sin(np.arange(300) * 0.9) * np.exp(-np.arange(300) / 80)
    np.save(tmp_path / "rec.npy", x)
    run = ["detect", str(tmp_path / "rec.npy"), "--sampling-rate-Hz", "1e6",
           "-o", str(tmp_path / "cat.csv"), "--method", "recursive_stalta", "--sta-s", "50e-6",
           "--lta-s", "1e-3", "--thr-on", "4", "--thr-off", "1.5"]  # fmt: skip
    h5 = [a if a != str(tmp_path / "cat.csv") else str(tmp_path / "cat.h5") for a in run]
    help_, detect_h5, detect = _run([["detect", "--help"], h5, run])
    assert help_ == {"rc": 0, "heavy": [], "libraries": []}
    assert detect["rc"] == 0
    assert (tmp_path / "cat.csv").read_text().count("\n") >= 2  # it detected and wrote hits
    assert detect["heavy"] == []
    # the probe sees a library once it is imported: the detection's own are there, and
    # pandas once a CSV catalog is written (the HDF5 one before it was written without)
    assert {"numpy", "numba", "pandas"} <= {m.split(".")[0] for m in detect["libraries"]}
    assert detect_h5["rc"] == 0
    assert detect_h5["heavy"] == []
    assert not {"pandas", "pyarrow"} & {m.split(".")[0] for m in detect_h5["libraries"]}
    # the same hits in both files (the HDF5 one written from column arrays)
    assert load(tmp_path / "cat.h5").equals(load(tmp_path / "cat.csv"))
