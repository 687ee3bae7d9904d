"""Burst-free noise levels, the noise track and the threshold that follows it
(``noise_window_s``), against synthetic records whose noise and bursts we generate."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from obspy import Trace

from aeproc.core.errors import AeprocError
from aeproc.detection.detector import detect
from aeproc.detection.hits import threshold_hits
from aeproc.detection.noise import burst_free_sigma, noise_sigma, noise_track
from aeproc.settings import Detection, HitDefinition

_BENCH = Path(__file__).resolve().parents[3] / "benchmarks" / "bench_dense.py"
FS = 1e6


@pytest.fixture(scope="module")
def dense():
    """A 1.5 s dense record (≈ 370 bursts, SNR 2–200) and its truth."""
    spec = importlib.util.spec_from_file_location("bench_dense", _BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    x, truth = mod.dense_record(1_500_000, np.random.default_rng(7), chunk=1 << 19)
    return mod, x, truth


@pytest.fixture(scope="module")
def doubling():
    """2 s at 1 MHz whose noise doubles half-way (0.1 → 0.2 mV), a burst every ~8 ms.

    Each burst has a peak SNR of 10–100 against the noise where it is; truth: the onsets
    and each burst's ∫|s| dt (V·s).
    """
    rng = np.random.default_rng(3)
    n = 2_000_000
    sig = np.where(np.arange(n) < n // 2, 1e-4, 2e-4)
    x = rng.normal(0.0, 1.0, n) * sig
    on = np.arange(5000, n - 5000, 8000) + rng.integers(0, 2000, len(range(5000, n - 5000, 8000)))
    t = np.arange(1500.0)
    shape = np.minimum(t / 10, 1) * np.exp(-t / 150) * np.sin(2 * np.pi * 0.08 * t)
    amp = np.exp(rng.uniform(np.log(10), np.log(100), len(on))) * sig[on]
    for o, a in zip(on.tolist(), amp.tolist(), strict=True):
        x[o:o + 1500] += a * shape
    return x.astype(np.float32), on, amp * np.abs(shape).sum() / FS


def _score(trigger, on, *, duration_s):
    """Fraction of bursts found (a trigger in [onset − 20, onset + 300]); false hits per s."""
    j = np.clip(np.searchsorted(trigger, on - 20), 0, max(len(trigger) - 1, 0))
    found = (trigger[j] >= on - 20) & (trigger[j] <= on + 300)
    matched = np.zeros(len(trigger), bool)
    matched[j[found]] = True
    return float(found.mean()), float((~matched).sum() / duration_s)


def test_burst_free_sigma_excludes_bursts_on_a_dense_record(dense):
    _, x, _ = dense
    # 1 %: the estimator's stated bias bound when many blocks hold bursts; the whole-record
    # MAD, which counts the bursts, must be clearly (> 5 %) high on the same record
    assert burst_free_sigma(x) == pytest.approx(1e-4, rel=0.01)
    assert noise_sigma(x) > 1.05e-4


def test_burst_free_sigma_is_unbiased_on_pure_noise(rng):
    x = rng.normal(0, 2.0, 1_000_000)
    # 0.5 %: ~5 spreads of the median of ~900 block sigmas (each 2.2 %/√(2))
    assert burst_free_sigma(x) == pytest.approx(2.0, rel=0.005)


def test_noise_track_follows_a_step_in_the_noise(rng):
    x = np.r_[rng.normal(0, 1.0, 200_000), rng.normal(0, 3.0, 200_000)]
    edges, sig = noise_track(x, window_samples=100_000)
    assert edges.tolist() == [0, 100_000, 200_000, 300_000, 400_000]
    # 2 %: ~4 spreads of a window's estimate from ~97 blocks
    np.testing.assert_allclose(sig, [1, 1, 3, 3], rtol=0.02)


def test_fixed_threshold_floods_where_the_noise_doubles(doubling):
    """The failure the track fixes: 6 σ of the quiet half is 3 σ of the loud half."""
    x, on, _ = doubling
    thr = 6 * burst_free_sigma(x)
    # 2 %: the estimate follows the quieter half (its 10 % quantile of block sigmas)
    assert thr == pytest.approx(6e-4, rel=0.02)
    w = threshold_hits(x, fs=FS, threshold_V=thr)
    late = w.trigger >= len(x) // 2
    _, false_late = _score(w.trigger[late], on[on >= len(x) // 2], duration_s=1.0)
    # 3 σ Gaussian noise crosses on 0.27 % of the samples: hundreds of noise hits per second
    # (100/s: far below that, far above the 0.5/s goal)
    assert false_late > 100


def test_tracked_threshold_finds_the_bursts_without_false_hits(doubling):
    x, on, vs = doubling
    cat = detect(Trace(x, header={"sampling_rate": FS}), noise_window_s=0.25)
    found, false_per_s = _score(cat.trigger_sample.to_numpy(), on, duration_s=2.0)
    # the goals at SNR ≥ 10: completeness ≥ 99.5 %, ≤ 0.5 false hits per second
    # (6 σ noise alone gives 0.002/s at 1 MHz)
    assert found >= 0.995
    assert false_per_s <= 0.5
    track = next(iter(cat.attrs["traces"].values()))["noise_track"][0]
    assert track["edges"] == [0, 250_000, 500_000, 750_000, 1_000_000, 1_250_000, 1_500_000,
                              1_750_000, 2_000_000]
    # 2 %: ~5 spreads of a window's estimate from 244 blocks; six sigmas of each window
    np.testing.assert_allclose(track["threshold_V"], 6e-4 * np.repeat([1, 2], 4), rtol=0.02)
    # the tails remove each hit's own window's noise: in the loud half the V·s keep the
    # issue's goal, median error within ±2 % (with the quiet half's σ the envelope never
    # returns to "the noise" and each hit integrates noise up to the next: +52 % here)
    trig = cat.trigger_sample.to_numpy()
    late = on >= len(x) // 2
    j = np.searchsorted(trig, on[late] - 20)
    err = cat.signal_strength_total_Vs.to_numpy()[j] / vs[late] - 1
    assert abs(np.median(err)) <= 0.02


def test_one_window_over_the_record_is_the_constant_threshold(dense):
    """A noise window longer than the record is one level: the same catalog, bit for bit.

    (Up to 512 blocks both estimates read every block; the track's threshold goes through
    the per-window comparison, the constant one through the single-threshold path.)
    """
    _, x, _ = dense
    tr = Trace(x[:500_000], header={"sampling_rate": FS})  # 488 blocks
    pd.testing.assert_frame_equal(detect(tr, noise_window_s=10.0, chunk_samples=1 << 18),
                                  detect(tr, chunk_samples=1 << 18), check_exact=True)


def _naive_hits(x, thr, n_hdt):
    """Hits from a per-sample threshold, HDT only (no lockout, no maximum duration)."""
    c = np.flatnonzero(np.abs(x) >= thr)
    trig, end = [], []
    for i in c.tolist():
        if end and i - end[-1] <= n_hdt:
            end[-1] = i
        else:
            trig.append(i)
            end.append(i)
    return trig, end


@pytest.mark.parametrize("chunk", [None, 7_919, 100_000])
def test_threshold_track_matches_a_per_sample_threshold(rng, chunk):
    """Windows of different thresholds, crossing the block edges: each sample is compared
    with its own window's threshold, and the grouping runs across window edges."""
    n = 300_000
    x = rng.normal(0, 1.0, n)
    x[rng.integers(0, n, 400)] += rng.choice([-1, 1], 400) * rng.uniform(2, 8, 400)
    edges = np.array([0, 50_000, 123_457, 200_000, n])
    levels = np.array([3.0, 4.5, 2.5, 5.0])
    w = threshold_hits(x, fs=FS, hdt_s=50e-6, chunk_samples=chunk,
                       threshold_track=(edges, levels))
    trig, end = _naive_hits(x, np.repeat(levels, np.diff(edges)), n_hdt=50)
    assert w.trigger.tolist() == trig
    assert w.end.tolist() == end


