"""The user documentation runs as written: accuracy.md cites real tests, the walk-throughs in
docs/ run and print what they claim, the README's tour executes, docs/index.md lists every doc."""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
PYTHON = sys.executable  # the venv's python when pytest runs from .venv

# `tests/models/test_fbm.py::test_energy_balance` (or ``::Class::test``), no parameter brackets
CITATION = re.compile(r"(tests/[\w/]+\.py)((?:::\w+)+)")


def _defined_tests(path: Path) -> set[str]:
    """Names pytest collects from a file: module-level ``test*`` functions and
    ``Test*``-class ``test*`` methods (as ``Class::method``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.name.startswith(
                "test"):
            names.add(node.name)
        elif isinstance(node, ast.ClassDef) and node.name.startswith("Test"):
            names.update(f"{node.name}::{m.name}" for m in node.body
                         if isinstance(m, ast.FunctionDef) and m.name.startswith("test"))
    return names


def _run_walkthrough(name: str, *args: str, env: dict | None = None,
                     timeout_s: float = 120) -> subprocess.CompletedProcess:
    proc = subprocess.run([PYTHON, str(DOCS / name), *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout_s)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return proc


# --------------------------------------------------------------------------- accuracy.md


def test_accuracy_md_cites_existing_tests():
    text = (DOCS / "accuracy.md").read_text(encoding="utf-8")
    cited = sorted(set(CITATION.findall(text)))
    assert len(cited) >= 50  # the document backs each of its lines with a test
    missing = []
    for file, name in cited:
        path = REPO / file
        if not path.is_file() or name.removeprefix("::") not in _defined_tests(path):
            missing.append(f"{file}{name}")
    assert not missing, f"docs/accuracy.md cites tests that do not exist: {missing}"


def test_citation_check_catches_a_renamed_test(tmp_path):
    # the checker itself: a function that is not a test, or a name that is absent, is missing
    f = tmp_path / "test_x.py"
    f.write_text("def test_a(): pass\ndef helper(): pass\n"
                 "class TestB:\n    def test_c(self): pass\n")
    assert _defined_tests(f) == {"test_a", "TestB::test_c"}
    assert CITATION.findall("see `tests/a/test_x.py::test_a[1-2]`") == [
        ("tests/a/test_x.py", "::test_a")]


# --------------------------------------------------------------------------- Vallen walk-through


@pytest.mark.realdata
def test_vallen_walkthrough_agrees_with_the_hardware(tmp_path, vallen_dir):
    env = dict(os.environ, AEPROC_SHARED=str(vallen_dir.parents[1]))
    out = _run_walkthrough("walkthrough_vallen.py", str(tmp_path), env=env).stdout
    r = json.loads((tmp_path / "agreement.json").read_text())
    assert r["sample"]["n_hits"] == 4  # one pencil-lead break on 4 sensors, as the pridb holds
    assert r["bearing"]["n_hits"] >= 400  # 419 of 490 blocks reach the threshold
    for name in ("sample", "bearing"):
        for feat in ("signal_strength", "energy"):
            assert r[name][feat]["median"] <= 1e-3  # issue 4 target: median ≤ 0.1 %
            assert r[name][feat]["within_1pct"] >= 0.95  # issue 4 target: ≥ 95 % within 1 %
            # the printed line carries the same numbers
            assert f"median {100 * r[name][feat]['median']:.3g} %" in out
        assert r[name]["counts"]["median"] <= 0.02  # issue 4 target: counts ≤ 2 % median
    # rise time, duration within one sample (+ round-off of seconds × fs); onset one period
    assert r["sample"]["max_rise_time_diff_samples"] <= 1 + 1e-6
    assert r["sample"]["max_duration_diff_samples"] <= 1 + 1e-6
    assert r["sample"]["max_onset_diff_ns"] <= 200  # 5 MHz: 200 ns per sample
    from aeproc import catalog

    cat = catalog.load(tmp_path / "sample_catalog.h5")
    assert len(cat) == 4
    assert cat.attrs  # settings and input hashes travel with the catalog


def test_vallen_walkthrough_says_skipped_without_data(tmp_path):
    env = dict(os.environ, AEPROC_SHARED=str(tmp_path / "nowhere"))
    proc = _run_walkthrough("walkthrough_vallen.py", str(tmp_path / "out"), env=env)
    assert proc.stdout.startswith(
        f"skipped: data not found at {tmp_path / 'nowhere' / 'data' / 'vallen'}")
    assert not (tmp_path / "out").exists()  # nothing written, nothing copied
