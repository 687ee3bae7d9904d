"""The catalog written in parts (detect_to_file, CatalogWriter) against the whole-frame save,
and the memory-budget checks of the detection settings (aeproc.detection.buffers).

The reference is what the project wrote before streaming: ``save(detect(...))``. Every
comparison is exact (``assert_frame_equal`` with ``check_exact=True``, attrs compared as
dicts): the parts hold the same numbers, only written in pieces.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from obspy import Stream, Trace, UTCDateTime

from aeproc.core.errors import AeprocError
from aeproc.detection._catalog_writer import CatalogWriter
from aeproc.detection.buffers import BYTES_PER_WINDOW_SAMPLE, check_buffers
from aeproc.detection.catalog import load, save, sidecar_path
from aeproc.detection.detector import detect, detect_to_file
from aeproc.detection.features import feature_batches, hit_features
from aeproc.detection.hits import HitWindows, threshold_hits
from aeproc.settings.detection import Detection

FS = 1e6
FORMATS = ["csv", "parquet", "h5"]


def _trace(seed: int, *, n: int = 60_000, channel: str = "HF1", starts=None) -> Trace:
    """Noise (1 mV) and decaying 150 kHz bursts (20–100 mV), some across sample 2¹⁴ · k."""
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 1e-3, n)
    k = np.arange(300)
    shape = np.sin(2 * np.pi * 0.15 * k) * np.exp(-k / 60.0)
    if starts is None:  # bursts straddling the detection blocks' edges (chunk_samples 2¹⁴)
        starts = [1000, 16_300, 16_384 * 2 - 20, 40_000, 40_500, 49_100, 55_000]
    for s in starts:
        x[s:s + len(k)] += rng.uniform(0.02, 0.1) * shape
    return Trace(x.astype(np.float32), header={
        "sampling_rate": FS, "starttime": UTCDateTime(2024, 1, 1), "station": "S1",
        "channel": channel})


KW = {"threshold_V": 0.01, "hdt_s": 1e-4, "pretrigger_s": 5e-5, "chunk_samples": 1 << 14}


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    # exact: the streamed parts must hold the very numbers of the whole frame
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert a.attrs == b.attrs
    assert [str(t) for t in a.dtypes] == [str(t) for t in b.dtypes]


@pytest.mark.parametrize("ext", FORMATS)
@pytest.mark.parametrize("part_rows", [1, 3, 1 << 16])
def test_streamed_catalog_loads_as_the_whole_frame_save(tmp_path, ext, part_rows):
    st = Stream([_trace(0)])
    ref_path, out = tmp_path / f"ref.{ext}", tmp_path / f"cat.{ext}"
    ref = detect(st, **KW)
    assert len(ref) >= 6  # the bursts were found (some across block edges)
    edges = np.arange(1, 4) * (1 << 14)
    assert any(((ref.start_sample <= e) & (ref.end_sample >= e)).any() for e in edges)
    save(ref, ref_path)
    ids = detect_to_file(st, output=out, part_rows=part_rows, **KW)
    _same(load(out), load(ref_path))
    assert ids["trace_id"].astype(str).tolist() == ref["trace_id"].tolist()


@pytest.mark.parametrize("ext", FORMATS)
def test_streamed_catalog_with_no_hits(tmp_path, ext):
    st = Stream([_trace(1, starts=[])])
    kw = {**KW, "threshold_V": 1.0}  # 1000 noise sigmas: nothing crosses
    ref_path, out = tmp_path / f"ref.{ext}", tmp_path / f"cat.{ext}"
    ref = detect(st, **kw)
    assert len(ref) == 0
    save(ref, ref_path)
    assert len(detect_to_file(st, output=out, **kw)) == 0
    _same(load(out), load(ref_path))


@pytest.mark.parametrize("ext", FORMATS)
def test_streamed_two_traces_events_and_aic(tmp_path, ext):
    """Two traces interleaved in time (rows alternate between them), AIC onsets, event
    grouping across traces: the order, hit_id and event_id of the whole frame."""
    st = Stream([_trace(2), _trace(3, channel="HF2",
                                   starts=[1010, 16_290, 30_000, 40_020, 52_000])])
    kw = {**KW, "onset": "aic", "event_window_s": 5e-5}
    ref_path, out = tmp_path / f"ref.{ext}", tmp_path / f"cat.{ext}"
    ref = detect(st, **kw)
    assert ref["trace_id"].nunique() == 2
    assert (ref["event_id"].to_numpy()[1:] == ref["event_id"].to_numpy()[:-1]).any()
    save(ref, ref_path)
    detect_to_file(st, output=out, part_rows=2, **kw)
    _same(load(out), load(ref_path))


def test_a_failing_writer_leaves_the_old_catalog(tmp_path):
    """A run that fails half-way (here: an exception after the first part) leaves the old
    file and its sidecar byte for byte, and no temporary file."""
    out = tmp_path / "cat.csv"
    old = pd.DataFrame({"x": [1.5, 2.5]})
    save(old, out)
    before = (out.read_bytes(), sidecar_path(out).read_bytes())
    def half_way() -> None:
        with CatalogWriter(out, n_rows=4, attrs={}) as wr:
            wr.write(pd.DataFrame({"x": [9.0, 8.0]}))
            raise RuntimeError("killed")

    with pytest.raises(RuntimeError, match="killed"):
        half_way()
    assert (out.read_bytes(), sidecar_path(out).read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cat.csv", "cat.csv.json"]


@pytest.mark.parametrize("ext", FORMATS)
def test_fewer_rows_than_declared_is_refused_and_nothing_written(tmp_path, ext):
    out = tmp_path / f"cat.{ext}"
    def short() -> None:
        with CatalogWriter(out, n_rows=2, attrs={}) as wr:
            wr.write(pd.DataFrame({"x": [1.0]}))

    with pytest.raises(AeprocError, match="1 rows written, 2 declared"):
        short()
    assert list(tmp_path.iterdir()) == []


def test_feature_batches_give_the_rows_of_the_whole_call():
    """Batches are bounded by the samples their hits copy (a 2 ms pretrigger here); measured
    batch by batch, as detect_to_file does, the rows are those of one whole call exactly."""
    x = _trace(4).data
    w = threshold_hits(x, fs=FS, threshold_V=0.01, hdt_s=1e-4, pretrigger_s=2e-3)
    assert len(w) >= 6
    whole = hit_features(x, w, fs=FS, threshold_V=0.01, batch_samples=9000)
    batches = feature_batches(w, n_x=len(x), batch_samples=9000)
    assert len(batches) > 1  # 2 × (2000 + ~300) samples copied per hit: ≤ 2 hits per batch
    assert all(2 * int((w.end[k0:k1] + 1 - w.start[k0:k1]).sum()) <= 9000 or k1 == k0 + 1
               for k0, k1 in batches)
    parts = [hit_features(x, HitWindows(start=w.start[k0:k1], trigger=w.trigger[k0:k1],
                                        peak=w.peak[k0:k1], end=w.end[k0:k1]),
                          fs=FS, threshold_V=0.01, batch_samples=len(x) + 1)
             for k0, k1 in batches]
    pd.testing.assert_frame_equal(whole, pd.concat(parts, ignore_index=True), check_exact=True)


def test_budget_boundary_of_the_pretrigger(monkeypatch):
    """The pretrigger needs pretrigger × fs × 16 bytes: allowed at the budget, refused one
    sample over it (closed form of BYTES_PER_WINDOW_SAMPLE)."""
    n_pre = 1000  # 1 ms at 1 MHz
    monkeypatch.setenv("AEPROC_MEMORY_BUDGET_GB", str(n_pre * BYTES_PER_WINDOW_SAMPLE / 1e9))
    check_buffers(Detection().with_options(pretrigger_s=n_pre / FS), fs=FS)
    with pytest.raises(AeprocError, match=r"^pretrigger_s = 0\.001001 needs 1\.6e\+04 bytes"):
        check_buffers(Detection().with_options(pretrigger_s=(n_pre + 1) / FS), fs=FS)


@pytest.mark.parametrize(("option", "value", "name"), [
    ("pretrigger_s", 1e300, "pretrigger_s"),
    ("max_duration_s", 1e4, "max_duration_s"),
    ("nfft", 2**40, "nfft"),
])
def test_huge_buffer_settings_are_refused_before_reading(option, value, name):
    """A huge setting is a one-line error naming it before any sample is read: the trace's
    samples here cannot be read at all (a read raises)."""

    class Unreadable(np.ndarray):
        def __getitem__(self, item):
            raise AssertionError("a sample was read")

    tr = _trace(5, n=5000, starts=[1000])
    tr.data = tr.data.view(Unreadable)
    with pytest.raises(AeprocError, match=rf"^{name} = .* needs .* bytes .* over the memory "
                                          r"budget .*; lower " + name + "$"):
        detect(tr, threshold_V=0.01, **{option: value})


def test_stalta_longest_trigger_is_checked():
    with pytest.raises(AeprocError, match=r"^max_len_s = 100000\.0 needs"):
        check_buffers(Detection().with_options(method="recursive_stalta", max_len_s=1e5),
                      fs=FS)


def test_streamed_trace_with_a_gap(tmp_path):
    """A masked gap splits the trace into two segments (two parts of one trace id): the
    sample columns carry each segment's offset, as in the whole frame."""
    tr = _trace(6)
    data = np.ma.masked_array(tr.data, mask=np.zeros(len(tr.data), dtype=bool))
    data.mask[20_000:21_000] = True
    tr.data = data
    ref = detect(tr, **KW)
    assert ref.attrs["traces"][".S1..HF1"]["n_segments"] == 2
    save(ref, tmp_path / "ref.h5")
    detect_to_file(tr, output=tmp_path / "cat.h5", part_rows=2, **KW)
    _same(load(tmp_path / "cat.h5"), load(tmp_path / "ref.h5"))


