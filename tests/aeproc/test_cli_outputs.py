"""Commands refuse to write over their inputs, before reading or computing anything."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest

from aeproc.cli import main


def _digest(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


SAMPLE = Path(__file__).resolve().parents[2] / "sample_waveforms" / "glass-4mm-60kPa"


def test_detect_refuses_the_recording_an_experiment_references(tmp_path, capsys):
    folder = tmp_path / "copy"  # a copy: a failing refusal must not touch the shipped sample
    shutil.copytree(SAMPLE, folder)
    toml = folder / "experiment.toml"
    before = {f: _digest(f) for f in folder.iterdir()}
    for target in (folder / "waveforms.h5", folder / "sub" / ".." / "waveforms.h5"):
        code = main(["detect", str(toml), "-o", str(target), "--threshold-V", "0.01"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2
        assert len(err) == 1
        assert "is an input of this run" in err[0], err[0]
    assert {f: _digest(f) for f in folder.iterdir()} == before


def test_detect_refuses_a_recording_given_as_its_own_output(tmp_path, capsys):
    rec = tmp_path / "rec.csv"
    rng = np.random.default_rng(1)
    np.savetxt(rec, rng.normal(0, 1e-3, 2000), delimiter=",")
    h = _digest(rec)
    code = main(["detect", str(rec), "-o", str(rec), "--threshold-V", "0.01"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1
    assert "is an input of this run" in err[0]
    assert _digest(rec) == h


# ------------------------------------------------- paper -o: the checks of detect/report/stack


def _no_computing(monkeypatch):
    """Make the paper's first computation fail loudly: a check that passes reaches it."""
    import aeproc.reporting.paper as paper

    class ComputedError(Exception):
        pass

    def first_computation(*args, **kwargs):
        raise ComputedError

    monkeypatch.setattr(paper, "structure_figure", first_computation)
    return ComputedError


def test_paper_refuses_a_file_as_its_output_folder_before_computing(tmp_path, capsys,
                                                                   monkeypatch):
    _no_computing(monkeypatch)
    keep = tmp_path / "summary.csv"
    keep.write_text("mine")
    code = main(["paper", "--quick", "-o", str(keep)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2  # exit 2, not ComputedError: refused before any computing
    assert len(err) == 1
    assert "summary.csv" in err[0], err[0]
    assert "is a file" in err[0], err[0]
    assert keep.read_text() == "mine"


def test_paper_probes_its_output_folder_with_a_real_write(tmp_path, capsys, monkeypatch):
    import errno

    import aeproc.core.outputs as outputs

    computed = _no_computing(monkeypatch)
    out = tmp_path / "paper"
    from aeproc.reporting.paper import reproduce

    # a fresh folder passes: it is made, probed, left empty, and computing starts (called
    # directly: building the command-line parser takes seconds)
    with pytest.raises(computed):
        reproduce(out, mode="quick")
    assert out.is_dir()
    assert list(out.iterdir()) == []

    def read_only(*args, **kwargs):  # a read-only mount, where os.access still says yes
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(outputs.tempfile, "mkstemp", read_only)
    code = main(["paper", "--quick", "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1
    assert "Read-only file system" in err[0], err[0]
    assert str(out) in err[0], err[0]
