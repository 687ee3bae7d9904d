"""The spectral caches a split's block tasks share across ``detect`` calls: same bits.

A worker runs ``detect`` once per block, so the hit features' tapers, frequency grids and
FFT scratch rows are kept per process (aeproc/detection/features.py: ``_TaperPool``,
``_grid``, ``_scratch_rows``) instead of rebuilt per call. The truths here are NumPy's own
windows and frequency grid (bit for bit, as ``_tapers`` promises) and the features of a
call made with empty caches.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from aeproc.detection import features as fmod
from aeproc.detection.features import hit_features
from aeproc.detection.hits import HitWindows


def test_taper_pool_slices_stay_numpy_windows_while_threads_add_lengths(monkeypatch):
    # 4 threads ask a shared pool for random lengths; with a 64-sample limit the pool
    # restarts (a new array) or grows (a new array) almost every call. Each (pool, offset)
    # handed out must stay numpy's window of its length, bit for bit, after the other
    # threads changed the pool: exact, the formula is numpy's evaluated per element.
    monkeypatch.setattr(fmod, "_TAPER_POOL_SAMPLES", 64)
    pool = fmod._TaperPool("hamming")
    bad: list[tuple[int, int]] = []

    def work(seed: int) -> None:
        rng = np.random.default_rng(seed)
        for _ in range(300):
            m = rng.integers(1, 40, int(rng.integers(1, 6)))
            arr, off = pool.rows(m)
            for n, o in zip(m.tolist(), off.tolist(), strict=True):
                if not np.array_equal(arr[o:o + n], np.hamming(n)):
                    bad.append((n, o))

    threads = [threading.Thread(target=work, args=(s,)) for s in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert bad == []


def test_grid_is_numpy_rfftfreq_kept_read_only():
    # the grid of (fs, bands, size): numpy's rfftfreq exactly, the same arrays on the next
    # call with the same arguments, and read-only (a caller cannot corrupt the cache)
    fmod._grid.cache_clear()
    bands = ((0.0, 100.0), (100.0, 500.0))
    f, b, _ = fmod._grid(1e6, bands, 1024)
    assert np.array_equal(f, np.fft.rfftfreq(1024, d=1e-6))
    assert fmod._grid(1e6, bands, 1024)[0] is f
    # band 0-100 kHz: bins of f < 100 kHz, [0, first bin >= 100 kHz); naive count
    assert b[0].tolist() == [0, int(np.sum(f < 100e3))]
    with pytest.raises(ValueError, match="read-only"):
        f[0] = 1.0


def _hits(rng: np.random.Generator, n_hits: int, gap: int = 50):
    lengths = rng.integers(20, 3000, n_hits)
    starts = np.cumsum(np.r_[gap, lengths[:-1] + gap])
    x = rng.standard_normal(int(starts[-1] + lengths[-1] + gap))
    return x, HitWindows(start=starts, trigger=starts, peak=starts, end=starts + lengths - 1)


def test_features_with_warm_caches_equal_those_of_empty_caches(monkeypatch):
    # record A measured with empty caches (the reference); then record B (other lengths,
    # FFT sizes and scratch rows), then A again in another thread and with a small batch:
    # the same bits (exact: the caches change where a taper or a row sits, not its value).
    # And one hit's peak and centroid frequency against a naive numpy spectrum.
    rng = np.random.default_rng(5)
    xa, wa = _hits(rng, 120)
    xb, wb = _hits(rng, 90)
    monkeypatch.setattr(fmod, "_TAPER_POOLS", {})
    fmod._grid.cache_clear()
    monkeypatch.setattr(fmod, "_scratch", threading.local())
    ref = hit_features(xa, wa, fs=1e6, threshold_V=0.5)
    hit_features(xb, wb, fs=1e6, threshold_V=0.5)
    again: dict[str, object] = {}
    t = threading.Thread(target=lambda: again.update(
        df=hit_features(xa, wa, fs=1e6, threshold_V=0.5, batch_samples=20_000)))
    t.start()
    t.join()
    np.testing.assert_array_equal(again["df"].to_numpy(), ref.to_numpy())
    np.testing.assert_array_equal(hit_features(xa, wa, fs=1e6, threshold_V=0.5).to_numpy(),
                                  ref.to_numpy())
    s, m = int(wa.trigger[7]), int(wa.end[7] - wa.trigger[7] + 1)
    size = int(2 ** np.ceil(np.log2(m)))
    P = np.abs(np.fft.rfft(xa[s:s + m] * np.hamming(m), n=size)) ** 2
    f = np.fft.rfftfreq(size, 1e-6)
    assert ref.peak_frequency_Hz[7] == f[np.argmax(P)]
    # 1e-12: FFT and summation round-off (pocketfft vs numpy.fft)
    assert ref.centroid_frequency_Hz[7] == pytest.approx((f * P).sum() / P.sum(), rel=1e-12)
