"""Ensembles on the campaign engine: worker-count independence, resume, aggregates, theory.

One 2-worker LocalCluster (processes, conftest.py) serves the session; the "1 worker" cluster is an
in-process one (threads), cheap to start. The independent truths: ``simulate`` called here
with ``SeedSequence(base).spawn(n)[i]`` (the documented seeds), numpy-free sums for the
aggregates, and the renewal-theory predictions of models/shear_zone/renewal.py.
"""

from __future__ import annotations

import logging
import math
import os

import numpy as np
import pandas as pd
import pytest

from aeproc.campaign.ensemble import Ensemble, load_run, run_ensemble, run_one, run_specs
from aeproc.core.errors import AeprocError

#: Small bundles, two parameter points, 8 seeds: 16 runs of ~5 ms each (warm).
FBM = {"kind": "fbm", "name": "fbm-m", "seeds": 8, "base_seed": 7,
       "fbm": {"N": 400, "eps_max": 4.0, "strain_points": 41, "energy_window": [2.0, 4.0]},
       "grid": {"m": [2.0, 3.0]}}



@pytest.fixture(scope="module")
def ensemble():
    return Ensemble.from_dict(FBM)


@pytest.fixture(scope="module")
def two_workers(client, ensemble, tmp_path_factory):
    out = tmp_path_factory.mktemp("two")
    return out, run_ensemble(ensemble, out, scheduler=client)


def _runs(ensemble, out):
    return [load_run(s["path"]) for s in run_specs(ensemble, out)]


def test_identical_at_one_and_two_workers_and_to_a_serial_loop(two_workers, ensemble,
                                                               tmp_path):
    from distributed import Client, LocalCluster

    from models.shear_zone.fbm import simulate

    out2, res2 = two_workers
    assert not res2.failed
    assert len(res2.ran) == 16
    out1 = tmp_path / "one"
    # in-process clusters host an HTTP server even without a dashboard: a free port (":0")
    # instead of 8787, which the module's cluster may hold
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0", silence_logs=logging.ERROR) as cl, \
            Client(cl) as c:
        res1 = run_ensemble(ensemble, out1, scheduler=c)
    # the independent serial loop: simulate with the documented per-run seeds
    children = np.random.SeedSequence(7).spawn(8)
    grid = np.linspace(0.0, 4.0, 41)
    runs1, runs2 = _runs(ensemble, out1), _runs(ensemble, out2)
    for k, (point, i) in enumerate((p, i) for p in ensemble.points() for i in range(8)):
        res = simulate(400, m=point["m"], lam=1.0, eps_max=4.0,
                       rng=np.random.default_rng(children[i]))
        ev = res.events[(res.events["strain"] > 2.0) & (res.events["strain"] <= 4.0)]
        for runs in (runs1, runs2):  # bit for bit: exact equality, no tolerance
            assert np.array_equal(runs[k]["stress_per_fiber"], res.stress_per_fiber(grid))
            assert np.array_equal(runs[k]["energy"], ev["energy"])
    for name, df in res2.tables.items():
        pd.testing.assert_frame_equal(df, res1.tables[name], check_exact=True)


def test_rerun_skips_every_run_and_redoes_only_a_missing_one(two_workers, ensemble, client):
    out, first = two_workers
    before = {p: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}
    again = run_ensemble(ensemble, out, scheduler=client)
    assert again.ran == []
    assert len(again.skipped) == 16
    assert not again.failed
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").iterdir()} == before
    victim = run_specs(ensemble, out)[5]
    os.remove(victim["path"])
    third = run_ensemble(ensemble, out, scheduler=client)
    assert third.ran == [victim["key"]]
    assert len(third.skipped) == 15
    for name, df in first.tables.items():  # the redone run is the same run
        pd.testing.assert_frame_equal(df, third.tables[name], check_exact=True)


