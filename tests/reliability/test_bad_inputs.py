"""The classic bad inputs, through the command a user runs: each has one exact outcome.

Every case states what must happen (exit status, the one line on stderr or the summary on
stdout), and every input file is hashed before and after: no case may change an input.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
from obspy import Stream, Trace, UTCDateTime

import aeproc.io as aio
from aeproc.cli import main

FS = 1e6


def _trace(x, **header):
    return Trace(np.asarray(x, dtype=np.float32),
                 header={"sampling_rate": FS, "starttime": UTCDateTime(2024, 1, 1),
                         "station": "S1", "channel": "HF1", **header})


def _record(n=20_000, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 1e-3, n)
    x[5000:5200] += 0.1 * np.sin(0.3 * np.arange(200))  # one burst, 100 sigma
    return _trace(x)


def _set_nan(path):
    with h5py.File(path, "r+") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.size == 20_000:
                obj[100] = np.nan
        f.visititems(visit)


def _make(case, d: Path) -> list[Path]:
    """Write the inputs of ``case`` into ``d``; return the paths given to the command."""
    rec = d / "rec.h5"
    aio.write(Stream([_record()]), rec)
    if case == "missing":
        return [d / "missing.h5"]
    if case == "directory":
        (d / "adir").mkdir()
        return [d / "adir"]
    if case in ("empty h5", "empty mseed"):
        p = d / ("empty.h5" if case == "empty h5" else "empty.mseed")
        p.write_bytes(b"")
        return [p]
    if case == "wrong format":
        p = d / "notes.h5"
        p.write_bytes(b"not an hdf5 file at all\n" * 10)
        return [p]
    if case == "cut h5":
        p = d / "cut.h5"
        data = rec.read_bytes()
        p.write_bytes(data[: len(data) // 2])
        return [p]
    if case == "cut mseed":
        m = d / "rec.mseed"
        _record().write(str(m), format="MSEED", encoding="FLOAT32", reclen=4096)
        p = d / "cut.mseed"
        data = m.read_bytes()
        p.write_bytes(data[: len(data) // 2 + 1000])
        return [p]
    if case == "nan sample":
        _set_nan(rec)
        return [rec]
    if case == "all zeros":
        p = d / "zeros.h5"
        aio.write(Stream([_trace(np.zeros(20_000))]), p)
        return [p]
    if case == "single sample":
        p = d / "one.h5"
        aio.write(Stream([_trace([1.0])]), p)
        return [p]
    if case == "unicode and spaces":
        sub = d / "ü ñ dir"
        sub.mkdir()
        p = sub / "réc ord.h5"
        aio.write(Stream([_record()]), p)
        return [p]
    if case == "same file twice":
        return [rec, rec]
    if case == "mismatched rates":
        a, b = _record(), _record(seed=1)
        b.stats.sampling_rate = 2 * FS
        b.stats.starttime += 1.0
        p = d / "rates.h5"
        aio.write(Stream([a, b]), p)
        return [p]
    if case == "npy without rate":
        p = d / "rec.npy"
        np.save(p, _record().data)
        return [p]
    raise AssertionError(case)


#: case -> (exit status, regex the one line must match: stderr on errors, stdout on success)
CASES = {
    "missing": (2, r"input file not found: '.*missing\.h5'"),
    "directory": (2, r"input file not found: '.*adir'"),
    "empty h5": (2, r"empty\.h5: the file is empty \(0 bytes\)"),
    "empty mseed": (2, r"empty\.mseed: the file is empty \(0 bytes\)"),
    "wrong format": (2, r"notes\.h5: not a readable HDF5 file"),
    "cut h5": (2, r"cut\.h5: not a readable HDF5 file \(.*truncated file"),
    "cut mseed": (2, r"cut\.mseed: the MiniSEED file is cut inside a record"),
    "nan sample": (2, r"rec\.h5: trace '\.S1\.\.HF1' holds 1 non-finite sample\(s\), the "
                      r"first at index 100 \(nan\)"),
    "all zeros": (0, r"^0 hits on "),
    "single sample": (0, r"^1 hits on 1 trace"),
    "unicode and spaces": (0, r"^1 hits on 1 trace\(s\) -> "),
    "same file twice": (0, r"^1 hits on 1 trace\(s\) -> "),  # not twice: the copy is merged
    "mismatched rates": (2, r"trace \.S1\.\.HF1: segments have different sampling rates "
                            r"\[1000000\.0, 2000000\.0\] Hz"),
    "npy without rate": (2, r"rec\.npy: sampling_rate_Hz is required for CSV/\.npy files"),
}


def _digests(d: Path) -> dict[Path, str]:
    return {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in d.rglob("*") if p.is_file()}


@pytest.mark.parametrize("case", list(CASES))
def test_detect_on_a_bad_input_has_its_one_outcome(case, tmp_path, capsys):
    d = tmp_path / "in"
    d.mkdir()
    inputs = _make(case, d)
    before = _digests(d)
    out = tmp_path / "out" / "catalog.h5"
    code = main(["detect", *map(str, inputs), "-o", str(out), "--threshold-V", "0.01"])
    captured = capsys.readouterr()
    want_code, pattern = CASES[case]
    assert code == want_code, captured.err
    lines = (captured.err if code else captured.out).strip().splitlines()
    assert len(lines) == 1, lines  # one line, never a traceback
    assert re.search(pattern, lines[0]), lines[0]
    assert _digests(d) == before  # no input changed
    assert out.exists() == (code == 0)  # a catalog exactly when the command succeeded


@pytest.mark.parametrize(("option", "value", "setting"), [
    ("--pretrigger-s", "1e9", "pretrigger_s"),
    ("--max-duration-s", "1e5", "max_duration_s"),
])
def test_detect_refuses_a_buffer_over_the_memory_budget(option, value, setting, tmp_path,
                                                        capsys):
    """A setting whose buffers would not fit the memory budget (default 4 GB) is one line,
    exit 2, before any reading — naming the setting, its value and the size it needs."""
    d = tmp_path / "in"
    d.mkdir()
    rec = d / "rec.h5"
    aio.write(Stream([_record()]), rec)
    out = tmp_path / "out" / "catalog.h5"
    code = main(["detect", str(rec), "-o", str(out), "--threshold-V", "0.01", option, value])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, lines
    assert re.search(rf"{setting} = {float(value)!r} needs [0-9.e+]+ bytes .* over the memory "
                     rf"budget of 4e\+09 bytes .*lower {setting}$", lines[0]), lines[0]
    assert not out.exists()
