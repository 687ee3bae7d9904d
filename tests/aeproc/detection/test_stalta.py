"""STA/LTA: characteristic functions and onsets against ObsPy on ObsPy's own real test
records, chunked = whole within the stated bound, and bad input."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from obspy import Trace, UTCDateTime, read
from obspy.signal.trigger import (
    classic_sta_lta,
    recursive_sta_lta,
    trigger_onset,
)

from aeproc.core.errors import AeprocError
from aeproc.detection.detector import detect
from aeproc.detection.stalta import characteristic, onsets

OBSPY_DATA = Path(__import__("obspy").__file__).parent / "signal" / "tests" / "data"


@pytest.fixture(scope="module")
def manz() -> np.ndarray:
    """ObsPy's 'manz_waldk.a01' test record (200 Hz, 120 000 samples), as ObsPy's tests load it."""
    with gzip.open(OBSPY_DATA / "manz_waldk.a01.gz") as f:
        return np.loadtxt(f, dtype=np.float32)


@pytest.fixture(scope="module")
def uh1() -> Trace:
    """ObsPy's BW.UH1 SHZ record (50 Hz, 11 517 samples) of its coincidence-trigger test."""
    return read(str(OBSPY_DATA / "BW.UH1._.SHZ.D.2010.147.cut.slist.gz"))[0]


REF = {"recursive": recursive_sta_lta, "classic": classic_sta_lta}


@pytest.mark.parametrize("method", ["recursive", "classic"])
def test_whole_record_is_obspy_bit_for_bit(manz, method):
    cf = characteristic(manz, nsta=5, nlta=10 * 5, method=method, chunk_samples=None)
    assert np.array_equal(cf, REF[method](manz, 5, 50))  # one block = ObsPy's call


@pytest.mark.parametrize("chunk", [1000, 7919, 50_000])
def test_chunked_recursive_within_bound(manz, chunk):
    ref = recursive_sta_lta(manz, 20, 400)
    cf = characteristic(manz, nsta=20, nlta=400, method="recursive", chunk_samples=chunk)
    # the recursion's state is carried from block to block: the whole-record function,
    # bit for bit (tolerance 0: same operations in the same order as ObsPy's C code)
    assert np.array_equal(cf, ref)


def test_warmup_error_obeys_the_stated_bound(manz):
    # the bound is now 0: blocks carry the filters' state, so warm-up no longer matters
    # (warmup_lta is accepted and unused); tiny blocks, a block of 1, every warm-up
    ref = recursive_sta_lta(manz[:20_000], 20, 400)
    for k, chunk in ((0.0, 10_000), (1.0, 401), (40.0, 1)):
        cf = characteristic(manz[:20_000], nsta=20, nlta=400, chunk_samples=chunk,
                            warmup_lta=k)  # fmt: skip
        assert np.array_equal(cf, ref)


@pytest.mark.parametrize("chunk", [500, 4096])
def test_chunked_classic_within_round_off(uh1, chunk):
    ref = classic_sta_lta(uh1.data, 5, 100)
    cf = characteristic(uh1.data, nsta=5, nlta=100, method="classic", chunk_samples=chunk)
    # the running sums and the last nlta samples are carried across blocks: ObsPy's
    # function bit for bit (tolerance 0), where block restarts used to drift by ~1e-9
    assert np.array_equal(cf, ref)


@pytest.mark.parametrize("method", ["recursive", "classic"])
@pytest.mark.parametrize("chunk", [None, 500, 3001])
@pytest.mark.parametrize("max_len", [None, 20])
def test_onsets_identical_to_obspy(uh1, method, chunk, max_len):
    x = uh1.data
    nsta, nlta = 5, 100  # 0.1 s and 2 s at 50 Hz
    ref = trigger_onset(REF[method](x, nsta, nlta), 2.5, 1.0, max_len=9e99 if max_len is None
                        else max_len)  # fmt: skip
    on, off = onsets(x, nsta=nsta, nlta=nlta, levels=(2.5, 1.0), method=method,
                     max_len=max_len, chunk_samples=chunk)  # fmt: skip
    ref = np.asarray(ref).reshape(-1, 2)
    assert len(ref) >= 50  # the record really triggers, many times across block edges
    assert on.tolist() == ref[:, 0].tolist()
    assert off.tolist() == ref[:, 1].tolist()


