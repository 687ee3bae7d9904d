"""The compiled kernels of the synthesis against independent references.

``sosfilt_inplace`` against ``scipy.signal.sosfilt`` (the function it replaces on the noise
path), ``quantized`` against numpy's ``(np.round(x / lsb) * lsb).astype(dtype)`` (the
previous ADC step), ``_peak_and_span`` against a per-waveform loop (the previous truth code).
"""

from __future__ import annotations

import platform

import numpy as np
import pytest
from scipy import signal

from aeproc.synthesis import _conv_kernels as ck
from aeproc.synthesis.truth import _peak_and_span

#: scipy's x86-64 wheels are built without FMA contraction, as numba compiles (no fastmath):
#: there the recursion is the same operations in the same order, so the same bits.
_SAME_BITS = platform.machine().lower() in ("x86_64", "amd64")


def _assert_scipy_equal(got: np.ndarray, ref: np.ndarray) -> None:
    if _SAME_BITS:
        np.testing.assert_array_equal(got, ref)
    else:  # FMA elsewhere: ≤ a few ulp per section; 1e-12 of the peak is ~1000× that
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5, 7])
@pytest.mark.parametrize("band", [(0.0, 0.2), (0.03, 0.08)])
def test_sosfilt_inplace_is_scipys_sosfilt(order, band):
    # low-pass orders 1-7 give 1-4 sections, band-pass 1-7: every grouping of four, two
    # and one sections
    rng = np.random.default_rng(order)
    lo, hi = band
    sos = (signal.butter(order, hi, btype="lowpass", output="sos") if lo == 0 else
           signal.butter(order, [lo, hi], btype="bandpass", output="sos"))
    x = rng.standard_normal(20_000)
    ref = signal.sosfilt(sos, x)
    got = ck.sosfilt_inplace(sos, x.copy())
    _assert_scipy_equal(got, ref)
    assert np.abs(ref).max() > 0.01  # a filter that passes something


def test_sosfilt_inplace_impulse_response_and_in_place():
    sos = signal.butter(4, [0.03, 0.08], btype="bandpass", output="sos")
    imp = np.zeros(4096)
    imp[0] = 1.0
    buf = imp.copy()
    out = ck.sosfilt_inplace(sos, buf)
    assert out is buf  # in place: no second record-sized array
    _assert_scipy_equal(out, signal.sosfilt(sos, imp))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_quantized_is_numpys_round_times_step(dtype):
    lsb = 2.0**-12
    rng = np.random.default_rng(4)
    x = rng.standard_normal(10_000) * 0.3
    # exact half-steps (ties: numpy rounds them to even) and their neighbours, signed
    ties = (np.arange(-20, 20) + 0.5) * lsb
    x = np.concatenate([x, ties, np.nextafter(ties, np.inf), np.nextafter(ties, -np.inf)])
    ref = (np.round(x / lsb) * lsb).astype(dtype)
    got = ck.quantized(x, lsb, np.empty(x.size, dtype=dtype))
    assert got.dtype == dtype
    np.testing.assert_array_equal(got, ref)  # the same rounding of every sample: same bits
    assert np.unique(got[-120:-80]).size < 40  # ties were rounded (pairs share a value)


def test_peak_and_span_equal_the_per_waveform_loop():
    rng = np.random.default_rng(8)
    waves = [rng.standard_normal(n) * rng.uniform(0.1, 3.0) for n in (5, 1, 300, 40)]
    waves.insert(1, np.zeros(0))  # an event out of view
    waves.append(np.full(7, 0.01))  # never reaches the level
    waves.append(np.zeros(0))
    level = 0.5
    peak, span = _peak_and_span(waves, level)
    for w, p, sp in zip(waves, peak, span, strict=True):
        ref_peak = np.max(np.abs(w)) if w.size else 0.0
        above = np.flatnonzero(np.abs(w) >= level)
        ref_span = int(above[-1]) + 1 if above.size else 0
        assert p == ref_peak  # a max: exact
        assert sp == ref_span
    assert span.max() > 100  # the long waveform ends late
    assert _peak_and_span([np.zeros(0)], level)[0].tolist() == [0.0]
