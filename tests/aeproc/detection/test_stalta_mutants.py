"""Gaps found by mutation testing of ``aeproc/detection/stalta.py`` (docs/mutation.md).

The Python layer only: the numba kernels (``_stalta_kernels.py``) cannot be mutated by
mutmut's trampolines and are covered by the ObsPy and naive-reference property tests of
``test_stalta.py`` / ``test_stalta_kernels.py``. The references here are ObsPy's
``recursive_sta_lta``, ``classic_sta_lta`` and ``trigger_onset`` and a frozen-LTA recursion
written from the module docstring with the documented limit (10 LTA lengths) as a literal.
Every comparison is exact (tolerance 0): the kernels do ObsPy's operations in its order.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from obspy.signal.trigger import classic_sta_lta, recursive_sta_lta, trigger_onset

from aeproc.core.errors import AeprocError
from aeproc.detection import stalta
from aeproc.detection.stalta import (
    FREEZE_LIMIT_LTA,
    characteristic,
    check_stalta,
    iter_characteristic,
    iter_frozen_characteristic,
    onsets,
)


def _full(msg: str) -> str:
    """A pattern matching exactly ``msg`` (the whole message, nothing more)."""
    return "^" + re.escape(msg) + "$"


def _obspy_picks(cf, levels, max_len=None):
    p = trigger_onset(cf, *levels, max_len=9e99 if max_len is None else max_len)
    return [tuple(map(int, r)) for r in np.asarray(p).reshape(-1, 2)]


def _picks(on, off):
    return list(zip(on.tolist(), off.tolist(), strict=True))


def _naive_frozen(x, nsta, nlta, thr_on, thr_off):
    """Frozen-LTA function from the docstring; the release after 10 LTA lengths is a literal."""
    cs, cl = 1.0 / nsta, 1.0 / nlta
    limit = math.ceil(10 * nlta)  # the documented FREEZE_LIMIT_LTA, written out
    sta, lta, trig, held = 0.0, 1e-300, False, 0
    cf = np.zeros(len(x))
    for i, v in enumerate(np.asarray(x, dtype=np.float64).tolist()):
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


def _noise(n, seed=0):
    return np.random.default_rng(seed).normal(size=n)


# --- validation: values and whole messages ------------------------------------------


def test_check_stalta_accepts_integers_and_integral_floats():
    assert check_stalta(1, 2, "recursive") == (1, 2)
    out = check_stalta(3.0, 40.0, "classic")
    assert out == (3, 40)
    assert all(type(v) is int for v in out)


@pytest.mark.parametrize(
    ("nsta", "nlta", "msg"),
    [(True, 10, "nsta must be an integer ≥ 1 sample, got True"),
     (2.5, 10, "nsta must be an integer ≥ 1 sample, got 2.5"),
     (0, 10, "nsta must be an integer ≥ 1 sample, got 0"),
     (2, False, "nlta must be an integer ≥ 1 sample, got False"),
     (2, 10.5, "nlta must be an integer ≥ 1 sample, got 10.5"),
     (2, 0, "nlta must be an integer ≥ 1 sample, got 0"),
     (5, 5, "nsta must be < nlta, got nsta=5 ≥ nlta=5 samples"),
     (6, 5, "nsta must be < nlta, got nsta=6 ≥ nlta=5 samples")],
)  # fmt: skip
def test_check_stalta_messages(nsta, nlta, msg):
    with pytest.raises(AeprocError, match=_full(msg)):
        check_stalta(nsta, nlta, "recursive")


@pytest.mark.parametrize("method", ["frozen", "RECURSIVE", "sta_lta"])
def test_unknown_method_lists_the_choices(method):
    msg = f"Unknown STA/LTA method {method!r}, must be one of: recursive, classic"
    with pytest.raises(AeprocError, match=_full(msg)):
        characteristic(_noise(200), nsta=2, nlta=20, method=method)
    if method != "frozen":  # onsets also takes "frozen" (the recursive function, frozen)
        with pytest.raises(AeprocError, match=_full(msg)):
            onsets(_noise(200), nsta=2, nlta=20, levels=(3, 1), method=method)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -1.0])
def test_warmup_lta_is_validated_by_every_entry_point(bad):
    msg = f"warmup_lta must be finite and ≥ 0, got {bad!r}"
    x = _noise(300)
    with pytest.raises(AeprocError, match=_full(msg)):
        characteristic(x, nsta=2, nlta=20, warmup_lta=bad)
    with pytest.raises(AeprocError, match=_full(msg)):
        onsets(x, nsta=2, nlta=20, levels=(3, 1), warmup_lta=bad)
    # 0 and fractions are allowed and change nothing (the state is carried)
    cf = recursive_sta_lta(x, 2, 20)
    for ok in (0.0, 0.5):
        assert np.array_equal(characteristic(x, nsta=2, nlta=20, warmup_lta=ok), cf)
        on, off = onsets(x, nsta=2, nlta=20, levels=(3, 1), warmup_lta=ok)
        assert _picks(on, off) == _obspy_picks(cf, (3, 1))


@pytest.mark.parametrize("bad", [True, 2.5, 0, -3])
def test_max_len_is_an_integer_of_at_least_one_sample(bad):
    msg = f"max_len must be an integer ≥ 1 sample or None, got {bad!r}"
    with pytest.raises(AeprocError, match=_full(msg)):
        onsets(_noise(300), nsta=2, nlta=20, levels=(3, 1), max_len=bad)


def test_max_len_one_and_integral_float_follow_trigger_onset():
    x = _noise(4000, seed=3)
    x[2000:2200] *= 15
    cf = recursive_sta_lta(x, 5, 100)
    for max_len in (1, 7.0):
        on, off = onsets(x, nsta=5, nlta=100, levels=(4.0, 1.5), max_len=max_len,
                         chunk_samples=333)
        assert _picks(on, off) == _obspy_picks(cf, (4.0, 1.5), max_len)
        assert len(on) >= 1


# --- defaults -----------------------------------------------------------------------


def test_default_method_is_recursive_and_default_blocks_give_one_function():
    x = _noise(3000, seed=5)
    x[1500:1600] *= 10
    cf = recursive_sta_lta(x, 10, 100)
    assert np.array_equal(characteristic(x, nsta=10, nlta=100), cf)
    on, off = onsets(x, nsta=10, nlta=100, levels=(4.0, 1.5))
    assert _picks(on, off) == _obspy_picks(cf, (4.0, 1.5))
    assert len(on) == 1


def test_onsets_frozen_accepts_recursive_window_checks():
    with pytest.raises(AeprocError, match=_full("nsta must be < nlta, got nsta=9 ≥ nlta=9 "
                                                "samples")):
        onsets(_noise(100), nsta=9, nlta=9, levels=(3, 1), method="frozen")


# --- the frozen LTA -------------------------------------------------------------------


def test_freeze_limit_is_ten_lta_lengths_and_releases_a_long_trigger():
    assert FREEZE_LIMIT_LTA == 10.0  # the documented value
    nsta, nlta = 5, 50
    x = _noise(4000, seed=7)
    x[1000:2000] *= 20  # a trigger of 1000 samples = 20 LTA lengths: the LTA is released
    ref = _naive_frozen(x, nsta, nlta, 4.0, 1.5)
    cf = np.concatenate([c for _, c in iter_frozen_characteristic(
        x, nsta=nsta, nlta=nlta, levels=(4.0, 1.5), chunk_samples=777)])
    assert np.array_equal(cf, ref)
    on, off = onsets(x, nsta=nsta, nlta=nlta, levels=(4.0, 1.5), method="frozen",
                     chunk_samples=777)
    assert _picks(on, off) == _obspy_picks(ref, (4.0, 1.5))
    # the release ends the trigger inside the loud part (about 10 LTA lengths after on)
    assert on[0] == 1000
    assert 1000 + 500 <= off[0] < 2000


def test_frozen_default_blocks_and_levels_are_used():
    x = _noise(5000, seed=8)
    x[2500:2700] *= 25
    ref = _naive_frozen(x, 10, 200, 5.0, 2.0)
    blocks = list(iter_frozen_characteristic(x, nsta=10, nlta=200, levels=(5.0, 2.0)))
    assert [lo for lo, _ in blocks] == [0]  # default block (2**22 samples): one block
    assert np.array_equal(blocks[0][1], ref)


def test_frozen_flat_record_is_refused_by_name():
    x = np.zeros(3000)
    x[-1] = 1.0  # not all equal (no "zero variance" error); the LTA is zero for 2999 samples
    msg = ("STA/LTA of rec is undefined: the LTA is zero (flat, zero-variance samples); "
           "use the threshold detector")
    with pytest.raises(AeprocError, match=_full(msg)):
        onsets(x, nsta=5, nlta=100, levels=(3, 1), method="frozen", chunk_samples=1000,
               name="rec")


def test_frozen_flat_start_does_not_depend_on_the_block_length():
    x = np.concatenate([np.zeros(300), _noise(3000, seed=2)])
    whole = np.concatenate([c for _, c in iter_frozen_characteristic(
        x, nsta=5, nlta=100, levels=(4.0, 1.5), chunk_samples=None)])
    assert np.isfinite(whole).all()
    chunked = np.concatenate([c for _, c in iter_frozen_characteristic(
        x, nsta=5, nlta=100, levels=(4.0, 1.5), chunk_samples=200)])
    assert np.array_equal(chunked, whole)


# --- trigger bookkeeping in the Python layer ------------------------------------------


def test_a_pick_every_other_sample_fills_the_pick_buffer_of_every_block():
    # classic nsta=1, nlta=2: cf_i = 2 x_i² / (x_i² + x_{i-1}²), ≈ 2 on the loud samples
    # and ≈ 0 on the quiet ones: a one-sample trigger every 2 samples, len(block)/2 picks
    x = np.tile([0.1, 10.0], 500)
    cf = classic_sta_lta(x, 1, 2)
    ref = _obspy_picks(cf, (1.5, 1.5))
    assert len(ref) == 500  # every loud sample, from sample 1 (classic head: nlta - 1 = 1)
    for chunk in (None, 2, 3, 10, 101):
        on, off = onsets(x, nsta=1, nlta=2, levels=(1.5, 1.5), method="classic",
                         chunk_samples=chunk)
        assert _picks(on, off) == ref


@pytest.mark.parametrize("method", ["recursive", "classic", "frozen"])
def test_a_trigger_open_at_the_end_closes_at_the_last_sample(method):
    # a burst over the last 100 samples, 30x the noise: the LTA (1000 samples) grows to
    # about 90x the noise power, the STA to 900x: the trigger is still on at the end
    x = _noise(3000, seed=9)
    x[2900:] *= 30
    on, off = onsets(x, nsta=5, nlta=1000, levels=(4.0, 1.5), method=method, chunk_samples=512)
    assert on.dtype == off.dtype == np.int64
    assert off[-1] == 2999
    assert 2900 <= on[-1] < 2910
    if method != "frozen":
        ref = {"recursive": recursive_sta_lta, "classic": classic_sta_lta}[method](x, 5, 1000)
        assert _picks(on, off) == _obspy_picks(ref, (4.0, 1.5))


def test_no_trigger_gives_empty_int64_arrays():
    on, off = onsets(_noise(1000), nsta=5, nlta=100, levels=(50.0, 1.5))
    assert on.dtype == off.dtype == np.int64
    assert on.shape == off.shape == (0,)


def test_iter_characteristic_blocks_tile_the_record():
    x = _noise(1000, seed=4)
    blocks = list(iter_characteristic(x, nsta=5, nlta=50, method="classic", chunk_samples=300))
    assert [(lo, len(c)) for lo, c in blocks] == [(0, 300), (300, 300), (600, 300), (900, 100)]
    assert np.array_equal(np.concatenate([c for _, c in blocks]), classic_sta_lta(x, 5, 50))


def _recording_bar(monkeypatch):
    """Replace stalta's progress bar by one that records its calls; return the record."""
    seen = []

    class Bar:
        def __init__(self, total, *, progress, desc):
            seen.append(("open", total, progress, desc))

        def update(self, k):
            seen.append(("update", k))

        def close(self):
            seen.append(("close",))

    monkeypatch.setattr(stalta, "progress_bar", Bar)
    return seen


