"""The campaign file: every mistake is one line naming the file, the key, the value."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
import tomli_w

from aeproc.campaign.config import Campaign
from aeproc.cli import main
from aeproc.core.errors import AeprocError
from tests.aeproc._experiment_fixture import make_experiment

GOOD = """
[campaign]
name = "beads"
experiments = ["runs/*/experiment.toml"]
[processing.jumps]
min_drop_Pa = 42.0
[overrides.b.processing.jumps]
min_drop_Pa = 99.0
"""


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("config")
    for i, name in enumerate(("a", "b")):
        truth = make_experiment(root / "runs" / name, np.random.default_rng(100 + i),
                                duration_s=6.0)
        doc = tomllib.loads(truth.toml.read_text(encoding="utf-8"))
        doc["experiment"]["name"] = name
        doc["metadata"] = {"grain_size_m": 1e-3 * (i + 1), "notes": ["not a scalar"]}
        truth.toml.write_text(tomli_w.dumps(doc), encoding="utf-8")
    return root


def _load(root, text):
    (root / "campaign.toml").write_text(text, encoding="utf-8")
    return Campaign.load(root / "campaign.toml")


def test_layers_and_fields(root):
    c = _load(root, GOOD)
    by = {e.name: e for e in c.experiments}
    assert sorted(by) == ["a", "b"]
    # campaign table over the experiment's (none here) and the defaults; override over it
    assert by["a"].processing.jumps.min_drop_Pa == 42.0
    assert by["b"].processing.jumps.min_drop_Pa == 99.0
    # the untouched settings stay the defaults (key by key, not table by table)
    assert by["b"].processing.stacks == by["a"].processing.stacks
    # scalar metadata become fields, lists do not
    assert by["b"].fields["grain_size_m"] == 2e-3
    assert "notes" not in by["b"].fields
    assert by["a"].inputs[0] == (root / "runs" / "a" / "experiment.toml").resolve()


@pytest.mark.parametrize(("change", "match"), [
    (("[campaign]", "[campaign]\ncolour = 1"), r"campaign\.toml: \[campaign\] unknown key "
                                               r"'colour' = 1; allowed: name"),
    (('"runs/*/experiment.toml"', '"nowhere/*.toml"'), r"glob 'nowhere/\*\.toml' matches no"),
    (('"runs/*/experiment.toml"', '"runs/a/missing.toml"'), r"'runs/a/missing\.toml': no such"),
    (("[campaign]", "[campaign]\nseed = -1"), r"seed = -1: must be an integer ≥ 0"),
    (("[campaign]", '[campaign]\nx_field = "colour"'), r"x_field = 'colour': not a field"),
    (("min_drop_Pa = 42.0", "min_drop_Pa = -1.0"), r"campaign\.toml: \[processing\]\.jumps.*"
                                                   r"min_drop_Pa"),
    (("overrides.b.", "overrides.c."), r"\[overrides\] 'c' is not an experiment of the "
                                       r"campaign; allowed: a, b"),
    (('name = "beads"', 'name = "no spaces"'), r"name = 'no spaces': must be"),
    (('experiments = ["runs/*/experiment.toml"]', "experiments = []"),
     r"experiments = \[\]: must be a non-empty list"),
    (("[campaign]", "[campaign]\nsplit = 1"), r"split = 1: must be true or false"),
    (("[campaign]", "[campaign]\nsplit_min_s = -1.0"),
     r"split_min_s = -1\.0: must be a number of seconds ≥ 0 \(inf: never\)"),
    (("[campaign]", "[campaign]\nsplit_min_s = nan"), r"split_min_s = nan: must be"),
    (("[campaign]", "[campaign]\nsplit_block_s = 0.0"),
     r"split_block_s = 0\.0: must be a finite number of seconds > 0"),
    (("[campaign]", "[campaign]\nsplit_block_s = inf"), r"split_block_s = inf: must be"),
])
def test_bad_campaign_files_are_one_line_errors(root, change, match):
    with pytest.raises((AeprocError, FileNotFoundError), match=match):
        _load(root, GOOD.replace(*change))


def test_split_keys_default_and_read(root):
    c = _load(root, GOOD)
    assert (c.split, c.split_min_s, c.split_block_s) == (True, 600.0, 10.0)
    c = _load(root, GOOD.replace("[campaign]", "[campaign]\nsplit = false\nsplit_min_s = inf\n"
                                               "split_block_s = 2"))
    assert (c.split, c.split_min_s, c.split_block_s) == (False, float("inf"), 2.0)


def test_split_threshold_follows_the_worker_count():
    # fewer experiments than workers: records of two blocks are split (cores would idle)
    from aeproc.campaign.engine import _split_specs
    from aeproc.campaign.tasks import TaskSpec

    spec = TaskSpec(name="a", toml="a.toml", processing={}, seed=0, out_dir=".", report=False,
                    key="k", fields={})
    assert _split_specs([spec], None, 4) == [spec]  # split = false: never
    (one,) = _split_specs([spec], (600.0, 10.0), 2)
    assert (one.split_min_s, one.split_block_s) == (20.0, 10.0)
    many = _split_specs([spec] * 3, (600.0, 10.0), 2)
    assert {s.split_min_s for s in many} == {600.0}


def test_duplicate_experiment_names_are_refused(root, tmp_path):
    dup = tmp_path / "copy.toml"
    dup.write_text((root / "runs" / "a" / "experiment.toml").read_text(encoding="utf-8")
                   .replace('file = "', f'file = "{root / "runs" / "a"}/'), encoding="utf-8")
    text = GOOD.replace('"runs/*/experiment.toml"', f'"runs/*/experiment.toml", "{dup}"')
    with pytest.raises(AeprocError, match=r"both named 'a'; names must be unique"):
        _load(root, text)


@pytest.mark.slow  # the command line's imports: a few seconds on a loaded machine
def test_cli_bad_campaign_exits_2_with_one_line(root, tmp_path, capsys):
    (root / "bad.toml").write_text(GOOD.replace("[campaign]", "[campaign]\nseed = 1.5"),
                                   encoding="utf-8")
    assert main(["campaign", str(root / "bad.toml"), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert "seed = 1.5: must be an integer ≥ 0" in err
    assert not (tmp_path / "out" / "experiments").exists()  # refused before any work


@pytest.mark.parametrize(("kw", "match"), [
    ({"workers": 0}, r"workers = 0: must be an integer ≥ 1"),
    ({"workers": 1.5}, r"workers = 1\.5: must be an integer ≥ 1"),
    ({"scheduler": 8786}, r"scheduler = 8786: must be an address"),
])
def test_bad_cluster_options_fail_before_any_work(root, tmp_path, kw, match):
    from aeproc.campaign.engine import run_campaign

    (root / "campaign.toml").write_text(GOOD, encoding="utf-8")
    with pytest.raises(AeprocError, match=match):
        run_campaign(root / "campaign.toml", tmp_path / "out", **kw)
    assert not (tmp_path / "out").exists()
