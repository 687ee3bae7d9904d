"""The jumps step's bounded-memory forms against the whole-array expressions they replaced.

Each reference below is the previous code, written out here (independent of the module):
the results must be the same bits, for every block size, so the tolerance is zero.
"""

import numpy as np
import pytest
from obspy import Trace, UTCDateTime

from aeproc.analysis import jumps


def _whole_step(s, L):
    c = np.r_[0.0, np.cumsum(s - s.mean())]
    i = np.arange(L, s.size - L + 1)
    D = np.zeros(s.size)
    D[i] = (c[i] - c[i - L]) / L - (c[i + L] - c[i]) / L
    return D


def _whole_noise(x):
    d = np.diff(np.asarray(x, dtype=np.float64))
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(2))


def _stress(n, seed):
    rng = np.random.default_rng(seed)
    s = np.cumsum(rng.normal(size=n)) * 1e3 + 5e4
    s[:: max(n // 7, 1)] -= 3e4  # drops, and a trend: the centred cumulative sum matters
    return s


@pytest.mark.parametrize("block", [1, 7, 1000, 1 << 20])
@pytest.mark.parametrize("n", [3, 999, 1000, 1001, 12_345])
def test_step_statistic_in_blocks_is_the_whole_array_expression(monkeypatch, block, n):
    monkeypatch.setattr(jumps, "_D_BLOCK", block)
    s = _stress(n, n)
    for L in (1, 2, 7, 50, 999):
        if n >= 2 * L + 1:
            assert np.array_equal(jumps._step_statistic(s, L), _whole_step(s, L)), (n, L, block)


def test_find_drops_unchanged_with_small_blocks(monkeypatch):
    s = np.r_[np.linspace(0, 100, 5000), np.linspace(20, 120, 5000), np.linspace(40, 90, 3000)]
    kw = dict(fs=1.0, min_drop_Pa=30, window_samples=8, min_separation_samples=8,
              level_samples=100)
    ref = jumps.find_drops(s, **kw)
    monkeypatch.setattr(jumps, "_D_BLOCK", 13)
    got = jumps.find_drops(s, **kw)
    assert ref.onset.tolist() == [4999, 9999]  # the two drops of 80 and 70 Pa (hand-built)
    for name in ("onset", "end", "before_Pa", "after_Pa"):
        assert np.array_equal(getattr(got, name), getattr(ref, name))


@pytest.mark.parametrize("n", [2, 3, 1000, 1001, 50_000])
def test_noise_rms_in_place_is_the_old_expression(n):
    x = _stress(n, 7)
    before = x.copy()
    assert jumps.noise_rms_Pa(x) == _whole_noise(x)
    assert np.array_equal(x, before)  # the caller's samples are not reordered


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int16, np.int32])
def test_shear_stress_bits_and_header_as_a_copy(dtype):
    data = (np.random.default_rng(1).normal(size=1001) * 1000).astype(dtype)
    tr = Trace(data.copy(), header={"sampling_rate": 1620.0,
                                    "starttime": UTCDateTime(2026, 1, 1), "channel": "FRC"})
    tr.stats.aeproc = {"unit": "V", "calibration": {"calibration_N_per_V": 200.0}}
    tr.stats.processing = ["read"]
    out = jumps.shear_stress(tr, area_m2=0.0225)
    assert np.array_equal(out.data, np.asarray(data, dtype=np.float64) * (200.0 / 0.0225))
    assert out.data.dtype == np.float64
    assert np.array_equal(tr.data, data)  # the input is untouched
    assert tr.stats.aeproc["unit"] == "V"
    assert tr.stats.processing == ["read"]
    assert out.stats.npts == 1001
    assert out.stats.starttime == tr.stats.starttime
    assert out.stats.channel == "FRC"
    assert out.stats.aeproc["unit"] == "Pa"
    out.stats.channel = "XYZ"  # the header is a copy, not shared
    assert tr.stats.channel == "FRC"
