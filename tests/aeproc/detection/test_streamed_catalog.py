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