def test_progress_bar_counts_every_sample_once(monkeypatch):
    seen = _recording_bar(monkeypatch)
    characteristic(_noise(1000), nsta=5, nlta=50, method="classic", chunk_samples=400,
                   progress=True, name="ch1")
    assert seen == [("open", 1000, True, "classic STA/LTA ch1"), ("update", 400),
                    ("update", 400), ("update", 200), ("close",)]


# --- how samples are read -----------------------------------------------------------


@pytest.mark.parametrize("dtype", [np.float16, np.dtype(">f8"), np.dtype("<u8"), np.bool_])
def test_other_dtypes_are_converted_to_float64(dtype):
    x = np.random.default_rng(6).integers(0, 4, size=2000).astype(dtype)  # bool: 0 or 1
    ref = recursive_sta_lta(x.astype(np.float64), 5, 50)
    assert np.array_equal(characteristic(x, nsta=5, nlta=50, chunk_samples=700), ref)


def test_masked_records_without_gaps_are_read_and_gaps_are_refused_by_name():
    x = _noise(1000, seed=10)
    m = np.ma.MaskedArray(x, mask=np.zeros(1000, dtype=bool))
    assert np.array_equal(characteristic(m, nsta=5, nlta=50, chunk_samples=300),
                          recursive_sta_lta(x, 5, 50))
    m.mask[650] = True
    with pytest.raises(AeprocError, match=r"^ch2 has masked \(gap\) samples, first at sample "
                                          r"650; split it at its gaps first"):
        characteristic(m, nsta=5, nlta=50, chunk_samples=300, name="ch2")


