"""Campaigns on dask.distributed: serial-equal catalogs, resume, kill + restart, failures.

One 2-worker LocalCluster (conftest.py) serves the session; the experiments are the small
stick-slip recordings of tests/aeproc/_experiment_fixture.py (6 s each), so a task takes ~1-2 s.
The independent truth of the catalog tests is :func:`aeproc.pipeline.process` run here,
serially, in this process, on the same experiment files and settings.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import tomli_w

from aeproc.campaign.config import Campaign
from aeproc.campaign.engine import run_campaign
from aeproc.campaign.tasks import MANIFEST, partition_path
from aeproc.detection import catalog
from aeproc.pipeline import process
from tests.aeproc._experiment_fixture import make_experiment

pytestmark = pytest.mark.slow  # a cluster start and a few pipeline runs: ~1 min in all

NAMES = ("glass-30kPa", "glass-45kPa", "glass-60kPa")
#: Small stacks and no goodness-of-fit bootstrap: the tasks stay ~1 s, the code paths the same.
CAMPAIGN = """
[campaign]
name = "beads"
experiments = ["runs/*/experiment.toml"]
experiment_reports = false

[processing.stacks]
n_boot = 20
n_null = 20
[processing.statistics]
gof_boot = 0

[overrides."glass-60kPa".processing.jumps]
min_drop_Pa = 150.0
[overrides."glass-30kPa"]
fields = {grain_size_m = 1e-3, material = "glass"}
"""



def _make(root: Path, names=NAMES, text=CAMPAIGN) -> Path:
    for i, name in enumerate(names):
        truth = make_experiment(root / "runs" / name, np.random.default_rng(100 + i),
                                duration_s=6.0)
        doc = tomllib.loads(truth.toml.read_text(encoding="utf-8"))
        doc["experiment"].update(name=name, normal_stress_Pa=30e3 + 15e3 * i)
        truth.toml.write_text(tomli_w.dumps(doc), encoding="utf-8")
    (root / "campaign.toml").write_text(text, encoding="utf-8")
    return root / "campaign.toml"


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory) -> Path:
    return _make(tmp_path_factory.mktemp("campaign"))


@pytest.fixture(scope="module")
def reference(campaign_file, client, tmp_path_factory):
    """An uninterrupted campaign run on the cluster, and its output folder."""
    out = tmp_path_factory.mktemp("reference")
    return run_campaign(campaign_file, out, scheduler=client), out


def _frame(df: pd.DataFrame) -> pd.DataFrame:
    out = df.reset_index(drop=True)
    out.attrs = {}
    return out


def test_campaign_catalogs_equal_serial_processing_bit_for_bit(campaign_file, reference):
    result, out = reference
    assert result.ran == list(NAMES)
    assert not result.failed
    assert not result.skipped
    camp = Campaign.load(campaign_file)
    for exp in camp.experiments:
        serial = process(exp.toml, settings=exp.processing, rng=camp.seed)
        folder = out / "experiments" / exp.name
        for role, cat in serial.catalogs.items():
            # exact: the same code on the same samples; a worker must not change one bit
            pd.testing.assert_frame_equal(_frame(catalog.load(folder / f"catalog_{role}.parquet")),
                                          _frame(cat), check_exact=True)
        part = pq.read_table(partition_path(out, exp.name)).to_pandas()
        both = pd.concat([_frame(serial.catalogs[r]) for r in ("lf", "hf")], ignore_index=True)
        pd.testing.assert_frame_equal(part, both, check_exact=True)
        row = result.summary.set_index("name").loc[exp.name]
        # the summary counts what the serial run found (independent of the summary code)
        assert row["n_hits_hf"] == len(serial.catalogs["hf"])
        assert row["n_jumps"] == len(serial.jumps)
        assert row["normal_stress_Pa"] == exp.fields["normal_stress_Pa"]
    # the override reached its experiment only, and the campaign catalog reads as one table
    by_name = {e.name: e for e in camp.experiments}
    assert by_name["glass-60kPa"].processing.jumps.min_drop_Pa == 150.0
    assert by_name["glass-45kPa"].processing.jumps.min_drop_Pa != 150.0
    assert result.summary.set_index("name").loc["glass-30kPa", "grain_size_m"] == 1e-3
    whole = pq.read_table(out / "catalog").to_pandas()
    assert sorted(whole["experiment"].astype(str).unique()) == sorted(NAMES)
    assert (out / "summary.csv").is_file()
    assert (out / "campaign.html").is_file()


def test_rerun_skips_done_and_redoes_what_changed(campaign_file, reference, client):
    _, out = reference
    again = run_campaign(campaign_file, out, scheduler=client)
    assert again.skipped == list(NAMES)
    assert not again.ran
    assert not again.failed
    # touching the experiment file without changing it: keyed by content, still done
    toml = campaign_file.parent / "runs" / NAMES[1] / "experiment.toml"
    os.utime(toml, ns=(time.time_ns(), time.time_ns() + 10**9))
    assert not run_campaign(campaign_file, out, scheduler=client).ran
    # a recording with a new modification time: redone (keyed by size and time)
    rec = campaign_file.parent / "runs" / NAMES[1] / "piezo.mseed"
    st = rec.stat()
    os.utime(rec, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    redo = run_campaign(campaign_file, out, scheduler=client)
    assert redo.ran == [NAMES[1]]
    assert len(redo.skipped) == 2
    # changed settings of one experiment: only it is redone
    changed = campaign_file.with_name("changed.toml")
    changed.write_text(CAMPAIGN.replace("min_drop_Pa = 150.0", "min_drop_Pa = 160.0"),
                       encoding="utf-8")
    redo = run_campaign(changed, out, scheduler=client)
    assert redo.ran == ["glass-60kPa"]
    assert sorted(redo.skipped) == sorted(NAMES[:2])
    man = json.loads((out / "experiments" / "glass-60kPa" / MANIFEST).read_text())
    assert all((out / f).is_file() for f in man["files"])
    # and back: the reference folder holds the campaign's own results again
    assert run_campaign(campaign_file, out, scheduler=client).ran == ["glass-60kPa"]


_KILLED = """
import sys
from aeproc.campaign.engine import run_campaign
if __name__ == "__main__":
    run_campaign(sys.argv[1], sys.argv[2], scheduler=sys.argv[3], progress=False)
