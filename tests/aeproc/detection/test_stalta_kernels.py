"""The compiled STA/LTA kernels (aeproc.detection._stalta_kernels) against ObsPy and a naive
frozen-LTA reference: float32 read directly, any block length gives the whole record, the
fused on/off logic gives ``trigger_onset``'s picks, and bad samples are still named."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from obspy.signal.trigger import classic_sta_lta, recursive_sta_lta, trigger_onset

from aeproc.core.errors import AeprocError
from aeproc.detection.stalta import (
    FREEZE_LIMIT_LTA,
    characteristic,
    iter_frozen_characteristic,
    onsets,
)

REF = {"recursive": recursive_sta_lta, "classic": classic_sta_lta}


def _record(n: int, seed: int, *, fs: float = 1e6, rate_per_s: float = 300.0) -> np.ndarray:
    """AE-like float64 record: 1 mV noise with decaying 150 kHz bursts (~300 hits/s)."""
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=1e-3, size=n)
    t = np.arange(600) / fs
    burst = np.sin(2 * np.pi * 150e3 * t) * np.exp(-t / 100e-6)
    for k in rng.integers(0, max(n - len(t), 1), max(int(rate_per_s * n / fs), 1)):
        seg = x[k : k + len(t)]
        seg += rng.uniform(0.005, 0.1) * burst[: len(seg)]
    return x


def _picks(on: np.ndarray, off: np.ndarray) -> list[tuple[int, int]]:
    return list(zip(on.tolist(), off.tolist(), strict=True))


def _obspy_picks(cf: np.ndarray, levels: tuple[float, float], max_len: int | None) -> list:
    p = trigger_onset(cf, *levels, max_len=9e99 if max_len is None else max_len)
    return [tuple(map(int, r)) for r in np.asarray(p).reshape(-1, 2)]


def _naive_frozen(x: np.ndarray, nsta: int, nlta: int, thr_on: float, thr_off: float):
    """The frozen-LTA function written from its definition, one Python float at a time."""
    cs, cl = 1.0 / nsta, 1.0 / nlta
    limit = np.ceil(FREEZE_LIMIT_LTA * nlta)
    sta, lta, trig, held = 0.0, 1e-300, False, 0
    cf = np.zeros(len(x))
    for i, v in enumerate(x.astype(np.float64).tolist()):
        sta = cs * (v * v) + (1.0 - cs) * sta
        if not trig or held >= limit:
            lta = cl * (v * v) + (1.0 - cl) * lta
        c = sta / lta if i >= nlta else 0.0
        cf[i] = c
        if not trig:
            trig, held = c >= thr_on, 0
        elif c < thr_off:
            trig = False
        else:
            held += 1
    return cf


# --- float32 read directly -----------------------------------------------------------


@pytest.mark.parametrize("method", ["recursive", "classic"])
def test_float32_record_against_obspy(method):
    x64 = _record(200_000, seed=3)
    x32 = x64.astype(np.float32)
    cf = characteristic(x32, nsta=50, nlta=1000, method=method, chunk_samples=30_011)
    # the same float64 values ObsPy computes on (its own float64 copy): bit for bit
    assert np.array_equal(cf, REF[method](x32, 50, 1000))
    # against the float64 record before its rounding to float32: each sample changes by
    # ≤ 2⁻²⁴ relative, its square by ≤ 2⁻²³, the STA and LTA (positive weighted sums of
    # squares) each by ≤ 2⁻²³, their ratio by ≤ 2⁻²² ≈ 2.4e-7; + 1e-9 for the running sums'
    # round-off in the classic function (ObsPy's too: its C code updates sums)
    ref = REF[method](x64, 50, 1000)
    m = slice(1000, None)
    err = np.max(np.abs(cf[m] / ref[m] - 1))
    assert err <= 2.0**-22 + 1e-9
    assert err > 1e-9  # the float32 rounding is really there (not the float64 record)


@pytest.mark.parametrize("dtype", [np.int32, np.dtype(">f4"), np.int16])
def test_integer_and_byte_swapped_records(dtype):
    x = np.round(_record(50_000, seed=5) * 2e4).astype(dtype)
    cf = characteristic(x, nsta=30, nlta=600, chunk_samples=7777)
    assert np.array_equal(cf, recursive_sta_lta(x.astype(np.float64), 30, 600))


# --- the fused trigger logic ---------------------------------------------------------


@pytest.mark.parametrize("method", ["recursive", "classic"])
@pytest.mark.parametrize("max_len", [None, 150])
def test_onsets_on_an_ae_record_equal_trigger_onset(method, max_len):
    x = _record(600_000, seed=11).astype(np.float32)  # 0.6 s at 1 MHz, ~180 bursts
    levels = (4.0, 1.5)
    ref = _obspy_picks(REF[method](x, 50, 1000), levels, max_len)
    assert len(ref) > 100  # really triggers, many times
    chunk = 4099  # ~150 block edges: triggers open across them
    crossing = sum(on // chunk != off // chunk for on, off in ref)
    assert crossing >= 5
    for c in (None, chunk):
        on, off = onsets(x, nsta=50, nlta=1000, levels=levels, method=method,
                         max_len=max_len, chunk_samples=c)  # fmt: skip
        assert _picks(on, off) == ref


def test_frozen_equals_naive_reference_and_trigger_onset():
    x = _record(40_000, seed=2, rate_per_s=2000).astype(np.float32)
    nsta, nlta, levels = 20, 500, (4.0, 1.5)
    ref = _naive_frozen(x, nsta, nlta, *levels)
    cf = np.concatenate([c for _, c in iter_frozen_characteristic(
        x, nsta=nsta, nlta=nlta, levels=levels, chunk_samples=3001)])  # fmt: skip
    assert np.array_equal(cf, ref)  # same float64 operations: tolerance 0
    for max_len in (None, 60):
        want = _obspy_picks(ref, levels, max_len)
        assert len(want) > 20
        on, off = onsets(x, nsta=nsta, nlta=nlta, levels=levels, method="frozen",
                         max_len=max_len, chunk_samples=1234)  # fmt: skip
        assert _picks(on, off) == want


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 6000),  # one sample is a zero-variance record (an error)
    chunk=st.integers(1, 7000),
    method=st.sampled_from(["recursive", "classic", "frozen"]),
    max_len=st.one_of(st.none(), st.integers(1, 300)),
    thr_on=st.floats(1.0, 6.0),
    off_frac=st.floats(0.2, 1.0),
)
def test_chunked_equals_whole_and_obspy(seed, n, chunk, method, max_len, thr_on, off_frac):
    x = _record(n, seed, rate_per_s=3000).astype(np.float32)
    nsta, nlta = 10, 200
    levels = (thr_on, thr_on * off_frac)
    kw = {"nsta": nsta, "nlta": nlta, "levels": levels, "method": method, "max_len": max_len}
    whole = onsets(x, chunk_samples=None, **kw)
    parts = onsets(x, chunk_samples=chunk, **kw)
    assert _picks(*parts) == _picks(*whole)
    if method == "frozen":
        cf = _naive_frozen(x, nsta, nlta, *levels)
    elif method == "classic" and n < nlta:
        cf = np.zeros(n)  # ObsPy refuses records shorter than the LTA; none triggers
    else:
        cf = REF[method](x, nsta, nlta)
        if n <= nlta:
            cf[:] = 0.0  # ObsPy leaves these unset; aeproc: 0, no trigger in the first nlta
    assert _picks(*whole) == _obspy_picks(cf, levels, max_len)


# --- bad samples are still named ----------------------------------------------------


@pytest.mark.parametrize("method", ["recursive", "classic", "frozen"])
@pytest.mark.parametrize(("where", "value"), [(0, np.nan), (5000, np.inf), (9999, -np.inf)])
def test_non_finite_sample_named(method, where, value):
    x = _record(10_000, seed=1).astype(np.float32)
    x[where] = value  # sample 0 too, which ObsPy's recursion skips
    with pytest.raises(AeprocError, match=rf"non-finite sample at index {where}: "):
        onsets(x, nsta=10, nlta=100, levels=(4, 1.5), method=method, chunk_samples=3000)


def test_flat_block_after_signal_is_not_an_error():
    # the LTA of a flat stretch after signal stays > 0: a function, no error
    x = _record(20_000, seed=4)
    x[8000:16000] = 0.0
    cf = characteristic(x, nsta=10, nlta=100, chunk_samples=5000)
    assert np.array_equal(cf, recursive_sta_lta(x, 10, 100))