def test_aggregate_mean_std_band_equal_plain_sums(two_workers, ensemble):
    out, res = two_workers
    runs = _runs(ensemble, out)
    stress = res.tables["stress"]
    for ip in range(2):
        rows = stress[stress["point_id"] == ip]
        S = [r["stress_per_fiber"] for r in runs[8 * ip: 8 * ip + 8]]
        for j in range(0, 41, 5):
            x = sorted(float(s[j]) for s in S)
            mean = sum(x) / 8
            std = math.sqrt(sum((v - mean) ** 2 for v in x) / 7)
            # 5 %: linear interpolation between order statistics at rank 0.05·7 = 0.35
            p05 = x[0] + 0.35 * (x[1] - x[0])
            p95 = x[6] + 0.65 * (x[7] - x[6])
            row = rows.iloc[j]
            # 1e-12 relative: round-off of 8-term sums in another order (values ~0.5)
            assert row["mean"] == pytest.approx(mean, rel=1e-12, abs=1e-15)
            assert row["std"] == pytest.approx(std, rel=1e-9, abs=1e-15)  # 1e-9: cancellation
            assert row["p05"] == pytest.approx(p05, rel=1e-12, abs=1e-15)
            assert row["p95"] == pytest.approx(p95, rel=1e-12, abs=1e-15)
        energies = np.concatenate([r["energy"] for r in runs[8 * ip: 8 * ip + 8]])
        e = res.tables["energy"].iloc[ip]
        assert e["n_events"] == energies.size
        # 1e-12: a sum of ~7000 logs in another order
        assert e["log_energy_mean"] == pytest.approx(
            sum(math.log(v) for v in energies) / energies.size, rel=1e-12)


def test_fbm_ensemble_against_renewal_theory(two_workers):
    _, res = two_workers
    e = res.tables["energy"]
    # the mean log-energy of the breaks in the window within 3 of its bootstrap standard
    # errors (over runs) of the renewal value (3 σ: two-sided false alarm 0.3 %; the seeds
    # are fixed, so the test is deterministic); the se is itself meaningful: < 0.05
    z = (e["log_energy_mean"] - e["theory_log_energy_mean"]) / e["log_energy_mean_se"]
    assert (z.abs() < 3).all(), z
    assert (e["log_energy_mean_se"] < 0.05).all()
    # the two Weibull moduli are told apart: their predictions differ by many se
    assert abs(np.diff(e["theory_log_energy_mean"])[0]) > 8 * e["log_energy_mean_se"].max()
    s = res.tables["stress"]
    s = s[s["strain"] > 0]
    # the ensemble mean stress is unbiased for the renewal mean at any N (independent
    # fibers): within 4.5 standard errors theory_std/√8 at each of 40 strains (4.5 σ:
    # Bonferroni over 40 points × 2 parameter points at a 1e-4 family-wise level)
    zs = (s["mean"] - s["theory_mean"]) / (s["theory_std"] / math.sqrt(8))
    assert (zs.abs() < 4.5).all(), zs.abs().max()
    # run-to-run spread against E·std(A)/√N: 8 runs give a std's relative error ~1/√14
    # = 27 % at one strain; the median over the (correlated) strain grid within 25 %
    ratio = (s["std"] / s["theory_std"]).median()
    assert 0.75 < ratio < 1.25, ratio


def test_a_failed_run_is_reported_and_the_others_finish(ensemble, tmp_path):
    from distributed import Client, LocalCluster

    out = tmp_path / "fail"
    victim = run_specs(ensemble, out)[3]
    os.makedirs(victim["path"])  # a folder where the run's file goes: the rename fails
    # in-process clusters host an HTTP server even without a dashboard: a free port (":0")
    # instead of 8787, which the module's cluster may hold
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0", silence_logs=logging.ERROR) as cl, \
            Client(cl) as c:
        res = run_ensemble(ensemble, out, scheduler=c)
    assert list(res.failed) == [victim["key"]]
    assert len(res.ran) == 15
    assert "\n" not in res.failed[victim["key"]]
    n_runs = res.tables["stress"].groupby("point_id")["n_runs"].first()
    assert n_runs.tolist() == [7, 8]  # the point of the failed run aggregates the other 7


def _bad(**changes):
    raw = {**FBM, **changes}
    return {k: v for k, v in raw.items() if v is not None}