"""


def test_killed_campaign_restarts_to_identical_outputs(campaign_file, reference, client,
                                                       tmp_path):
    _, ref = reference
    out = tmp_path / "out"
    script = tmp_path / "run.py"
    script.write_text(_KILLED, encoding="utf-8")
    # the client alone is killed: the module's workers may still be running its tasks
    proc = subprocess.Popen([sys.executable, str(script), str(campaign_file), str(out),
                             client.scheduler.address], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    manifests = [out / "experiments" / n / MANIFEST for n in NAMES]
    try:
        deadline = time.monotonic() + 120
        while not any(m.exists() for m in manifests) and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:  # SIGKILL of the client, mid-way
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    done = [m.exists() for m in manifests]
    assert any(done), "the campaign never finished an experiment within 120 s"
    assert not all(done), "the kill came after the end: nothing was interrupted"
    result = run_campaign(campaign_file, out, scheduler=client)
    # a task of the dead client may still have finished on a worker after the kill: at
    # least the experiments done at the kill are skipped, and every one is done once
    assert len(result.skipped) >= sum(done)
    assert not result.failed
    assert sorted(result.ran + result.skipped) == sorted(NAMES)
    for name in NAMES:  # the campaign catalog, byte for byte, and each experiment's catalogs
        assert partition_path(out, name).read_bytes() == partition_path(ref, name).read_bytes()
        for role in ("lf", "hf"):
            f = Path("experiments") / name / f"catalog_{role}.parquet"
            pd.testing.assert_frame_equal(catalog.load(out / f), catalog.load(ref / f),
                                          check_exact=True)


def test_one_broken_experiment_fails_alone(tmp_path, client):
    camp = _make(tmp_path, names=("good", "broken"), text=CAMPAIGN.split("[overrides")[0])
    (tmp_path / "runs" / "broken" / "piezo.mseed").write_bytes(b"not a MiniSEED record\n" * 40)
    result = run_campaign(camp, tmp_path / "out", scheduler=client)
    assert result.ran == ["good"]
    assert list(result.failed) == ["broken"]
    assert "\n" not in result.failed["broken"]
    assert result.failed["broken"]
    assert list(result.summary["name"]) == ["good"]
    assert not (tmp_path / "out" / "experiments" / "broken" / MANIFEST).exists()
    assert "broken" in result.text()
    assert "1 failed" in result.text()


def test_cli_runs_a_campaign_on_a_scheduler_address(campaign_file, reference, client, capsys):
    from aeproc.cli import main

    _, out = reference
    code = main(["campaign", str(campaign_file), "-o", str(out), "--scheduler",
                 client.scheduler.address])
    assert code == 0
    assert "0 ran, 3 skipped (done), 0 failed" in capsys.readouterr().out


#: One experiment on the 2-worker cluster (fewer experiments than workers): its 6 s
#: records (two blocks or more of 1 s) are detected across the cluster.
SPLIT = CAMPAIGN.split("[overrides")[0].replace("experiment_reports = false",
                                                "experiment_reports = false\nsplit_block_s = 1.0")


def test_a_long_record_split_across_the_cluster_gives_identical_outputs(tmp_path, client):
    camp = _make(tmp_path, names=("glass-30kPa",), text=SPLIT)
    split = run_campaign(camp, tmp_path / "split", scheduler=client)
    camp.write_text(SPLIT.replace("split_block_s = 1.0", "split = false"), encoding="utf-8")
    whole = run_campaign(camp, tmp_path / "whole", scheduler=client)
    assert split.ran == ["glass-30kPa"]
    assert whole.ran == ["glass-30kPa"]
    a, b = (tmp_path / o / "experiments" / "glass-30kPa" for o in ("split", "whole"))
    # the split really ran, and the settings file says so in one comment line per role;
    # every other line (settings, seed, command line, thresholds) is the unsplit run's,
    # character for character, but the time of the run in the first line
    text_a, text_b = ((f / "settings.toml").read_text(encoding="utf-8") for f in (a, b))
    lines_a, lines_b = text_a.splitlines(), text_b.splitlines()
    said = [ln for ln in lines_a if "detected with these settings across the cluster" in ln]
    assert [ln.split()[1] for ln in said] == ["hf", "lf"]
    assert all("blocks of about 1.0 s" in ln for ln in said)
    rest = [ln for ln in lines_a if ln not in said]
    assert rest[1:] == lines_b[1:]
    assert rest[0].split(", run ")[0] == lines_b[0].split(", run ")[0]
    assert "supplied" not in text_a
    for role in ("lf", "hf"):
        # exact: detect_split's catalog is serial detect's, bit for bit (no tolerance)
        ca, cb = (catalog.load(f / f"catalog_{role}.parquet") for f in (a, b))
        pd.testing.assert_frame_equal(ca, cb, check_exact=True)
        assert len(cb) >= (10 if role == "hf" else 1)  # hits to compare (LF: few)
    pd.testing.assert_frame_equal(pq.read_table(partition_path(tmp_path / "split", "glass-30kPa"))
                                  .to_pandas(),
                                  pq.read_table(partition_path(tmp_path / "whole", "glass-30kPa"))
                                  .to_pandas(), check_exact=True)
    # every number of the summary row (exponents, b-values, stacks, p-value): equal
    row_a, row_b = (json.loads((f / "summary.json").read_text(encoding="utf-8")) for f in (a, b))
    assert json.dumps(row_a, sort_keys=True) == json.dumps(row_b, sort_keys=True)


def test_record_split_leaves_the_settings_of_an_unsplit_run(tmp_path):
    # without a cluster: process() detecting (the reference) against process() handed the
    # same catalogs (detected here with the experiment's effective settings) and then
    # record_split. Every derived setting the report shows (all but the TOML tables,
    # which are the same object's) must be the reference's, the record of the split
    # aside; settings.toml too, but for the split's comment lines and the time of the run.
    from obspy import Stream

    from aeproc.campaign.tasks import record_split
    from aeproc.detection.detector import detect
    from aeproc.io.experiment import Experiment
    from aeproc.pipeline import resolve_settings

    truth = make_experiment(tmp_path / "e", np.random.default_rng(7), duration_s=6.0)
    exp = Experiment.load(truth.toml)
    detection = resolve_settings(exp).detection
    stream = exp.read_stream()
    cats = {role: detect(Stream([t for t in stream
                                 if (t.stats.get("aeproc") or {}).get("role") == role]),
                         detection[role], roles=(role,),
                         displacement_rate_m_per_s=exp.displacement_rate_m_per_s)
            for role in ("lf", "hf")}
    ref = process(truth.toml, steps=["detect"], rng=1, command_line=["x"])
    got = process(truth.toml, steps=["detect"], rng=1, command_line=["x"], catalogs=cats)
    assert "catalogs_supplied" in got.settings  # what record_split has to undo
    for role in cats:
        record_split(got, role, detection[role], block_s=10.0)
    lines = got.settings_toml().splitlines()
    said = [ln for ln in lines if "detected with these settings across the cluster" in ln]
    assert [ln.split()[1] for ln in said] == ["hf", "lf"]
    assert [ln for ln in lines if ln not in said][1:] == ref.settings_toml().splitlines()[1:]
    record = {r: {"engine": "aeproc.campaign.split.detect_split", "block_s": 10.0}
              for r in ("lf", "hf")}
    assert got.settings.pop("detected_split") == record
    assert got.provenance.pop("detected_split") == record
    assert "catalogs_supplied" not in got.provenance
    assert json.dumps(got.settings, sort_keys=True, default=str) == json.dumps(
        ref.settings, sort_keys=True, default=str)
