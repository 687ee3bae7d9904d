"""The compiled hit finding, AIC and noise blocks of issue 18 against the code they replaced.

Each reference below is the implementation as it was before (NumPy and Python loops), kept
here verbatim in substance; the new code must give the same integers and the same doubles,
bit for bit (tolerance 0: the replacements only reorder work, never arithmetic).
"""

from __future__ import annotations

import itertools
import math
import subprocess
import sys

import numpy as np
import pytest

from aeproc.core._pages import release
from aeproc.detection import noise
from aeproc.detection.aic import MIN_WINDOW, _curves, aic_onsets, aic_windows
from aeproc.detection.blocks import read_block
from aeproc.detection.hits import HitWindows, _HitGrouper, find_peaks, peak_index

_I64 = np.int64


# ------------------------------------------------------------------ references (old code)


def _old_aic_onsets(x, windows, *, pretrigger_samples, post_samples, floor_rel=1e-12,
                    batch_samples=1 << 20):
    lo, hi = aic_windows(windows, pretrigger_samples=pretrigger_samples,
                         post_samples=post_samples, n_total=len(x))
    out = windows.trigger.copy()
    n = hi - lo + 1
    use = np.flatnonzero(n >= MIN_WINDOW)
    if use.size == 0:
        return out
    width = 1 << np.ceil(np.log2(n[use])).astype(_I64)
    for size in np.unique(width).tolist():
        members = use[width == size]
        per = max(1, int(batch_samples) // size)
        for j in range(0, members.size, per):
            rows = members[j:j + per]
            buf = np.zeros((rows.size, size))
            for r, h in enumerate(rows.tolist()):
                buf[r, :n[h]] = read_block(x, int(lo[h]), int(hi[h]) + 1)
            aic = _curves(buf, n[rows], floor_rel)
            k = np.argmin(aic, axis=1)
            defined = np.isfinite(aic[np.arange(rows.size), k])
            out[rows[defined]] = lo[rows[defined]] + k[defined]
    return out


def _old_find_peaks(x, trigger, end, *, n_pdt=None):
    peak = np.empty(len(trigger), dtype=_I64)
    for k, (s, e) in enumerate(zip(trigger.tolist(), end.tolist(), strict=True)):
        peak[k] = s + peak_index(np.abs(np.asarray(x[s:e + 1], dtype=np.float64)), n_pdt)
    return peak


class _OldGrouper(_HitGrouper):
    """``_HitGrouper.feed`` as it was: a Python loop with NumPy searches."""

    def feed(self, c, seen):
        n = len(c)
        breaks = np.flatnonzero(np.diff(c) > self.n_hdt) + 1
        i = 0
        while True:
            if self.open is None:
                i = int(np.searchsorted(c, self.dead_until, side="left")) if i < n else n
                i = max(i, 0)
                if i >= n:
                    self._flush()
                    return
                s = int(c[i])
                self.open = (s, s)
                i += 1
            s, e = self.open
            if i < n and c[i] - e <= self.n_hdt:
                b = int(np.searchsorted(breaks, i + 1, side="left"))
                j = int(breaks[b]) if b < len(breaks) else n
                if self.n_max is not None:
                    j = min(j, int(np.searchsorted(c, s + self.n_max, side="left")))
                if j > i:
                    e = int(c[j - 1])
                    self.open = (s, e)
                    i = j
            close = e + self.n_hdt + 1
            if self.n_max is not None:
                close = min(close, s + self.n_max)
            if i < n or close <= seen:
                self._close(s, e)
                continue
            self._flush()
            return


def _old_block_sigmas(x, lo, hi, *, block, max_blocks):
    m = (hi - lo) // block
    if m <= max_blocks:
        y = read_block(x, lo, lo + m * block).astype(np.float64)
        return y.reshape(m, block).std(axis=1)
    starts = lo + np.linspace(0, (m - 1) * block, max_blocks).astype(np.int64)
    idx = starts[:, None] + np.arange(block)
    parts = []
    for g in range(0, len(idx), 32):
        parts.append(np.asarray(x[idx[g:g + 32]], dtype=np.float64))
        release(x)
    return np.concatenate(parts).std(axis=1)


# ------------------------------------------------------------------ random hit records


def _record(seed: int, n: int = 200_000) -> np.ndarray:
    """Noise of a random level (float32 or float64) with decaying bursts and a silent part."""
    rng = np.random.default_rng(seed)
    dtype = np.float32 if seed % 2 else np.float64
    x = rng.standard_normal(n) * 10 ** rng.uniform(-4, 0)
    t = np.arange(800)
    for k in rng.integers(0, n - 800, 60):
        x[k:k + 800] += 20 * x.std() * np.sin(0.9 * t) * np.exp(-t / 150.0)
    if seed % 3 == 0:
        x[1000:6000] = 0.0  # windows without variance: the trigger is kept
    return x.astype(dtype)


def _windows(seed: int, n: int) -> HitWindows:
    rng = np.random.default_rng(1000 + seed)
    m = int(rng.integers(50, 400))
    trig = np.sort(rng.choice(np.arange(10, n - 3000), m, replace=False)).astype(_I64)
    end = np.minimum(trig + rng.integers(0, 3000, m), np.r_[trig[1:] - 1, n - 1])
    peak = trig + (rng.random(m) * (end - trig + 1)).astype(_I64)
    return HitWindows(start=trig, trigger=trig, peak=peak, end=end)


# ------------------------------------------------------------------ tests


@pytest.mark.parametrize("seed", range(12))
def test_aic_onsets_equal_the_padded_numpy_curves(seed):
    x = _record(seed)
    w = _windows(seed, len(x))
    rng = np.random.default_rng(seed)
    pre, post = int(rng.integers(0, 500)), int(rng.integers(0, 50))
    ref = _old_aic_onsets(x, w, pretrigger_samples=pre, post_samples=post)
    got = aic_onsets(x, w, pretrigger_samples=pre, post_samples=post,
                     batch_samples=int(rng.integers(1, 1 << 16)))  # batches change nothing
    np.testing.assert_array_equal(got, ref)  # exact: same picks
    assert (got != w.trigger).mean() > 0.5  # and the picks are not just the triggers


def test_aic_onsets_of_an_h5py_dataset_and_a_memmap_equal_the_array(tmp_path):
    h5py = pytest.importorskip("h5py")
    x = _record(1)
    w = _windows(1, len(x))
    ref = _old_aic_onsets(x, w, pretrigger_samples=200, post_samples=20)
    with h5py.File(tmp_path / "r.h5", "w") as f:
        f["x"] = x
    with h5py.File(tmp_path / "r.h5", "r") as f:
        got_h5 = aic_onsets(f["x"], w, pretrigger_samples=200, post_samples=20)
    np.save(tmp_path / "r.npy", x)
    got_map = aic_onsets(np.load(tmp_path / "r.npy", mmap_mode="r"), w,
                         pretrigger_samples=200, post_samples=20)
    np.testing.assert_array_equal(got_h5, ref)  # exact, as above
    np.testing.assert_array_equal(got_map, ref)


def test_aic_onsets_name_the_first_non_finite_sample():
    from aeproc.core.errors import AeprocError

    x = _record(2)
    w = _windows(2, len(x))
    bad = int(w.trigger[3]) - 1  # inside the fourth hit's window (pretrigger 50)
    x[bad] = np.nan
    with pytest.raises(AeprocError, match=f"non-finite sample at index {bad}"):
        aic_onsets(x, w, pretrigger_samples=50, post_samples=20, name="rec")


@pytest.mark.parametrize("n_pdt", [None, 1, 7, 60])
def test_find_peaks_equal_the_per_hit_loop(n_pdt):
    for seed in range(6):
        x = _record(seed)
        w = _windows(seed, len(x))
        np.testing.assert_array_equal(find_peaks(x, w.trigger, w.end, n_pdt=n_pdt),
                                      _old_find_peaks(x, w.trigger, w.end, n_pdt=n_pdt))


@pytest.mark.parametrize("n_pdt", [None, 3])
def test_find_peaks_treat_nan_as_numpy_does(n_pdt):
    # argmax picks the first NaN; the running maximum of the PDT rule stops at it
    x = np.array([0.0, 1.0, 0.5, np.nan, 3.0, 0.0, 2.0, np.nan, 9.0, 9.5])
    trig = np.array([0, 4, 8, 3], dtype=_I64)
    end = np.array([6, 9, 9, 5], dtype=_I64)
    np.testing.assert_array_equal(find_peaks(x, trig, end, n_pdt=n_pdt),
                                  _old_find_peaks(x, trig, end, n_pdt=n_pdt))


@pytest.mark.parametrize("seed", range(30))
def test_grouping_equals_the_python_loop(seed):
    rng = np.random.default_rng(seed)
    n = 50_000
    # crossings in clusters (bursts) and alone (noise), integer samples
    dense = np.concatenate([k + np.flatnonzero(rng.random(400) < rng.uniform(0.05, 0.9))
                            for k in rng.integers(0, n - 400, 40)])
    c = np.unique(np.concatenate([dense, rng.integers(0, n, 100)])).astype(_I64)
    n_hdt, n_hlt = int(rng.integers(1, 60)), int(rng.integers(0, 100))
    n_max = None if seed % 3 == 0 else int(rng.integers(1, 500))
    edges = np.unique(np.r_[0, rng.integers(0, n, int(rng.integers(0, 8))), n])
    new, old = _HitGrouper(n_hdt, n_hlt, n_max), _OldGrouper(n_hdt, n_hlt, n_max)
    got, ref = [], []
    for lo, hi in itertools.pairwise(edges):  # blocks at random edges
        part = c[(c >= lo) & (c < hi)]
        new.feed(part, int(hi))
        old.feed(part, int(hi))
        got.append(new.take())
        ref.append(old.take())
        assert new.open == old.open
        assert new.dead_until == old.dead_until
    new.finish()
    old.finish()
    got.append(new.take())
    ref.append(old.take())
    for (gs, ge), (rs, re) in zip(got, ref, strict=True):
        np.testing.assert_array_equal(gs, rs)  # exact: the same hits, block by block
        np.testing.assert_array_equal(ge, re)
    assert sum(len(s) for s, _ in ref) > 10  # the case has hits to group


@pytest.mark.parametrize(("dtype", "max_blocks"), [(np.float32, 100), (np.float64, 37),
                                                   (np.float32, 10_000)])
def test_block_sigmas_equal_the_gathered_blocks(tmp_path, dtype, max_blocks):
    x = _record(4, n=300_000).astype(dtype)
    np.save(tmp_path / "r.npy", x)
    for src in (x, np.load(tmp_path / "r.npy", mmap_mode="r")):
        got = noise._block_sigmas(src, 17, len(x) - 5, block=1024, max_blocks=max_blocks,
                                  name="x")
        ref = _old_block_sigmas(src, 17, len(x) - 5, block=1024, max_blocks=max_blocks)
        np.testing.assert_array_equal(got, ref)  # exact: the same samples in the same order


def test_stored_chi_quantiles_are_scipys():
    from scipy.special import gammaincinv, ndtr

    assert 0.5 * float(ndtr(2.0)) == noise._HALF_NORMAL_CDF_2  # the same double
    for (p, n), v in noise._CHI_QUANTILES.items():
        assert v == math.sqrt(2.0 * float(gammaincinv(0.5 * (n - 1), p)) / n)  # exact
    # a block length not in the table is computed (scipy.special imported then)
    assert noise._chi_quantile(0.1, 512) == math.sqrt(
        2.0 * float(gammaincinv(0.5 * 511, 0.1)) / 512)


def test_default_noise_estimate_does_not_import_scipy_special():
    code = ("import sys, numpy as np\n"
            "from aeproc.detection.noise import burst_free_sigma\n"
            "s = burst_free_sigma(np.random.default_rng(0).normal(0, 1e-3, 2_000_000))\n"
            "assert abs(s / 1e-3 - 1) < 0.01, s\n"  # 1 %: the estimate's spread is ~0.1 %
            "print('scipy.special' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("dtype", [">f4", ">f8", "<i2"])
def test_other_dtypes_give_the_float64_results(dtype):
    # big-endian samples (read into native floats first) and integer counts (read as stored)
    x64 = _record(5).astype(np.float64)
    if dtype == "<i2":
        x64 = np.round(x64 / np.abs(x64).max() * 30000)
    x = x64.astype(dtype)
    w = _windows(5, len(x))
    np.testing.assert_array_equal(  # exact: the same values, widened without rounding
        aic_onsets(x, w, pretrigger_samples=200, post_samples=20),
        _old_aic_onsets(x64, w, pretrigger_samples=200, post_samples=20))
    np.testing.assert_array_equal(find_peaks(x, w.trigger, w.end, n_pdt=5),
                                  _old_find_peaks(x64, w.trigger, w.end, n_pdt=5))
