"""End-to-end tests of aeproc.pipeline.process on a synthetic stick-slip experiment on disk."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from aeproc.pipeline import process, rms_envelope
from tests.aeproc._experiment_fixture import FS_FORCE, RATE, make_experiment

FAST = {"n_boot": 200, "n_null": 200, "rng": 5}  # bands/nulls coarser than the defaults: speed


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    return make_experiment(tmp_path_factory.mktemp("exp"), np.random.default_rng(11))


@pytest.fixture(scope="module")
def results(truth):
    return process(truth.toml, **FAST)


def test_process_recovers_the_injected_truth(truth, results):
    r = results
    assert r.skipped == {}
    # jumps: every injected one, onset within 2 force samples (1.2 ms), sizes within 5 %
    t = r.jumps["time_s"].to_numpy()
    assert t.size == truth.jump_s.size
    assert np.abs(t - truth.jump_s).max() < 2 / FS_FORCE
    np.testing.assert_allclose(r.jumps["drop_Pa"], truth.drops_Pa, rtol=0.05)
    # one LF hit per burst, HF hits: every burst (5 ms apart, ≥ 20 mV vs a 6 mV threshold)
    assert len(r.catalogs["lf"]) == truth.lf_s.size
    assert len(r.catalogs["hf"]) == truth.hf_s.size
    # mean stress jump: the stacked drop is the mean injected drop (5 %: noise and levels)
    s = r.stacks["stress"]
    drop = s.mean[s.axis < 0][-1] - s.mean[s.axis > 0][0]
    assert drop == pytest.approx(truth.drops_Pa.mean(), rel=0.05)
    # LF events coincide with jumps; the HF precursor is significant
    c = r.coincidence
    assert c.fraction == 1.0
    assert c.p_value < 1e-6
    assert r.significance["hf_counts"].p_value < 0.01
    # the pre-jump window [-before/4, 0) holds the precursor rate bg + pre (1 s of 8/s)
    g = r.significance["hf_counts"]
    width_s = np.diff(r.stacks["hf_counts"].edges).mean() / RATE
    expected = (truth.hf_background_per_s + truth.hf_precursor_per_s) * width_s
    assert g.observed == pytest.approx(expected, rel=0.35)  # 35 %: ~100 Poisson events
    # spectra: the injected resonances are the most prominent peaks, within one bin
    for role, f0 in (("lf", 5e3), ("hf", 40e3)):
        pk = r.peaks[role].sort_values("prominence_dB").iloc[-1]
        df = np.diff(r.spectra[role].freqs_Hz)[0]
        assert abs(pk["frequency_Hz"] - f0) <= df
    assert {"stress", "lf_counts", "lf_energy", "hf_counts", "hf_energy", "hf_rms"} <= set(
        r.stacks)
    assert r.stats["hf"]["alpha"] > 1


def test_provenance_hashes_every_input(truth, results):
    got = {i["path"]: i["sha256"] for i in results.provenance["inputs"]}
    for f in truth.files:
        assert got[str(f.resolve())] == hashlib.sha256(f.read_bytes()).hexdigest()
    assert results.provenance["settings"]["min_drop_Pa"] == 30.0


def test_no_force_channel_and_uncalibrated_force_are_skipped_with_reasons(tmp_path):
    t = make_experiment(tmp_path / "a", np.random.default_rng(1), duration_s=12.0,
                        with_force=False)
    r = process(t.toml, **FAST)
    assert "no channel with role 'force'" in r.skipped["jumps"]
    assert "no stress jumps" in r.skipped["stacks"]
    assert len(r.catalogs["hf"]) > 0  # what does not need the force is still computed
    assert "hf" in r.spectra
    t = make_experiment(tmp_path / "b", np.random.default_rng(1), duration_s=12.0,
                        calibrated=False)
    r = process(t.toml, **FAST)
    assert "calibration" in r.skipped["jumps"]
    assert r.jumps is None


def test_no_jumps_empty_catalog_and_long_window_are_skipped(truth):
    r = process(truth.toml, min_drop_Pa=1e6, steps=("detect", "jumps", "stacks"), **FAST)
    assert "no stress jump with a drop ≥ min_drop_Pa=1e+06" in r.skipped["jumps"]
    assert "stacks" in r.skipped
    r = process(truth.toml, detect_options={"hf": {"threshold_V": 50.0}},
                steps=("detect", "spectra", "jumps", "stacks", "stats"), **FAST)
    assert "HF catalog is empty" in r.skipped["catalog:hf"]
    assert "spectra:hf" in r.skipped
    assert "stack:hf" in r.skipped
    assert "lf_counts" in r.stacks  # LF stacks unaffected
    r = process(truth.toml, stack_before=1.0, stack_after=1.0, steps=("detect", "jumps",
                                                                        "stacks"), **FAST)
    assert "longer than the record span" in r.skipped["stack:stress"]


def test_rms_envelope_matches_a_naive_loop(rng):
    from obspy import Trace

    x = rng.normal(size=10_007)
    env = rms_envelope(Trace(x, header={"sampling_rate": 1000.0}), window_s=0.01)
    naive = [np.sqrt(np.mean(x[i * 10 : (i + 1) * 10] ** 2)) for i in range(1000)]
    np.testing.assert_allclose(env.data, naive, rtol=1e-12)  # round-off of a 10-term sum
    assert env.stats.sampling_rate == 100.0
    # centre of window 0: samples 0..9 at 1 kHz -> 4.5 ms, exact in integer ns
    assert env.stats.starttime.ns == 4_500_000


def test_energy_statistics_passes_xmin_candidates_to_the_fit(monkeypatch):
    # The report's statistics step uses the settings' xmin_candidates: its fit must be the
    # library fit with that many candidates (exact equality: the same computation), and the
    # value must reach fit_power_law (a spy records the keyword of every call).
    from aeproc.analysis import stats
    from aeproc.pipeline import energy_statistics

    rng = np.random.default_rng(5)
    x = np.r_[rng.uniform(0.2, 1.0, 600), 1 + rng.pareto(1.5, 600)]  # body + power law
    seen, fit = [], stats.fit_power_law
    monkeypatch.setattr(stats, "fit_power_law",
                        lambda *a, **kw: seen.append(kw["xmin_candidates"]) or fit(*a, **kw))
    for k in (None, 3, 40):
        got = energy_statistics(x, xmin_candidates=k)
        ref = fit(x, min_tail=50, xmin_candidates=k)
        assert (got["alpha"], got["xmin"], got["n_tail"]) == (ref.alpha, ref.xmin, ref.n_tail)
    assert seen == [None, 3, 40]


def test_energy_statistics_bootstrap_p_value_is_set_by_gof_boot():
    # The goodness-of-fit p-value is the fraction of bootstrap refits whose KS distance
    # reaches the data's: with gof_boot = 40 it must be a multiple of 1/40; with 0, NaN.
    from aeproc.pipeline import energy_statistics

    x = 1e-7 * (1 + np.random.default_rng(2).pareto(1.5, 400))  # a true power law, α = 2.5
    off = energy_statistics(x)
    assert np.isnan(off["p_value"])
    on = energy_statistics(x, n_boot=40, rng=np.random.default_rng(3))
    assert on["p_value"] * 40 == pytest.approx(round(on["p_value"] * 40), abs=1e-9)
    # the sample is a power law: p < 0.05 has probability 0.05 (a fixed seed: deterministic)
    assert on["p_value"] > 0.05
    # α within 3 standard errors of the truth 2.5 (the MLE's SE, stated by the fit itself)
    assert abs(on["alpha"] - 2.5) < 3 * on["alpha_se"]
