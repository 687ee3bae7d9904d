"""A hit's features depend only on its own samples and the settings, not on its batch.

``hit_features`` measures the hits of a record batch by batch (a block of the record each);
every sum is the hit's own, in sample or bin order, and every FFT row is the hit's own
spectrum. So any split of the hits into calls, and any ``batch_samples``, must give the rows
of the whole call bit for bit — which is what lets the streamed catalog writer measure any
part of the hits on its own.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aeproc.detection.features import _tapers, feature_batches, hit_features
from aeproc.detection.hits import HitWindows


def _record(seed: int, n: int, dtype: str) -> np.ndarray:
    """Noise with a few decaying tones (so hits have spectra with structure)."""
    rng = np.random.default_rng(seed)
    x = 0.01 * rng.standard_normal(n)
    t = np.arange(400) / 1e6
    for k in rng.integers(0, n - 400, 6).tolist():
        x[k : k + 400] += rng.uniform(0.1, 1) * np.sin(2 * np.pi * rng.uniform(3e4, 4e5) * t) \
            * np.exp(-t / 1e-4)
    return x.astype(dtype)


@st.composite
def _case(draw):
    n = draw(st.integers(1500, 5000))
    k = draw(st.integers(1, 40))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    trig = np.sort(rng.integers(0, n - 1, k))
    # lengths from 1 sample to ~1500 (several FFT sizes), pretriggers that may reach before
    # the previous hit (windows overlap; a later start may precede an earlier one)
    end = np.minimum(trig + rng.integers(0, 1500, k), n - 1)
    peak = trig + (rng.random(k) * (end - trig + 1)).astype(np.int64)
    start = np.maximum(trig - rng.integers(0, 600, k), 0)
    w = HitWindows(start=start, trigger=trig, peak=np.minimum(peak, end), end=end)
    cuts = sorted(set(draw(st.lists(st.integers(1, max(k - 1, 1)), max_size=6))) - {k})
    opts = {
        "spectrum_preset": draw(st.sampled_from(["aeproc", "vallen", "mistras", "openae"])),
        "openae": draw(st.booleans()),
        "nfft": draw(st.sampled_from([None, 64, 512, 4096])),
    }
    if opts["spectrum_preset"] == "vallen" and opts["nfft"] is None:
        opts["nfft"] = 4096
    return {"seed": rng.integers(2**31), "n": n, "w": w, "cuts": cuts, "opts": opts,
            "dtype": draw(st.sampled_from(["float32", "float64"])),
            "thr": draw(st.sampled_from([None, 0.05])),
            "batch": draw(st.integers(200, 6000))}


def _rows(w: HitWindows, a: int, b: int) -> HitWindows:
    return HitWindows(start=w.start[a:b], trigger=w.trigger[a:b], peak=w.peak[a:b],
                      end=w.end[a:b])


@pytest.mark.slow  # ~3-5 s: 25 random records, each measured 2 + 3 + (cuts + 1) times
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(_case())
def test_any_split_into_batches_gives_the_whole_call_bit_for_bit(case):
    x = _record(int(case["seed"]), case["n"], case["dtype"])
    w, kw = case["w"], dict(fs=1e6, threshold_V=case["thr"], **case["opts"])
    whole = hit_features(x, w, batch_samples=len(x) + 1, **kw)  # one batch
    # the same hits in the calls of an arbitrary split, each measured on its own
    edges = [0, *case["cuts"], len(w)]
    parts = pd.concat([hit_features(x, _rows(w, a, b), **kw)
                       for a, b in itertools.pairwise(edges)], ignore_index=True)
    pd.testing.assert_frame_equal(parts, whole, check_exact=True)  # bit for bit, NaN = NaN
    # and the internal batches of a small batch_samples
    small = hit_features(x, w, batch_samples=case["batch"], **kw)
    pd.testing.assert_frame_equal(small, whole, check_exact=True)
    # each hit alone (a batch of one: the FFT of a single row)
    for k in {0, len(w) // 2, len(w) - 1}:
        one = hit_features(x, _rows(w, k, k + 1), **kw)
        pd.testing.assert_frame_equal(one, whole.iloc[[k]].reset_index(drop=True),
                                      check_exact=True)


def test_feature_batches_cover_the_hits_in_order():
    x = _record(3, 20_000, "float32")
    rng = np.random.default_rng(4)
    trig = np.sort(rng.integers(600, 19_000, 200))
    end = trig + rng.integers(0, 900, 200)
    w = HitWindows(start=trig - 500, trigger=trig, peak=trig, end=end)
    b = feature_batches(w, n_x=len(x), batch_samples=3000)
    assert b[0][0] == 0
    assert b[-1][1] == len(w)
    assert all(p[1] == q[0] and p[0] < p[1] for p, q in itertools.pairwise(b))
    assert len(b) > 5  # 3000-sample batches over ~19 000 samples and 2·500-sample copies


@pytest.mark.parametrize("kind", ["hamming", "hann"])
def test_vectorised_tapers_are_numpys_bit_for_bit(kind):
    ref = {"hamming": np.hamming, "hann": np.hanning}[kind]
    lengths = [*range(1, 700), 1023, 1024, 4096, 10_001]
    got = np.split(_tapers(kind, lengths), np.cumsum(lengths)[:-1])
    for m, g in zip(lengths, got, strict=True):
        np.testing.assert_array_equal(g, ref(m), err_msg=f"{kind}({m})")