def test_threshold_track_is_checked(rng):
    x = rng.normal(size=1000)
    with pytest.raises(AeprocError, match="increasing edges"):
        threshold_hits(x, fs=FS, threshold_track=([0, 500], [1.0]))
    with pytest.raises(AeprocError, match="finite and > 0"):
        threshold_hits(x, fs=FS, threshold_track=([0, 500, 1000], [1.0, 0.0]))


def test_noise_window_setting_round_trips_and_is_checked():
    d = Detection().with_options(noise_window_s=0.5, threshold_sigma=5)
    assert d.hits.noise_window_s == 0.5
    assert Detection.from_dict(d.to_dict()) == d
    assert "noise_window_s" not in Detection().to_dict()["hits"]  # None: not written
    with pytest.raises(AeprocError, match="noise_window_s"):
        HitDefinition(noise_window_s=-1.0)


def test_noise_window_shorter_than_eight_blocks_is_refused(rng):
    tr = Trace(rng.normal(0, 1e-4, 100_000).astype(np.float32), header={"sampling_rate": FS})
    with pytest.raises(AeprocError, match="at least 8 blocks"):
        detect(tr, noise_window_s=1e-3)


@pytest.mark.parametrize(("p", "n"), [(0.1, 2), (0.4772, 4096), (0.9, 65536)])
def test_chi_quantile_equals_scipy_stats(p, n):
    """The block-sigma quantile without scipy.stats equals scipy.stats' own, to the bit."""
    from scipy.stats import chi2

    from aeproc.detection.noise import _chi_quantile

    assert _chi_quantile(p, n) == math.sqrt(float(chi2.ppf(p, n - 1)) / n)
