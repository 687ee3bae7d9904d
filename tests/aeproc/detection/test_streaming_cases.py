"""The streamed catalog (detect_to_file) in the three cases that used to be assembled whole in
memory: traces with different columns, counts at a noise track's thresholds, and the order
of a trace's onsets (an invariant, checked).

The reference is ``save(detect(...))``; every comparison is exact (``assert_frame_equal``
with ``check_exact=True``, attrs compared as dicts, dtypes as strings): the streamed parts
hold the very numbers of the whole frame, in every catalog format.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from obspy import Stream, Trace, UTCDateTime

from aeproc.core.errors import AeprocError
from aeproc.detection import _streaming
from aeproc.detection.catalog import load, save
from aeproc.detection.detector import detect, detect_to_file

FORMATS = ["csv", "parquet", "h5"]
SB = 1 << 12  # tiny superblocks (default 2**24): many superblocks and parts per trace


@pytest.fixture
def tiny_superblocks(monkeypatch):
    monkeypatch.setattr(_streaming, "SUPERBLOCK_SAMPLES", SB)


def _trace(seed: int, *, fs: float, starts, n: int = 60_000, channel: str = "HF1",
           sigma: np.ndarray | float = 1e-3) -> Trace:
    """Gaussian noise (``sigma`` V, per sample or constant) and decaying 150 kHz bursts."""
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 1.0, n) * sigma
    k = np.arange(300)
    shape = np.sin(2 * np.pi * 0.15 * k) * np.exp(-k / 60.0)
    for s in starts:
        x[s:s + len(k)] += rng.uniform(0.03, 0.1) * shape
    return Trace(x.astype(np.float32), header={
        "sampling_rate": fs, "starttime": UTCDateTime(2024, 1, 1), "station": "S1",
        "channel": channel})


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    # exact: the streamed parts must hold the very numbers of the whole frame
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert a.attrs == b.attrs
    assert [str(t) for t in a.dtypes] == [str(t) for t in b.dtypes]


def _check(tmp_path, st, ext, part_rows: int = 1 << 16, **kw) -> pd.DataFrame:
    ref = detect(st, **kw)
    save(ref, tmp_path / f"ref.{ext}")
    ids = detect_to_file(st, output=tmp_path / f"cat.{ext}", part_rows=part_rows, **kw)
    _same(load(tmp_path / f"cat.{ext}"), load(tmp_path / f"ref.{ext}"))
    assert ids["trace_id"].astype(str).tolist() == ref["trace_id"].tolist()
    return ref


KW = {"threshold_V": 0.01, "hdt_s": 1e-4, "chunk_samples": 1 << 10}


# --- 1. traces with different columns ----------------------------------------------------

@pytest.mark.parametrize("ext", FORMATS)
@pytest.mark.parametrize("part_rows", [1, 1 << 16])
def test_traces_at_two_rates_give_the_union_of_their_band_columns(tmp_path, ext, part_rows,
                                                                  tiny_superblocks):
    """1 MHz and 2 MHz traces: default partial-power bands follow each rate, so each trace
    has band columns the other lacks (NaN there in the whole frame). With tiny superblocks
    and one-row parts, most parts hold one trace's rows only."""
    st = Stream([_trace(0, fs=1e6, starts=[1000, 9000, 20_000, 41_000]),
                 _trace(1, fs=2e6, starts=[3000, 9500, 30_000, 50_000], channel="HF2")])
    ref = _check(tmp_path, st, ext, part_rows=part_rows, **KW)
    assert ref["trace_id"].nunique() == 2
    only_2MHz = "partial_power_500_1000kHz"  # above the 1 MHz trace's Nyquist
    one = ref["trace_id"] == ".S1..HF1"
    assert ref.loc[one, only_2MHz].isna().all()
    assert ref.loc[~one, only_2MHz].notna().all()
    # the 1 MHz trace's lowest band (0–62.5 kHz) is not one of the 2 MHz trace's bands
    assert ref.loc[~one, "partial_power_0_62.5kHz"].isna().all()
    assert ref.loc[one, "partial_power_0_62.5kHz"].notna().all()


@pytest.mark.parametrize("ext", FORMATS)
def test_union_of_columns_when_the_trace_with_extra_columns_has_no_hit(tmp_path, ext):
    """The 2 MHz trace has no hit: its columns are still the whole frame's (all NaN)."""
    st = Stream([_trace(2, fs=1e6, starts=[1000, 20_000]),
                 _trace(3, fs=2e6, starts=[], channel="HF2")])
    ref = _check(tmp_path, st, ext, **KW)
    assert set(ref["trace_id"]) == {".S1..HF1"}
    assert "partial_power_500_1000kHz" in ref.columns


@pytest.mark.parametrize("ext", FORMATS)
def test_union_of_columns_with_no_hit_at_all(tmp_path, ext):
    st = Stream([_trace(4, fs=1e6, starts=[]), _trace(5, fs=2e6, starts=[], channel="HF2")])
    ref = _check(tmp_path, st, ext, **KW)
    assert len(ref) == 0
    assert "partial_power_500_1000kHz" in ref.columns