# --- the rare-path errors, whole messages ---------------------------------------------


@pytest.mark.parametrize("method", ["recursive", "classic"])
def test_non_finite_sample_message_with_the_default_name(method):
    x = _noise(1000)
    x[3] = np.inf
    msg = (r"^x holds a non-finite sample at index 3: inf; samples must be "
           r"finite \(remove or mask them\)$")
    with pytest.raises(AeprocError, match=msg):
        characteristic(x, nsta=5, nlta=50, method=method)
    x[3] = 0.0
    x[0] = np.nan  # sample 0, which ObsPy's recursion skips
    with pytest.raises(AeprocError, match=r"^x holds a non-finite sample at index 0: "):
        onsets(x, nsta=5, nlta=50, levels=(3, 1), method=method)


def test_non_finite_sample_is_shown_as_a_plain_number():
    # found by mutation testing: the sample was shown as numpy's repr ('np.float32(nan)')
    x = _noise(1000).astype(np.float32)
    x[3] = np.nan
    msg = ("x holds a non-finite sample at index 3: nan; samples must be finite (remove or "
           "mask them)")
    with pytest.raises(AeprocError, match=_full(msg)):
        characteristic(x, nsta=5, nlta=50)


def test_zero_variance_message():
    msg = ("x has zero variance (all 500 samples equal 3.5); STA/LTA is undefined — use the "
           "threshold detector")
    with pytest.raises(AeprocError, match=_full(msg)):
        characteristic(np.full(500, 3.5), nsta=5, nlta=50, chunk_samples=200)
    with pytest.raises(AeprocError, match=_full(msg)):
        onsets(np.full(500, 3.5), nsta=5, nlta=50, levels=(3, 1), method="frozen")