# --- superblocks: a segment processed end to end a few thousand samples at a time --------

SB = 1 << 12  # a tiny superblock (the default is 2**24): many edges in a 60 000-sample trace
SB_KW = {**KW, "chunk_samples": 1 << 10}


@pytest.fixture
def tiny_superblocks(monkeypatch):
    from aeproc.detection import _streaming

    monkeypatch.setattr(_streaming, "SUPERBLOCK_SAMPLES", SB)


def _ringing(seed: int, *, channel: str = "HF3", rise: float = 0.0) -> Trace:
    """Bursts of 4000 samples (decay 800 samples, rise ``rise`` samples) that re-cross a
    5 mV threshold after 10 µs gaps: the envelope end rule joins their tails, across the
    superblocks' edges."""
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 1e-3, 60_000)
    k = np.arange(4000)
    shape = np.sin(2 * np.pi * 0.15 * k) * np.exp(-k / 800.0)
    if rise:
        shape *= 1 - np.exp(-k / rise)
    for s in [2000, 15_000, 30_000, 45_000]:
        x[s:s + len(k)] += 0.2 * shape
    return Trace(x.astype(np.float32), header={
        "sampling_rate": FS, "starttime": UTCDateTime(2024, 1, 1), "station": "S1",
        "channel": channel})