def test_onsets_on_manz_across_many_blocks(manz):
    ref = np.asarray(trigger_onset(recursive_sta_lta(manz, 40, 1200), 3.0, 1.0)).reshape(-1, 2)
    on, off = onsets(manz, nsta=40, nlta=1200, levels=(3.0, 1.0), chunk_samples=2000)
    assert len(ref) >= 1
    assert np.array_equal(np.column_stack([on, off]), ref)


def test_detect_stalta_matches_obspy_trace_trigger(uh1):
    tr = uh1.copy()
    cat = detect(tr, method="recursive_stalta", sta_s=0.5, lta_s=10.0, thr_on=3.5, thr_off=1.0,
                 chunk_samples=1000, freeze_lta=False)  # ObsPy's free-running LTA
    ref_tr = uh1.copy().trigger("recstalta", sta=0.5, lta=10.0)  # ObsPy's Trace-level path
    ref = np.asarray(trigger_onset(ref_tr.data, 3.5, 1.0)).reshape(-1, 2)
    assert len(ref) == 3
    assert cat.onset_sample.tolist() == ref[:, 0].tolist()
    assert cat.end_sample.tolist() == ref[:, 1].tolist()
    # times: sample index on the trace start, in integer ns
    fs = uh1.stats.sampling_rate
    assert cat.onset_ns.tolist() == [uh1.stats.starttime.ns + round(k * 1e9 / fs)
                                     for k in ref[:, 0]]  # fmt: skip
    assert (cat.counts == -1).all()  # no threshold given: counts undefined


# --- bad input ----------------------------------------------------------------------


def test_nsta_not_below_nlta():
    with pytest.raises(AeprocError, match=r"nsta must be < nlta, got nsta=50 ≥ nlta=50"):
        characteristic(np.ones(100), nsta=50, nlta=50)
    tr = Trace(np.random.default_rng(0).normal(size=1000), header={"sampling_rate": 100.0})
    with pytest.raises(AeprocError, match=r"sta_s=0.001 s is 0.1 samples"):
        detect(tr, method="classic_stalta", sta_s=1e-3, lta_s=1.0, thr_on=2, thr_off=1)


@pytest.mark.parametrize("value", [0.0, 3.5])
@pytest.mark.parametrize("method", ["recursive", "classic"])
def test_zero_variance_trace(value, method):
    x = np.full(5000, value)
    with pytest.raises(AeprocError, match=r"zero variance|LTA is zero"):
        characteristic(x, nsta=10, nlta=100, method=method, chunk_samples=1000)
    tr = Trace(x, header={"sampling_rate": 1e3, "starttime": UTCDateTime(0)})
    with pytest.raises(AeprocError, match=r"trace \.\.\. has zero variance"):
        detect(tr, method=f"{method}_stalta", sta_s=0.01, lta_s=0.1, thr_on=3, thr_off=1)


def test_flat_start_is_named():
    x = np.concatenate([np.zeros(3000), np.random.default_rng(1).normal(size=2000)])
    with pytest.raises(AeprocError, match=r"undefined from sample 100: the LTA is zero"):
        characteristic(x, nsta=10, nlta=100)


@pytest.mark.parametrize(
    ("on", "off", "match"),
    [(0.0, 0.0, r"thr_on must be finite and > 0, got 0\.0"),
     (2.0, -1.0, r"thr_off must be finite and > 0, got -1\.0"),
     (1.0, 2.0, r"thr_off must be ≤ thr_on")],
)  # fmt: skip
def test_bad_thresholds(on, off, match):
    with pytest.raises(AeprocError, match=match):
        onsets(np.random.default_rng(0).normal(size=500), nsta=5, nlta=50, levels=(on, off))


def test_nan_samples_named():
    x = np.random.default_rng(0).normal(size=1000)
    x[700] = np.nan
    with pytest.raises(AeprocError, match=r"non-finite sample at index 700"):
        characteristic(x, nsta=5, nlta=50, chunk_samples=256)
