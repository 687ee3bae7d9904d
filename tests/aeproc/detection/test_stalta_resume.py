"""A compiled STA/LTA pass resumed from its state equals the whole record's, bit for bit.

The reference is the whole record's pass in one block (``chunk_samples=None``), which
test_stalta.py / test_stalta_kernels.py check against ObsPy (``recursive_sta_lta``,
``classic_sta_lta``, ``trigger_onset``) and a naive frozen recursion. Every comparison is
exact (``array_equal``, no tolerance): the resumed pass runs the same operations in the
same order on the same samples, so any difference is a bug, not rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from obspy import Trace, UTCDateTime

from aeproc.core.errors import AeprocError
from aeproc.detection.detector import detect
from aeproc.detection.stalta import (
    StaLtaSpec,
    StaLtaState,
    kernel_blocks,
    kernel_spec,
    onsets,
    onsets_and_states,
    resume,
)
from aeproc.settings import Detection

N, NSTA, NLTA = 12_000, 8, 400


def _record(seed: int, n: int = N) -> np.ndarray:
    """Unit noise with bursts 10–40x (triggers, some longer than 300 samples)."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=n).astype(np.float32)
    for t0 in rng.integers(NLTA // 2, n - 200, 12):
        k = np.arange(min(900, n - t0))
        x[t0:t0 + len(k)] += (rng.uniform(10, 40) * np.sin(0.7 * k) * np.exp(-k / 250.0)
                              ).astype(np.float32)
    return x


def _spec(method: str, max_len: int | None = None) -> StaLtaSpec:
    return StaLtaSpec.checked(method, NSTA, NLTA, (4.0, 1.5), max_len)


def _resumed(x: np.ndarray, state: StaLtaState) -> StaLtaState:
    lo, hi = state.previous
    return state.with_previous(x[lo:hi])


def _whole(x: np.ndarray, spec: StaLtaSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    (_lo, cf, _), *_ = kernel_blocks(x, spec, chunk_samples=None, store=True)
    on, off = onsets(x, nsta=spec.nsta, nlta=spec.nlta, levels=spec.levels,
                     method=spec.method, max_len=spec.max_len, chunk_samples=None)
    return cf, on, off


def _onsets_from(state, x, **kw):
    """onsets(x, **kw) continued from ``state`` (the way detect_split hands it in)."""
    with resume(state):
        return onsets(x, **kw)


@settings(max_examples=40, deadline=None)
@given(method=st.sampled_from(["recursive", "classic", "frozen"]),
       max_len=st.sampled_from([None, 150]),
       seed=st.integers(0, 3),
       at=st.lists(st.integers(0, N), min_size=1, max_size=6),
       chunk=st.sampled_from([None, 97, 1000]))
def test_resumed_pass_equals_the_whole_record(method, max_len, seed, at, chunk):
    x = _record(seed)
    spec = _spec(method, max_len)
    cf, on, off = _whole(x, spec)
    on2, off2, states = onsets_and_states(x, spec, at, chunk_samples=chunk)
    assert np.array_equal(on2, on)
    assert np.array_equal(off2, off)
    for a in at:
        start = _resumed(x, states[a])
        got = np.concatenate([c for _, c, _ in kernel_blocks(x[a:], spec, store=True,
                                                              start=start, chunk_samples=333)]
                             or [np.empty(0)])
        assert np.array_equal(got, cf[a:])  # the function from a, bit for bit
        with resume(start):
            ron, roff = onsets(x[a:], nsta=NSTA, nlta=NLTA, levels=(4.0, 1.5), method=method,
                               max_len=max_len, chunk_samples=chunk)
        keep = on >= a  # triggers switched on before a belong to the samples before
        assert np.array_equal(ron + a, on[keep])
        # off too (a trigger still open at the end closes at the same last sample)
        assert np.array_equal(roff + a, off[keep])


@pytest.mark.parametrize("method", ["recursive", "classic", "frozen"])
def test_resuming_inside_the_warm_up_and_inside_a_trigger(method):
    # the cases a random sweep may miss: resumed where cf is still 0 (the first nlta
    # samples), exactly at a trigger, one sample into it, in its middle and at its last
    x = _record(5)
    spec = _spec(method)
    cf, on, off = _whole(x, spec)
    assert len(on) >= 3
    long = int(np.argmax(off - on))
    assert off[long] - on[long] >= 20  # a trigger long enough to resume in its middle
    at = [1, NLTA // 2, NLTA - 1, NLTA, int(on[long]), int(on[long]) + 1,
          int((on[long] + off[long]) // 2), int(off[long]), int(off[long]) + 1]
    _, _, states = onsets_and_states(x, spec, at, chunk_samples=512)
    for a in at:
        start = _resumed(x, states[a])
        with resume(start):
            ron, roff = onsets(x[a:], nsta=NSTA, nlta=NLTA, levels=(4.0, 1.5), method=method)
        keep = on >= a
        assert np.array_equal(ron + a, on[keep]), a
        assert np.array_equal(roff + a, off[keep]), a
        got = np.concatenate([c for _, c, _ in kernel_blocks(x[a:], spec, store=True,
                                                              start=start)])
        assert np.array_equal(got, cf[a:]), a


def test_the_state_at_the_record_end_and_a_fresh_state():
    x = _record(6)
    spec = _spec("frozen")
    _, _, states = onsets_and_states(x, spec, [0, N])
    assert states[N].sample == N
    assert states[0].sample == 0
    assert states[0].record_samples == N
    with resume(states[0]):
        on, off = onsets(x, nsta=NSTA, nlta=NLTA, levels=(4.0, 1.5), method="frozen")
    ref = onsets(x, nsta=NSTA, nlta=NLTA, levels=(4.0, 1.5), method="frozen")
    assert np.array_equal(on, ref[0])
    assert np.array_equal(off, ref[1])


def test_resume_hands_the_state_to_the_detector():
    # detect() runs its own onsets(): resume() gives it the state; the hits it finds on
    # the samples from a are the whole record's hits triggered there (trigger samples)
    x = _record(7)
    fs = 1e5
    s = Detection().with_options(method="recursive_stalta", sta_s=NSTA / fs,
                                 lta_s=NLTA / fs, thr_on=4.0, thr_off=1.5)
    spec = kernel_spec(s, fs=fs)
    assert spec == _spec("frozen", spec.max_len)
    hdr = {"sampling_rate": fs, "starttime": UTCDateTime(0)}
    whole = detect(Trace(x, header=hdr), s)["trigger_sample"].to_numpy()
    on, _ = onsets(x, nsta=spec.nsta, nlta=spec.nlta, levels=spec.levels, method="frozen",
                   max_len=spec.max_len)
    assert np.array_equal(whole, on)  # kernel_spec is the detector's own pass
    a = int(on[2]) + 3  # inside the third trigger
    _, _, states = onsets_and_states(x, spec, [a])
    with resume(states[a]):
        part = detect(Trace(x[a:], header=hdr), s)["trigger_sample"].to_numpy()
    assert np.array_equal(part + a, whole[whole >= a])
    with resume(None):  # no state: a fresh pass (different at this start: warm-up)
        fresh = detect(Trace(x[a:], header=hdr), s)["trigger_sample"].to_numpy()
    assert not np.array_equal(fresh + a, whole[whole >= a])


def test_kernel_spec_maps_every_stalta_method():
    fs = 1e6
    base = Detection().with_options(sta_s=2e-5, lta_s=2e-3, thr_on=5.0, thr_off=2.0,
                                     max_len_s=1e-3)
    for method, freeze, want in (("recursive_stalta", True, "frozen"),
                                 ("recursive_stalta", False, "recursive"),
                                 ("classic_stalta", False, "classic")):
        spec = kernel_spec(base.with_options(method=method, freeze_lta=freeze), fs=fs)
        assert spec == StaLtaSpec(want, 20, 2000, (5.0, 2.0), 1000)
    with pytest.raises(AeprocError, match="method = 'threshold' has no STA/LTA pass"):
        kernel_spec(Detection(), fs=fs)


# --- what is refused --------------------------------------------------------------------


def test_resume_serves_one_pass_only():
    x = _record(8)
    spec = _spec("recursive")
    _, _, states = onsets_and_states(x, spec, [500])
    kw = {"nsta": NSTA, "nlta": NLTA, "levels": (4.0, 1.5)}
    with resume(states[500]):
        onsets(x[500:], **kw)
        with pytest.raises(AeprocError, match="used by an earlier onsets call"):
            onsets(x[500:], **kw)
    onsets(x, **kw)  # outside: no state pending


@pytest.mark.parametrize(("change", "match"), [
    ({"levels": (5.0, 1.5)}, r"the state is of the pass StaLtaSpec\(method='recursive'"),
    ({"nlta": NLTA + 1}, "the state is of the pass"),
])
def test_a_state_of_another_pass_is_refused(change, match):
    x = _record(9)
    _, _, states = onsets_and_states(x, _spec("recursive"), [700])
    kw = {"nsta": NSTA, "nlta": NLTA, "levels": (4.0, 1.5), **change}
    with pytest.raises(AeprocError, match=match):
        _onsets_from(states[700], x[700:], **kw)


def test_state_checks_one_line():
    x = _record(10)
    _, _, states = onsets_and_states(x, _spec("classic"), [700])
    kw = {"nsta": NSTA, "nlta": NLTA, "levels": (4.0, 1.5), "method": "classic"}
    cases = [
        (lambda: _onsets_from(states[700], x[700:], **kw), "needs the 400 samples before it"),
        (lambda: states[700].with_previous(x[:10]), r"400 samples \(record\[300:700\]\)"),
        (lambda: _onsets_from(_resumed(x, states[700]), np.r_[x, x], **kw),
         "cannot continue over"),
        (lambda: _onsets_from("state", x, **kw), "start must be an aeproc"),
        (lambda: onsets_and_states(x, _spec("classic"), [N + 1]), r"at must lie in \[0, "),
        (lambda: StaLtaSpec.checked("fast", NSTA, NLTA, (4.0, 1.5)), "Unknown STA/LTA"),
        (lambda: StaLtaSpec.checked("frozen", NSTA, NLTA, (4.0, 1.5), 0), "max_len must be"),
    ]
    for call, match in cases:
        with pytest.raises(AeprocError, match=match) as err:
            call()
        assert "\n" not in str(err.value)
    lo, hi = states[700].previous
    assert (lo, hi) == (300, 700)
    assert _spec("frozen") == StaLtaSpec("frozen", NSTA, NLTA, (4.0, 1.5), None)


# --- the frozen LTA's flat-start rule: a property of the samples, not of the blocks -------


def _first_subnormal(nlta: int) -> int:
    """The first sample ≥ nlta of an all-zero start at which the frozen LTA (seed 1e-300,
    ``lta ← c·0 + (1 − c)·lta``, the kernel's arithmetic) falls below the smallest normal
    float64 — a naive Python loop, independent of the kernel."""
    c, lta, i = 1.0 / nlta, 1e-300, 0
    tiny = np.finfo(np.float64).tiny
    while True:
        lta = c * 0.0 + (1 - c) * lta
        if i >= nlta and lta < tiny:
            return i
        i += 1


@pytest.mark.parametrize("chunk", [None, 64, 1000, 5000])
def test_frozen_flat_start_boundary_is_the_same_for_every_block(chunk):
    nlta = 100
    first = _first_subnormal(nlta)
    assert 17 * nlta < first < 18 * nlta  # ln(1e-300 / 2.2e-308) = 17.6 LTA lengths
    noise = np.random.default_rng(11).normal(size=2000)
    ok = np.concatenate([np.zeros(first), noise])  # sample `first` is noise: defined
    on, _ = onsets(ok, nsta=5, nlta=nlta, levels=(4.0, 1.5), method="frozen",
                   chunk_samples=chunk)
    assert len(on) >= 1
    assert on[0] == first
    bad = np.concatenate([np.zeros(first + 1), noise])  # one flat sample more: refused
    with pytest.raises(AeprocError, match="the LTA is zero"):
        onsets(bad, nsta=5, nlta=nlta, levels=(4.0, 1.5), method="frozen", chunk_samples=chunk)