@pytest.mark.parametrize(("method", "first"), [("recursive", 100), ("classic", 99)])
def test_flat_start_names_the_first_undefined_sample_without_storing_the_function(method,
                                                                                   first):
    # recursive: cf is 0 on samples 0..nlta-1 and 0/0 from nlta; classic: 0 on 0..nlta-2
    # and 0/0 from nlta-1 (ObsPy's conventions)
    x = np.concatenate([np.zeros(3000), _noise(2000, seed=1)])
    msg = (f"STA/LTA of x is undefined from sample {first}: the LTA is zero there (flat, "
           "zero-variance samples); remove the flat part or use the threshold detector")
    with pytest.raises(AeprocError, match=_full(msg)):
        characteristic(x, nsta=10, nlta=100, method=method, chunk_samples=1000)
    with pytest.raises(AeprocError, match=_full(msg)):  # the function is recomputed
        onsets(x, nsta=10, nlta=100, levels=(3, 1), method=method, chunk_samples=1000)


def _recorder(monkeypatch):
    seen = []

    class Bar:
        def __init__(self, total, *, progress, desc):
            seen.append((total, progress, desc))

        def update(self, k):
            pass

        def close(self):
            pass

    monkeypatch.setattr(stalta, "progress_bar", Bar)
    return seen