def test_a_segment_without_hits_has_the_dtypes_of_one_with_hits():
    """The template (segments' rows without a hit) gives each part its dtypes: they must be
    those of rows with hits, column for column (the whole frame's rule)."""
    from aeproc.detection._run import _prepare, _Run

    st = Stream([_trace(6, fs=1e6, starts=[1000, 20_000])])
    opts = {k: v for k, v in KW.items() if k != "chunk_samples"}
    s, by_id = _prepare(st, None, ("hf",), None, opts)
    run = _Run(s, chunk_samples=KW["chunk_samples"], progress=False)
    (p,) = run.plan(".S1..HF1", by_id[".S1..HF1"])
    full = run.segment(p).frame()
    assert len(full) == 2
    empty = _streaming._empty(p, s)
    assert list(empty.columns) == list(full.columns)
    assert [str(t) for t in empty.dtypes] == [str(t) for t in full.dtypes]


# --- 2. counts at a noise track's thresholds ---------------------------------------------

@pytest.mark.parametrize("ext", FORMATS)
def test_noise_track_thresholds_are_followed_block_by_block(tmp_path, ext, tiny_superblocks):
    """The noise doubles half-way: with noise_window_s the threshold follows it (6 σ of each
    window), and each hit's counts are at its own window's threshold. Superblocks of 4096
    samples against windows of 15 000: windows span several superblocks and vice versa."""
    n = 60_000
    sigma = np.where(np.arange(n) < n // 2, 1e-3, 2e-3)
    starts = [1000, 9000, 14_500, 22_000, 29_800, 36_000, 44_800, 52_000]
    st = Stream([_trace(7, fs=1e6, starts=starts, sigma=sigma),
                 _trace(8, fs=1e6, starts=[s + 700 for s in starts], sigma=sigma,
                        channel="HF2")])
    kw = {"hdt_s": 1e-4, "noise_window_s": 0.015, "chunk_samples": 1 << 10}
    ref = _check(tmp_path, st, ext, part_rows=3, **kw)
    track = ref.attrs["traces"][".S1..HF1"]["noise_track"][0]
    thr = np.asarray(track["threshold_V"])
    # 10 %: each window's σ estimate from ~15 blocks of noise (spread a few %)
    np.testing.assert_allclose(thr, 6e-3 * np.array([1, 1, 2, 2]), rtol=0.1)
    assert len(ref) >= 12  # the bursts (30–100 mV) are far above both levels


# --- 3. the order of a trace's onsets (an invariant) -------------------------------------

@pytest.mark.parametrize("ext", FORMATS)
def test_the_same_recording_twice_and_overlapping_pieces(tmp_path, ext, tiny_superblocks):
    """One trace given twice, and cut into overlapping pieces given out of order: the
    segments are merged (used once, in time order), so the streamed rows are the whole
    frame's, each hit once."""
    tr = _trace(9, fs=1e6, starts=[1000, 16_300, 33_000, 40_000, 55_000])
    a, b = tr.copy(), tr.copy()
    b.trim(tr.stats.starttime + 0.02, tr.stats.endtime)  # samples 20 000 … (overlap 10 000)
    a.trim(tr.stats.starttime, tr.stats.starttime + 0.03)
    once = detect(tr, **KW)
    for st in (Stream([tr, tr.copy()]), Stream([b, a])):
        ref = _check(tmp_path, st, ext, onset="aic", **KW)
        assert len(ref) == len(detect(tr, onset="aic", **KW)) == len(once) >= 5


def test_onsets_of_back_to_back_hits_cut_at_their_maximum_length(tmp_path, tiny_superblocks):
    """Threshold hits cut at their maximum duration follow each other at once (the next
    trigger right after the previous end), with AIC onsets: the case closest to the order
    invariant's edge (an AIC window clipped to its trigger). The streamed catalog is the
    whole frame's and the onsets never decrease."""
    rng = np.random.default_rng(10)
    x = rng.normal(0, 1e-3, 60_000)
    x[10_000:40_000] += 0.05 * np.sin(2 * np.pi * 0.15 * np.arange(30_000))  # 30 ms tone
    st = Stream([Trace(x.astype(np.float32), header={
        "sampling_rate": 1e6, "starttime": UTCDateTime(2024, 1, 1), "station": "S1",
        "channel": "HF1"})])
    kw = {**KW, "max_duration_s": 1e-3, "end_rule": "hdt"}
    with pytest.warns(UserWarning, match="maximum"):
        ref = _check(tmp_path, st, "h5", onset="aic", **kw)
    assert len(ref) >= 20  # the tone is cut into 1 ms hits
    gap = ref.trigger_sample.to_numpy()[1:] - ref.end_sample.to_numpy()[:-1]
    assert (gap <= 2).sum() >= 15  # back to back
    assert (np.diff(ref.onset_ns.to_numpy()) >= 0).all()


def test_onsets_out_of_order_are_an_error_naming_the_trace(tmp_path, monkeypatch):
    """Should a trace's rows ever come out of time order (the invariant broken, here by a
    patched segment that yields its rows reversed), the streamed catalog is refused, naming
    the trace, and no file is written: never a catalog in the wrong order."""
    st = Stream([_trace(11, fs=1e6, starts=[1000, 20_000, 40_000])])
    real = _streaming._segment_rows

    def reversed_rows(run, p):
        for frames in real(run, p):
            yield [{c: v[::-1] for c, v in f.items()} for f in frames]  # column arrays

    monkeypatch.setattr(_streaming, "_segment_rows", reversed_rows)
    out = tmp_path / "cat.parquet"
    with pytest.raises(AeprocError, match=r"^trace \.S1\.\.HF1: hit onsets out of time order"):
        detect_to_file(st, output=out, **KW)
    assert list(tmp_path.iterdir()) == []
