"""``process(..., catalogs=)``: catalogs handed in are used as is, and give the same Results."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from obspy import Stream

import aeproc.detection.detector as detector
from aeproc.core.errors import AeprocError
from aeproc.io.experiment import Experiment
from aeproc.pipeline import process
from tests.aeproc._experiment_fixture import make_experiment
from tests.aeproc.pipeline._compare import assert_same_results, detected_catalog

FAST = {"n_boot": 50, "n_null": 50, "gof_boot": 20, "rng": 3}  # coarse bands/nulls: speed


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    return make_experiment(tmp_path_factory.mktemp("exp"), np.random.default_rng(4),
                           duration_s=40.0)


@pytest.fixture(scope="module")
def normal(truth):
    return process(truth.toml, **FAST)


def _independent_catalog(toml, role):
    return detected_catalog(toml, role, FAST)


@pytest.mark.parametrize("roles", [("hf",), ("lf", "hf")])
def test_supplied_catalogs_give_the_normal_run_exactly(truth, normal, roles, monkeypatch):
    cats = {r: _independent_catalog(truth.toml, r) for r in roles}
    detected = []
    real = detector.detect_to_file

    def spy(data, *a, **kw):  # which roles the pipeline still detects itself
        detected.append(kw.get("roles"))
        return real(data, *a, **kw)

    monkeypatch.setattr(detector, "detect_to_file", spy)
    got = process(truth.toml, catalogs=cats, **FAST)
    # supplied roles are not detected again; the others are
    assert sorted(r for (r,) in detected) == sorted(set(("lf", "hf")) - set(roles))
    for r in roles:
        assert got.catalogs[r] is cats[r]  # used as is, not copied
    # every computed number equal, bit for bit (same catalogs, same seed: no tolerance)
    assert_same_results(normal, got)
    assert normal.skipped == {}
    assert len(got.stacks) == 6
    # recorded as supplied: settings, provenance and the settings file
    for r in roles:
        rec = got.settings["catalogs_supplied"][r]
        assert rec["rows"] == len(cats[r])
        assert rec["detected"] is False
        assert got.provenance["catalogs_supplied"][r] == rec
        assert got.settings["detect_used"][r]["catalog"] == "supplied"
        assert got.settings["thresholds_V"][r] == normal.settings["thresholds_V"][r]
        assert f"# {r} catalog supplied by the caller ({len(cats[r])} rows)" in got.settings_toml()
    assert "catalogs_supplied" not in normal.settings


def test_supplied_catalog_serves_steps_without_detect(truth, normal):
    cat = _independent_catalog(truth.toml, "hf")
    got = process(truth.toml, catalogs={"hf": cat}, steps=("stats",), **FAST)
    assert list(got.catalogs) == ["hf"]
    assert got.catalogs["hf"] is cat
    # the energy fit of the same energies with the same seed: equal to the full run's
    assert got.stats["hf"]["alpha"] == normal.stats["hf"]["alpha"]
    assert "lf" not in got.catalogs  # not detected: "detect" was not asked for


def test_an_empty_supplied_catalog_is_a_reason_not_a_failure(truth, normal):
    cat = _independent_catalog(truth.toml, "hf").iloc[:0]
    got = process(truth.toml, catalogs={"hf": cat}, **FAST)
    assert "handed in has no rows" in got.skipped["catalog:hf"]
    assert "hf" not in got.stats
    assert "hf_counts" not in got.stacks
    assert got.stats["lf"]["alpha"] == normal.stats["lf"]["alpha"]  # LF still computed


@pytest.mark.parametrize(("bad", "match"), [
    ({"xf": pd.DataFrame({"onset_ns": [1]})}, r"unknown role 'xf'; allowed: lf, hf"),
    ({"hf": np.zeros(3)}, r"catalogs\['hf'\] must be a pandas DataFrame"),
    ({"hf": pd.DataFrame({"onset_ns": np.array([1], dtype=np.int64)})},
     r"catalogs\['hf'\] lacks column\(s\) \['onset_sample', 'signal_strength_Vs', 'trace_id'\]"),
    ({"lf": pd.DataFrame({"onset_ns": [1.5], "onset_sample": [1], "trace_id": ["a"],
                          "signal_strength_Vs": [1.0]})},
     r"catalogs\['lf'\] column 'onset_ns' has dtype float64; allowed: integers"),
    ([("hf", None)], r"catalogs must be a mapping"),
])
def test_bad_catalogs_are_one_error_naming_the_role_before_reading(tmp_path, bad, match):
    # a TOML whose recording does not exist: the check comes before any file is read (the
    # missing file would be another error)
    toml = tmp_path / "e.toml"
    toml.write_text('[experiment]\nname = "x"\n[[channels]]\nfile = "missing.mseed"\n'
                    'role = "hf"\n', encoding="utf-8")
    with pytest.raises(AeprocError, match=match):
        process(toml, catalogs=bad)


def test_a_catalog_of_other_traces_is_refused(truth):
    cat = _independent_catalog(truth.toml, "hf")
    cat = cat.assign(trace_id="XX.NOPE..HHZ")
    with pytest.raises(AeprocError, match=r"catalogs\['hf'\] has trace_id\(s\) \['XX.NOPE..HHZ'\]"):
        process(truth.toml, catalogs={"hf": cat}, **FAST)
    lf = _independent_catalog(truth.toml, "lf")
    exp = Experiment.load(truth.toml)
    only_hf = Stream([tr for tr in exp.read_stream() if tr.stats.aeproc["role"] == "hf"])
    with pytest.raises(AeprocError, match=r"catalogs\['lf'\] was given but the recording has "
                                          "no channel with role 'lf'"):
        process(only_hf, catalogs={"lf": lf}, **FAST)