def test_defaults_of_every_entry_point(monkeypatch):
    # called without method, progress, name or chunk_samples: the documented defaults
    # (recursive, no bar, record "x") reach the pass; values against ObsPy / the reference
    seen = _recorder(monkeypatch)
    x = _noise(2000, seed=11)
    x[1200:1300] *= 12
    cf = recursive_sta_lta(x, 10, 100)
    blocks = list(iter_characteristic(x, nsta=10, nlta=100))
    assert len(blocks) == 1
    assert np.array_equal(blocks[0][1], cf)
    frozen = list(iter_frozen_characteristic(x, nsta=10, nlta=100, levels=(4.0, 1.5)))
    assert np.array_equal(frozen[0][1], _naive_frozen(x, 10, 100, 4.0, 1.5))
    assert np.array_equal(characteristic(x, nsta=10, nlta=100), cf)
    on, _ = onsets(x, nsta=10, nlta=100, levels=(4.0, 1.5))
    assert on.tolist() == [p[0] for p in _obspy_picks(cf, (4.0, 1.5))]
    assert seen == [(2000, False, "recursive STA/LTA x"), (2000, False, "frozen STA/LTA x"),
                    (2000, False, "recursive STA/LTA x"), (2000, False, "recursive STA/LTA x")]
    seen.clear()
    list(iter_frozen_characteristic(x, nsta=10, nlta=100, levels=(4.0, 1.5), progress=True,
                                    name="ch3"))
    onsets(x, nsta=10, nlta=100, levels=(4.0, 1.5), method="frozen", progress=True, name="ch4")
    assert seen == [(2000, True, "frozen STA/LTA ch3"), (2000, True, "frozen STA/LTA ch4")]


def test_a_record_that_is_not_1d_is_named():
    x2 = np.ones((2, 300))
    for kw in ({}, {"name": "rec"}):
        msg = f"{kw.get('name', 'x')} must be 1-D, got shape (2, 300)"
        with pytest.raises(AeprocError, match=_full(msg)):
            characteristic(x2, nsta=2, nlta=20, **kw)
        with pytest.raises(AeprocError, match=_full(msg)):
            list(iter_characteristic(x2, nsta=2, nlta=20, **kw))
        with pytest.raises(AeprocError, match=_full(msg)):
            onsets(x2, nsta=2, nlta=20, levels=(3, 1), **kw)
        with pytest.raises(AeprocError, match=_full(msg)):
            list(iter_frozen_characteristic(x2, nsta=2, nlta=20, levels=(3, 1), **kw))


def test_the_classic_pass_carries_the_last_nlta_samples():
    # the classic kernel's contract (_stalta_kernels.classic): ``prev`` holds the nlta
    # samples before the block. The kernels are compiled without bounds checks, so a
    # shorter buffer is written out of bounds silently: its length is checked here.
    run = stalta._Pass("classic", 5, 50, (3.0, 1.0), None, 1000, "x")
    assert run.prev.shape == (50,)
    assert stalta._Pass("recursive", 5, 50, (3.0, 1.0), None, 1000, "x").prev.shape == (1,)


def test_characteristic_is_float64_for_float32_and_integer_records():
    x = _noise(1000, seed=12)
    for dtype in (np.float32, np.int16):
        y = (x * 100).astype(dtype)
        cf = characteristic(y, nsta=5, nlta=50, chunk_samples=300)
        assert cf.dtype == np.float64
        assert np.array_equal(cf, recursive_sta_lta(y.astype(np.float64), 5, 50))


@pytest.mark.parametrize(("method", "first"), [("recursive", 100), ("classic", 99)])
@pytest.mark.parametrize("chunk", [50, "first"])
def test_flat_start_longer_than_a_block_names_the_first_undefined_sample(method, first, chunk):
    # blocks shorter than the head, or a block starting exactly at the first undefined
    # sample: the search must start at the block's first sample (lo > 0), not later
    chunk = first if chunk == "first" else chunk
    x = np.concatenate([np.zeros(3000), _noise(2000, seed=1)])
    with pytest.raises(AeprocError, match=rf"^STA/LTA of x is undefined from sample {first}:"):
        characteristic(x, nsta=10, nlta=100, method=method, chunk_samples=chunk)