RING_KW = {"threshold_V": 0.005, "hdt_s": 1e-5, "chunk_samples": 1 << 10}


def _straddles(cat: pd.DataFrame, step: int) -> int:
    """How many superblock edges (multiples of ``step``) lie inside a hit's window."""
    edges = np.arange(1, int(cat.end_sample.max()) // step + 1) * step
    return sum(bool(((cat.start_sample < e) & (cat.tail_end_sample > e)).any()) for e in edges)


@pytest.mark.parametrize("ext", FORMATS)
def test_superblocks_with_joined_tails_across_their_edges(tmp_path, ext, tiny_superblocks):
    """Tails joined to their hits (envelope end rule) over several superblocks: the groups
    not yet complete wait for the next superblock, and the rows are the whole frame's."""
    st = Stream([_ringing(8)])
    ref = detect(st, **RING_KW)
    n_hdt = len(detect(st, **RING_KW, end_rule="hdt"))
    assert n_hdt > 5 * len(ref)  # ~40 hardware hits joined into the bursts' few hits
    assert _straddles(ref, SB) >= 4  # each burst spans a superblock edge
    save(ref, tmp_path / f"ref.{ext}")
    detect_to_file(st, output=tmp_path / f"cat.{ext}", **RING_KW)
    _same(load(tmp_path / f"cat.{ext}"), load(tmp_path / f"ref.{ext}"))


@pytest.mark.slow  # ~3-5 s on a loaded machine: three traces, each detected twice
def test_superblocks_of_three_traces_with_aic_events_and_small_feature_batches(
        tmp_path, tiny_superblocks, monkeypatch):
    """Three traces' streams merged in catalog order (onset, trace id), AIC onsets (picked
    after the previous hit of another superblock), events across traces, and feature
    batches of a few hits (hit_features' batch budget lowered for both paths)."""
    from aeproc.detection.features import feature_batches, hit_features

    monkeypatch.setitem(hit_features.__kwdefaults__, "batch_samples", 9000)
    st = Stream([_trace(2), _trace(3, channel="HF2", starts=[1010, 16_290, 30_000, 40_020,
                                                             52_000]),
                 _ringing(9, channel="HF0", rise=300.0)])
    kw = {**SB_KW, "threshold_V": 0.006, "onset": "aic", "event_window_s": 5e-5,
          "pretrigger_s": 5e-4}
    ref = detect(st, **kw)
    assert ref["trace_id"].nunique() == 3
    assert (ref["event_id"].to_numpy()[1:] == ref["event_id"].to_numpy()[:-1]).any()
    assert (ref.onset_sample < ref.trigger_sample - 5).any()  # AIC before slow rises
    one = ref[ref.trace_id == ref.trace_id.iloc[0]]
    w = HitWindows(start=one.start_sample, trigger=one.trigger_sample, peak=one.peak_sample,
                   end=one.end_sample)
    assert len(feature_batches(w, n_x=60_000, batch_samples=9000)) > 1
    assert _straddles(ref, SB) >= 3
    save(ref, tmp_path / "ref.parquet")
    ids = detect_to_file(st, output=tmp_path / "cat.parquet", part_rows=2, **kw)
    _same(load(tmp_path / "cat.parquet"), load(tmp_path / "ref.parquet"))
    assert ids["trace_id"].astype(str).tolist() == ref["trace_id"].tolist()


@pytest.mark.parametrize("method", ["recursive_stalta", "classic_stalta"])
def test_superblocks_with_stalta_triggers_across_their_edges(tmp_path, tiny_superblocks,
                                                             method):
    """STA/LTA triggers (state carried block to block) cut into superblocks."""
    st = Stream([_trace(2), _trace(3, channel="HF2")])
    kw = {"method": method, "sta_s": 2e-5, "lta_s": 1e-3, "threshold_V": 0.01,
          "chunk_samples": 1 << 10}
    ref = detect(st, **kw)
    assert len(ref) >= 8
    assert _straddles(ref, SB) >= 2
    save(ref, tmp_path / "ref.h5")
    detect_to_file(st, output=tmp_path / "cat.h5", **kw)
    _same(load(tmp_path / "cat.h5"), load(tmp_path / "ref.h5"))


def test_streamed_event_ids_are_group_events_of_the_whole():
    """Event ids counted part by part equal group_events over all onsets (ties, exact
    window edges and events spanning the parts included)."""
    from aeproc.detection._streaming import _Events
    from aeproc.detection.catalog import group_events

    rng = np.random.default_rng(11)
    t = np.sort(rng.integers(200_000, 400_000, 3000)).astype(np.int64)
    t[100:110] = t[100]  # ties
    # the window (50 µs) exactly after an event's first hit joins it, one ns more does not
    t = np.r_[np.int64(0), 50_000, 50_001, t]
    ref = group_events(pd.DataFrame({"onset_ns": t}), window_s=5e-5).event_id.to_numpy()
    ev = _Events(5e-5)
    cuts = np.sort(rng.integers(0, len(t), 40))
    got = np.concatenate([ev.ids(p) for p in np.split(t, cuts)])
    np.testing.assert_array_equal(got, ref)
    assert ref[:3].tolist() == [0, 0, 1]
    assert (np.diff(ref) == 0).sum() > 100  # events of several hits, some across the cuts


@pytest.mark.parametrize("ext", FORMATS)
def test_writer_with_the_count_unknown_until_the_end(tmp_path, ext):
    """n_rows=None: the count is the rows written (Parquet from its spooled row groups);
    the file loads as the whole-frame save and no temporary file is left."""
    df = pd.DataFrame({"x": np.arange(7.0), "n": np.arange(7)})
    df.attrs = {"a": 1}
    save(df, tmp_path / f"ref.{ext}")
    with CatalogWriter(tmp_path / f"cat.{ext}", n_rows=None, attrs={"a": 1}) as wr:
        for a, b in [(0, 3), (3, 3), (3, 7)]:
            wr.write(df.iloc[a:b])
    _same(load(tmp_path / f"cat.{ext}"), load(tmp_path / f"ref.{ext}"))
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.filterwarnings("ignore:.*of the record")  # dense on purpose
@pytest.mark.parametrize(("spacing", "n_bursts"), [((150, 260), 250), ((90, 170), 350)])
def test_superblocks_of_a_dense_trace_with_hits_closer_than_the_aic_window(
        tmp_path, tiny_superblocks, spacing, n_bursts):
    """Bursts every 150–260 (90–170) samples: each AIC window (200 µs) and tail window
    (32 µs after the previous hit's last crossing, at 90–170) is clipped at the previous
    hit's end, which often lies in the previous superblock; the rows are the whole
    frame's."""
    rng = np.random.default_rng(13)
    starts = np.cumsum(rng.integers(*spacing, n_bursts)).tolist()
    st = Stream([_trace(14, starts=starts)])
    kw = {**SB_KW, "onset": "aic", "hdt_s": 1e-5}
    ref = detect(st, **kw)
    n_hdt = len(detect(st, **kw, end_rule="hdt"))
    assert n_hdt > len(ref) > 100  # most bursts are hits, some tails joined
    gap = ref.trigger_sample.to_numpy()[1:] - ref.end_sample.to_numpy()[:-1]
    assert (gap < 200).mean() > 0.9  # the AIC windows reach the previous hit
    assert _straddles(ref, SB) >= 10
    save(ref, tmp_path / "ref.h5")
    detect_to_file(st, output=tmp_path / "cat.h5", **kw)
    _same(load(tmp_path / "cat.h5"), load(tmp_path / "ref.h5"))