@pytest.mark.parametrize(("raw", "match"), [
    (_bad(kind="dem"), r"kind = 'dem': must be one of 'fbm', 'scene'"),
    (_bad(kind=None), r"no kind: must be 'fbm' or 'scene'"),
    (_bad(seeds=0), r"seeds = 0: must be an integer > 0"),
    (_bad(seeds=2.5), r"seeds = 2.5: must be an integer"),
    (_bad(base_seed="x"), r"base_seed = 'x': must be an integer"),
    (_bad(grid={"m": []}), r"grid.m = \[\]: must be a non-empty list"),
    (_bad(grid={"nope": [1]}), r"grid key 'nope': unknown; allowed: N, m"),
    (_bad(grid={"m": [2.0, -1.0]}), r"point \{\"m\": -1.0\}: m = -1.0: must be a finite "
                                    r"number > 0"),
    (_bad(fbm={"N": 0}), r"N = 0: must be an integer > 0"),
    (_bad(fbm={"energy_window": [3.0, 9.0]}), r"energy_window = \[3.0, 9.0\]: must be \[a, b\]"
                                              r" with 0 ≤ a < b ≤ eps_max"),
    (_bad(fbm={"rule": "top"}), r"rule = 'top': must be one of 'quantile', 'range'"),
    (_bad(fbm={"lamda": 1.0}), r"key 'lamda': unknown; allowed: N, m, lam"),
    (_bad(scene={"preset": "x"}), r"\[ensemble.scene\] given for kind = 'fbm'"),
    (_bad(extra=1), r"\[ensemble\] key 'extra': unknown"),
    ({"kind": "scene", "scene": {"preset": "glass-9mm"}},
     r"preset = 'glass-9mm': must be one of glass-1mm-30kPa"),
    ({"kind": "scene", "scene": {}}, r"give exactly one of them"),
    ({"kind": "scene", "scene": {"preset": "glass-4mm-60kPa"},
      "grid": {"load.normal_stress_Pa": [-5.0]}}, r"point .*normal_stress_Pa"),
])
def test_bad_ensemble_tables_give_one_line_errors(raw, match):
    with pytest.raises(AeprocError, match=match) as info:
        Ensemble.from_dict(raw, origin="ens.toml")
    msg = str(info.value)
    assert msg.startswith("ens.toml")
    assert "\n" not in msg


def test_the_toml_file_is_read_and_a_bad_one_named(tmp_path):
    import tomli_w

    good = tmp_path / "ensemble.toml"
    good.write_text(tomli_w.dumps({"ensemble": FBM}), encoding="utf-8")
    assert Ensemble.load(good) == Ensemble.from_dict(FBM)
    bad = tmp_path / "bad.toml"
    bad.write_text("[ensemble]\nkind = 'fbm'\nseeds = -3\n", encoding="utf-8")
    with pytest.raises(AeprocError, match=r"bad.toml: seeds = -3: must be an integer > 0"):
        Ensemble.load(bad)
    (tmp_path / "empty.toml").write_text("x = 1\n", encoding="utf-8")
    with pytest.raises(AeprocError, match=r"no \[ensemble\] table"):
        Ensemble.load(tmp_path / "empty.toml")


@pytest.mark.slow  # the first synth in a process compiles its kernels (~6 s)
def test_scene_ensemble_completeness_and_attenuation(tmp_path):
    # 0.5 s of a preset's PZT record, shared collision templates: amplitude ∝ √(received
    # energy), so the amplitude threshold is a received-energy one, as attenuation.py assumes
    e = Ensemble.from_dict({"kind": "scene", "seeds": 2, "scene": {
        "preset": "glass-4mm-60kPa", "amplitude_bins": 6, "changes": {
            "scene": {"duration_s": 0.5, "channels": ["hf"]},
            "excitation": {"collision_fraction": 1.0},
            "synthesis": {"max_template_s": 5e-3, "templates": "shared"},
            "sensors": {"PZT": {"fs_Hz": 500e3, "noise_rms_V": 1e-4}}}}})
    specs = run_specs(e, tmp_path)
    assert all(run_one(s)["status"] == "ran" for s in specs)
    from aeproc.campaign.ensemble import aggregate

    tabs = aggregate(e, specs)
    c = tabs["completeness"]
    thr = 6e-3  # the preset's PZT threshold_V
    # isolated sources (no other waveform within their span and the HDT) whose true peak is
    # below half the threshold are never detected (noise 1e-4 V: the peak + noise stays
    # 30 σ short); above twice the threshold every isolated one is
    low = c[c["amplitude_hi_V"] < 0.5 * thr]
    assert (low["n_isolated_detected"] == 0).all()
    high = c[c["amplitude_lo_V"] > 2 * thr]
    assert high["n_isolated"].sum() > 20  # the check has something to check
    assert (high["n_isolated_detected"] == high["n_isolated"]).all()
    # all sources, overlapping ones included: ≥ 90 % above twice the threshold (measured
    # 96-99 %: a source that starts inside a louder one's hit is not a new hit)
    assert high["n_detected"].sum() >= 0.9 * high["n_true"].sum()
    d = tabs["detection"].iloc[0]
    # detected fraction against the attenuation prediction (lattice, Eq. 12): binomial
    # error of ~180 sources is 0.03; 0.1 allows the overlapping events it does not model
    assert abs(d["detected_fraction"] - d["theory_detected_fraction"]) < 0.1