# --- second run (2026-12-25, the resumable pass): gaps it found ----------------------
# Exact comparisons only (tolerance 0): integer specs, sample indices, dtypes, the
# progress bar's block sizes (the blocks the docstrings define) and whole messages.


def _pass_spec(method="recursive", max_len=None):
    return stalta.StaLtaSpec.checked(method, 5, 50, (4.0, 1.5), max_len)


def test_spec_unknown_method_message_lists_the_three_choices():
    msg = "Unknown STA/LTA method 'fast', must be one of: recursive, classic, frozen"
    with pytest.raises(AeprocError, match=_full(msg)):
        stalta.StaLtaSpec.checked("fast", 5, 50, (4.0, 1.5))


def test_kernel_spec_windows_of_one_sample_and_their_messages():
    from aeproc.settings import Detection

    fs = 1e6
    s = Detection().with_options(method="recursive_stalta", sta_s=1 / fs, lta_s=2 / fs,
                                 max_len_s=1 / fs, thr_on=5.0, thr_off=2.0)
    # one sample is allowed for every window (round(1e-6 s · 1 MHz) = 1)
    assert stalta.kernel_spec(s, fs=fs) == stalta.StaLtaSpec("frozen", 1, 2, (5.0, 2.0), 1)
    for key in ("sta_s", "lta_s", "max_len_s"):
        v = 0.4 / fs  # 0.4 samples: rounds to 0, below the minimum of 1 sample
        msg = (f"{key}={v!r} s is 0.4 samples at fs=1e+06 Hz; it must round to at least 1 "
               "sample(s)")
        with pytest.raises(AeprocError, match=_full(msg)):
            stalta.kernel_spec(s.with_options(**{key: v}), fs=fs)
    msg = ("kernel_spec: method = 'threshold' has no STA/LTA pass; use 'recursive_stalta' or "
           "'classic_stalta'")
    with pytest.raises(AeprocError, match=_full(msg)):
        stalta.kernel_spec(Detection(), fs=fs)


@pytest.mark.parametrize("method", ["recursive", "classic", "frozen"])
def test_states_carry_the_spec_they_were_given(method):
    # the state's spec is the pass's own: nsta and max_len included (a state of a pass
    # with another nsta or max_len is refused)
    x = _noise(3000, seed=13)
    x[1500:1700] *= 20
    spec = stalta.StaLtaSpec.checked(method, 7, 60, (4.0, 1.5), 40)
    _, _, states = stalta.onsets_and_states(x, spec, [1000])
    assert states[1000].spec == spec
    start = states[1000]
    lo, hi = start.previous
    start = start.with_previous(x[lo:hi])
    for kw in ({"nsta": 6, "max_len": 40}, {"nsta": 7, "max_len": 41}, {"nsta": 7}):
        with pytest.raises(AeprocError, match=r"^start: the state is of the pass "), \
                stalta.resume(start):
            onsets(x[1000:], nlta=60, levels=(4.0, 1.5), method=method, **kw)


def test_onsets_and_states_without_a_trigger_gives_int64():
    on, off, _ = stalta.onsets_and_states(_noise(1000), _pass_spec(), [500])
    assert on.dtype == off.dtype == np.int64
    assert on.shape == off.shape == (0,)


def test_start_messages_whole():
    x = _noise(2000, seed=14)
    msg = "start must be an aeproc.detection.stalta.StaLtaState, got str"
    with pytest.raises(AeprocError, match=_full(msg)):
        list(stalta.kernel_blocks(x, _pass_spec(), start="state"))
    _, _, states = stalta.onsets_and_states(x, _pass_spec("classic"), [700])
    msg = ("start: the classic state at sample 700 needs the 50 samples before it; add them "
           "with StaLtaState.with_previous(record[lo:hi]), (lo, hi) = .previous")
    with pytest.raises(AeprocError, match=_full(msg)), stalta.resume(states[700]):
        onsets(x[700:], nsta=5, nlta=50, levels=(4.0, 1.5), method="classic")


