"""The bounded working blocks of the stacks (issue 13): ``EPOCH_CHUNK`` of
:mod:`aeproc.analysis.epochs` (event and trace epochs, the null loop of
:mod:`aeproc.analysis.stacking`) and ``RMS_BLOCK_SAMPLES`` of the pipeline's RMS envelope.

Each chunked computation is compared with the whole-array computation it replaced, written
out here as the reference (one block for every row), bit for bit: every row (epoch, null
realisation, RMS window) is computed from its own inputs only, so the block size may not
change a single bit.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from obspy import Trace

import aeproc.analysis.epochs as ep
import aeproc.pipeline._steps as steps
from aeproc.analysis.stacking import stack_events, stack_trace

# -- whole-array references: the pre-chunking formulas, one block for all rows ---------------


def _event_epochs_whole(pos, ref, edges, span, weights=None):
    pos = np.asarray(pos, float)
    order = np.argsort(pos, kind="stable")
    pos = pos[order]
    w = None if weights is None else np.r_[np.asarray(weights, float)[order], 0.0]
    absolute = np.asarray(ref, float)[:, None] + np.asarray(edges, float)[None, :]
    idx = np.searchsorted(pos, absolute, side="left")
    n_in = np.diff(idx, axis=1)
    if w is None:
        block = n_in.astype(float)
    else:
        sums = np.add.reduceat(w, idx.ravel()).reshape(idx.shape)[:, :-1]
        block = np.where(n_in > 0, sums, 0.0)
    inside = (absolute[:, :-1] >= span[0]) & (absolute[:, 1:] <= span[1])
    return np.where(inside, block, np.nan)


def _trace_epochs_whole(y, ref, x0, dx, grid):
    y = np.asarray(y, float)
    u = (np.asarray(ref, float)[:, None] + np.asarray(grid, float)[None, :] - x0) / dx
    k = np.clip(np.floor(u).astype(np.int64), 0, max(y.size - 2, 0))
    f = u - k
    k1 = np.minimum(k + 1, y.size - 1)
    vals = y[k] * (1 - f) + y[k1] * f
    inside = (u >= -1e-9) & (u <= y.size - 1 + 1e-9)
    return np.where(inside, vals, np.nan)


@pytest.fixture(params=[1, 7, 1000], ids=lambda c: f"chunk{c}")
def small_chunk(request, monkeypatch):
    """EPOCH_CHUNK far below the sizes used here: one row, a few rows, many rows per block."""
    monkeypatch.setattr(ep, "EPOCH_CHUNK", request.param)
    return request.param


def test_event_epochs_in_blocks_equal_the_whole_array(rng, small_chunk):
    pos = rng.uniform(0, 100, 3000)
    w = rng.pareto(1.5, pos.size) * 1e-6  # heavy-tailed, as signal strengths are
    ref = np.r_[0.5, rng.uniform(2, 98, 120), 99.7]  # two epochs cut by the record ends
    edges = np.linspace(-2, 1, 41)
    for weights in (None, w):
        got = ep.event_epochs(pos, ref, edges=edges, span=(0, 100), weights=weights)
        want = _event_epochs_whole(pos, ref, edges, (0, 100), weights)
        # bit for bit: the rows are independent (searchsorted and reduceat per element)
        np.testing.assert_array_equal(got, want)
    # and the counts are those of a naive double loop (integers: exact)
    naive = [[np.count_nonzero((pos >= r + a) & (pos < r + b))
              for a, b in itertools.pairwise(edges)] for r in ref[1:-1]]
    np.testing.assert_array_equal(ep.event_epochs(pos, ref[1:-1], edges=edges, span=(0, 100)),
                                  naive)


def test_trace_epochs_in_blocks_equal_the_whole_array(rng, small_chunk):
    y = np.cumsum(rng.normal(size=5000))
    ref = np.r_[0.2, rng.uniform(10, 490, 90), 499.9]  # first and last run off the trace
    grid = np.arange(-30, 16) * 0.37
    got = ep.trace_epochs(y, ref, x0=0.0, dx=0.1, grid=grid)
    np.testing.assert_array_equal(got, _trace_epochs_whole(y, ref, 0.0, 0.1, grid))  # bit for bit
    assert np.isnan(got[0, 0])
    assert np.isnan(got[-1, -1])


def _null_whole(epochs_of, ref, valid, n_null, seed):
    """The null of a stack with n_boot=0 and no exclusion: n_null x len(ref) positions
    drawn uniformly on the valid span (the only draws), all realisations in one block."""
    refs = np.random.default_rng(seed).uniform(valid[0], valid[1], size=(n_null, ref.size))
    e = epochs_of(refs.ravel())
    return e.reshape(n_null, ref.size, -1).mean(axis=1)


def test_event_null_in_blocks_equals_all_realisations_at_once(rng, small_chunk):
    pos = rng.uniform(0, 200, 4000)
    w = rng.exponential(1e-4, pos.size)
    ref = np.sort(rng.uniform(10, 190, 60))
    edges = np.linspace(-3, 2, 26)
    s = stack_events(pos, ref, before=3, after=2, bins=25, span=(0, 200), weights=w,
                     n_boot=0, n_null=37, rng=5)
    want = _null_whole(lambda r: _event_epochs_whole(pos, r, edges, (0, 200), w), ref,
                       (3.0, 198.0), 37, 5)
    np.testing.assert_array_equal(s.null, want)  # bit for bit (rows independent)
    np.testing.assert_array_equal(s.epochs, _event_epochs_whole(pos, ref, edges, (0, 200), w))


def test_trace_null_in_blocks_equals_all_realisations_at_once(rng, small_chunk):
    y = np.cumsum(rng.normal(size=20_000))
    ref = np.sort(rng.uniform(50, 1950, 45))
    s = stack_trace(y, ref, x0=0.0, dx=0.1, before=4.0, after=2.0, step=0.25, n_boot=0,
                    n_null=23, rng=11)
    axis = np.arange(-16, 9) * 0.25
    want = _null_whole(lambda r: _trace_epochs_whole(y, r, 0.0, 0.1, axis), ref,
                       (4.0, (y.size - 1) * 0.1 - 2.0), 23, 11)
    np.testing.assert_array_equal(s.axis, axis)
    np.testing.assert_array_equal(s.null, want)  # bit for bit


def test_the_stack_does_not_depend_on_the_block_size(rng, monkeypatch):
    # the whole Stack (bootstrap band included: its random numbers come first and are not
    # blocked by EPOCH_CHUNK) is the same with the former 4e6-value blocks and with tiny ones
    y = np.cumsum(rng.normal(size=8000))
    ref = np.sort(rng.uniform(20, 780, 30))
    out = []
    for chunk in (4_000_000, 3):
        monkeypatch.setattr(ep, "EPOCH_CHUNK", chunk)
        out.append(stack_trace(y, ref, x0=0.0, dx=0.1, before=5.0, after=3.0, n_boot=50,
                               n_null=40, rng=3))
    a, b = out
    for name in ("epochs", "mean", "median", "quantiles", "ci_low", "ci_high", "null"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_null_blocks_stay_within_the_bound(rng, monkeypatch):
    # the memory claim: no call of the epoch functions inside the null loop is handed more
    # positions x bins than EPOCH_CHUNK allows (one realisation when a single one is larger)
    monkeypatch.setattr(ep, "EPOCH_CHUNK", 500)
    sizes = []
    real = ep.trace_epochs

    def spy(y, r, **kw):
        sizes.append(np.size(r) * np.size(kw["grid"]))
        return real(y, r, **kw)

    import aeproc.analysis.stacking as stacking

    monkeypatch.setattr(stacking, "trace_epochs", spy)
    y = np.cumsum(rng.normal(size=5000))
    ref = np.sort(rng.uniform(20, 480, 10))
    s = stack_trace(y, ref, x0=0.0, dx=0.1, before=2.0, after=1.0, n_boot=0, n_null=30, rng=0)
    per_realisation = ref.size * s.axis.size  # 10 x 31 = 310 values: one realisation a block
    assert sizes[0] == per_realisation  # the real epochs
    assert max(sizes[1:]) <= max(500, per_realisation)
    assert len(sizes) == 1 + 30


@pytest.mark.parametrize("block", [1, 4096, 3 * 4096 + 5])
def test_rms_envelope_in_small_blocks_equals_the_whole_record(rng, monkeypatch, block):
    # 1 sample: one window a block; others: several windows a block and a partial last one
    monkeypatch.setattr(steps, "RMS_BLOCK_SAMPLES", block)
    x = rng.normal(size=200_003).astype(np.float32)
    env = steps.rms_envelope(Trace(x, header={"sampling_rate": 1e5}), window_s=1e-3)
    m = x.size // 100
    y = x[: m * 100].astype(np.float64).reshape(m, 100)
    # bit for bit: each window's sum of squares is its own row's einsum, as in one block
    np.testing.assert_array_equal(env.data, np.sqrt(np.einsum("ij,ij->i", y, y) / 100))