def test_resume_twice_message_whole():
    x = _noise(2000, seed=15)
    _, _, states = stalta.onsets_and_states(x, _pass_spec(), [500])
    msg = ("resume: the STA/LTA state was used by an earlier onsets call; a state continues "
           "one pass (one gap-free trace per resume)")
    with stalta.resume(states[500]):
        onsets(x[500:], nsta=5, nlta=50, levels=(4.0, 1.5))
        with pytest.raises(AeprocError, match=_full(msg)):
            onsets(x[500:], nsta=5, nlta=50, levels=(4.0, 1.5))


@pytest.mark.parametrize(("at", "got"), [([-1], -1), ([-2, 5], -2), ([0, 1001], 1001),
                                         ([1001], 1001)])
def test_onsets_and_states_names_the_sample_out_of_range(at, got):
    msg = f"onsets_and_states: at must lie in [0, 1000] (the samples of x), got {got}"
    with pytest.raises(AeprocError, match=_full(msg)):
        stalta.onsets_and_states(_noise(1000), _pass_spec(), at)


def test_onsets_and_states_names_the_record_and_reads_every_block_at_its_place():
    x = _noise(1000, seed=16)
    for kw, nm in (({}, "x"), ({"name": "ch5"}, "ch5")):
        msg = f"{nm} must be 1-D, got shape (2, 500)"
        with pytest.raises(AeprocError, match=_full(msg)):
            stalta.onsets_and_states(x.reshape(2, 500), _pass_spec(), [0], **kw)
        y = x.copy()
        y[0] = np.nan  # sample 0 (the recursion skips it: only the block-0 scan finds it)
        with pytest.raises(AeprocError, match=_full(
                f"{nm} holds a non-finite sample at index 0: nan; samples must be finite "
                "(remove or mask them)")):
            stalta.onsets_and_states(y, _pass_spec(), [300], chunk_samples=400, **kw)
        y = x.copy()
        y[650] = np.inf  # in the third block (edges 0, 300, 400, 800): index on the record
        with pytest.raises(AeprocError, match=_full(
                f"{nm} holds a non-finite sample at index 650: inf; samples must be finite "
                "(remove or mask them)")):
            stalta.onsets_and_states(y, _pass_spec(), [300], chunk_samples=400, **kw)
        m = np.ma.MaskedArray(x, mask=np.zeros(1000, dtype=bool))
        m.mask[650] = True
        with pytest.raises(AeprocError, match=rf"^{nm} has masked \(gap\) samples, first at "
                                              r"sample 650; split it at its gaps first"):
            stalta.onsets_and_states(m, _pass_spec(), [300], chunk_samples=400, **kw)


def test_progress_of_the_resumable_passes_and_their_blocks(monkeypatch):
    # the bar of onsets_and_states counts every sample once, in its blocks (cut at the
    # chunk edges 0, 400, 800 and at the state samples 300); onsets / iter_frozen pass
    # their chunk_samples on (the bar sees their blocks); kernel_blocks' defaults: no bar
    seen = _recording_bar(monkeypatch)
    x = _noise(1000, seed=17)
    stalta.onsets_and_states(x, _pass_spec(), [300], chunk_samples=400)
    assert seen == [("open", 1000, False, "recursive STA/LTA x"), ("update", 300),
                    ("update", 100), ("update", 400), ("update", 200), ("close",)]
    seen.clear()
    stalta.onsets_and_states(x, _pass_spec(), [], chunk_samples=400, progress=True, name="c")
    assert seen[0] == ("open", 1000, True, "recursive STA/LTA c")
    seen.clear()
    onsets(x, nsta=5, nlta=50, levels=(4.0, 1.5), chunk_samples=400)
    assert [s[1] for s in seen if s[0] == "update"] == [400, 400, 200]
    seen.clear()
    blocks = list(iter_frozen_characteristic(x, nsta=5, nlta=50, levels=(4.0, 1.5),
                                             chunk_samples=400))
    assert [lo for lo, _ in blocks] == [0, 400, 800]
    seen.clear()
    out = list(stalta.kernel_blocks(x, _pass_spec()))
    assert seen[0] == ("open", 1000, False, "recursive STA/LTA x")
    assert [len(cf) for _, cf, _ in out] == [0, 0]  # store=False: no function kept
    with pytest.raises(AeprocError, match=_full("x must be 1-D, got shape (2, 500)")):
        list(stalta.kernel_blocks(x.reshape(2, 500), _pass_spec()))
