"""TDMS, MiniSEED and Vallen read in blocks (issue 13): the eager read's result, bit for bit.

The truth is the eager read of the same file (``lazy=False``: the whole file at once, the
previous reader) — or, for Vallen, the same reader assembling in memory. Every layout
that takes a different path through the block readers is covered: a zero-copy map, maps
of many segments with scaling, npTDMS's chunk stream (a cut last chunk), MiniSEED pieces
split by chunk boundaries and by µs rounding, real gaps, several ids, interleaved ids, a
cut record. ``MIN_BYTES`` is set to 0 so that even these small files go through the
scratch maps, and MiniSEED chunks are made a few records long so that boundaries fall
inside the traces.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest
from nptdms import ChannelObject, TdmsWriter
from obspy import Stream, Trace, UTCDateTime

import aeproc.io._mseed_blocks as mseed_blocks
import aeproc.io._scratch as scratch
from aeproc.core._pages import releasable
from aeproc.core.errors import FormatError
from aeproc.io.mseed import read_mseed
from aeproc.io.tdms import read_tdms


@pytest.fixture
def maps(monkeypatch, tmp_path):
    """Every record through a scratch map, in a scratch folder of the test's own."""
    monkeypatch.setattr(scratch, "MIN_BYTES", 0)
    monkeypatch.setattr(mseed_blocks, "CHUNK_BYTES", 7 * 512)  # 7 records of 512 bytes
    root = tmp_path / "scratch"
    monkeypatch.setenv("AEPROC_SCRATCH_DIR", str(root))
    return root


def _same(lazy, eager):
    assert len(lazy) == len(eager)
    for a, b in zip(lazy, eager, strict=True):
        assert a.id == b.id
        assert a.data.dtype == b.data.dtype
        assert np.array_equal(a.data, b.data)  # bit for bit (no NaN in these samples)
        assert a.stats == b.stats  # every header field, processing notes included
        assert isinstance(a.data, np.memmap)
        assert releasable(a.data)  # read-only: the detector can drop its pages
        with pytest.raises(ValueError, match="read-only"):
            a.data[0] = 0


SCALE = {"NI_Number_Of_Scales": 1, "NI_Scale[0]_Scale_Type": "Linear",
         "NI_Scale[0]_Linear_Slope": 3.0517578125e-4, "NI_Scale[0]_Linear_Y_Intercept": -0.0125,
         "NI_Scale[0]_Linear_Input_Source": 0xFFFFFFFF}


def test_tdms_one_contiguous_run_is_a_map_of_the_file_itself(tmp_path, rng, maps):
    p = tmp_path / "one.tdms"
    x = rng.normal(size=3000).astype(np.float32)
    with TdmsWriter(p) as w:
        w.write_segment([ChannelObject("ae", "a", x, properties={"wf_increment": 1e-6}),
                         ChannelObject("ae", "b", x[::-1].copy(),
                                       properties={"wf_increment": 1e-6})])
    lazy, eager = read_tdms(p), read_tdms(p, lazy=False)
    _same(lazy, eager)
    for tr in lazy:  # zero copy: the samples are the file's bytes
        assert os.path.samefile(tr.data.filename, p)
    np.testing.assert_array_equal(lazy[1].data, x[::-1])
    assert not maps.exists() or not any(maps.iterdir())  # no scratch file was needed


def test_tdms_segments_scaling_and_units_are_copied_in_blocks(tmp_path, rng, maps):
    p = tmp_path / "many.tdms"
    with TdmsWriter(p) as w:
        for _ in range(5):  # five acquisition writes: five segments
            w.write_segment([
                ChannelObject("ae", "scaled", rng.integers(-2000, 2000, 777).astype(np.int16),
                              properties={"wf_increment": 2e-7, "unit_string": "V", **SCALE}),
                ChannelObject("ae", "mV", rng.normal(size=333),
                              properties={"wf_increment": 1e-4, "unit_string": "mV"}),
                ChannelObject("ae", "counts", rng.integers(-9, 9, 100).astype(np.int32),
                              properties={"wf_increment": 1e-3})])
    lazy, eager = read_tdms(p), read_tdms(p, lazy=False)
    _same(lazy, eager)
    assert [tr.data.dtype for tr in lazy] == [np.float64, np.float64, np.int32]
    assert [tr.stats.npts for tr in lazy] == [5 * 777, 5 * 333, 5 * 100]
    assert not any(maps.iterdir())  # the scratch folders went with the reading


def test_tdms_cut_last_chunk_streams_through_nptdms_chunks(tmp_path, rng, maps):
    p = tmp_path / "whole.tdms"
    with TdmsWriter(p) as w:
        for _ in range(3):
            w.write_segment([ChannelObject("ae", "x", rng.normal(size=1000),
                                           properties={"wf_increment": 1e-6})])
    cut = tmp_path / "cut.tdms"
    cut.write_bytes(p.read_bytes()[:-2000])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the cut's warnings: tested in tests/reliability
        _same(read_tdms(cut, allow_truncated=True),
              read_tdms(cut, allow_truncated=True, lazy=False))


def _trace(fs, n, rng, *, off_ns=0, cha="HHZ", dtype=np.int32):
    return Trace(rng.integers(-1000, 1000, n).astype(dtype),
                 header={"sampling_rate": fs, "station": "A", "channel": cha,
                         "starttime": UTCDateTime(ns=1_700_000_000_000_000_000 + off_ns)})


def _layouts(rng):
    return {  # name: (stream, encoding)
        "5 MHz, split by µs-rounded starts": (Stream([_trace(5e6, 20_000, rng)]), "STEIM2"),
        "a real 10 µs gap": (Stream([_trace(5e6, 5000, rng),
                                     _trace(5e6, 5000, rng, off_ns=5000 * 200 + 10_000)]),
                             "STEIM2"),
        "100 Hz": (Stream([_trace(100.0, 20_000, rng)]), "STEIM2"),
        "several ids": (Stream([_trace(1e6, 20_000, rng), _trace(1e6, 20_000, rng, cha="HHN"),
                                _trace(1e6, 3000, rng, off_ns=10**9)]), "STEIM1"),
        "float32": (Stream([_trace(1e6, 20_000, rng, dtype=np.float32)]), "FLOAT32"),
    }


@pytest.mark.parametrize("rejoin", [True, False])
def test_mseed_in_chunks_equals_the_whole_file_read(tmp_path, rng, maps, rejoin):
    for k, (st, enc) in enumerate(_layouts(rng).values()):
        p = tmp_path / f"{k}.mseed"
        st.write(str(p), format="MSEED", encoding=enc, reclen=512)
        assert p.stat().st_size > 2 * mseed_blocks.CHUNK_BYTES  # boundaries inside traces
        _same(read_mseed(p, rejoin=rejoin), read_mseed(p, rejoin=rejoin, lazy=False))
    assert not any(maps.iterdir())


def test_mseed_interleaved_ids_and_a_cut_record(tmp_path, rng, maps):
    a, b = tmp_path / "a.mseed", tmp_path / "b.mseed"
    _trace(1e6, 20_000, rng).write(str(a), format="MSEED", encoding="STEIM2", reclen=512)
    _trace(1e6, 20_000, rng, cha="HHE").write(str(b), format="MSEED", encoding="STEIM2",
                                              reclen=512)
    ra, rb = a.read_bytes(), b.read_bytes()
    p = tmp_path / "interleaved.mseed"  # records of the two ids alternate
    p.write_bytes(b"".join(ra[i:i + 512] + rb[i:i + 512]
                           for i in range(0, min(len(ra), len(rb)), 512)))
    for rejoin in (True, False):
        _same(read_mseed(p, rejoin=rejoin), read_mseed(p, rejoin=rejoin, lazy=False))
    raw = p.read_bytes()
    for extra in (100, 300):  # under and over libmseed's 128-byte minimum record
        cut = tmp_path / f"cut{extra}.mseed"
        cut.write_bytes(raw[: 31 * 512 + extra])
        with pytest.warns(UserWarning, match="using the intact records"):
            lazy = read_mseed(cut, allow_truncated=True)
        with pytest.warns(UserWarning, match="using the intact records"):
            eager = read_mseed(cut, allow_truncated=True, lazy=False)
        _same(lazy, eager)
        assert sum(tr.stats.npts for tr in lazy) < 40_000


def test_a_scratch_folder_left_by_a_killed_reader_is_removed(tmp_path, maps):
    maps.mkdir()
    dead = maps / "aeproc-scratch-999999999-x"  # no such process
    dead.mkdir()
    (dead / "samples.bin").write_bytes(b"\0" * 64)
    mine = maps / f"aeproc-scratch-{os.getpid()}-y"  # a live process's: kept
    mine.mkdir()
    x = scratch.assemble([np.arange(5.0), np.arange(3.0)], n=8, dtype=np.float64, source="s")
    np.testing.assert_array_equal(x, [0, 1, 2, 3, 4, 0, 1, 2])
    assert not dead.exists()
    assert mine.exists()
    with pytest.raises(FormatError, match="s: more samples than the 8 the header says"):
        scratch.assemble([np.arange(9.0)], n=8, dtype=np.float64, source="s")
    with pytest.raises(FormatError, match="s: 7 samples decoded, the header says 8"):
        scratch.assemble([np.arange(7.0)], n=8, dtype=np.float64, source="s")
    assert sorted(p.name for p in maps.iterdir()) == [mine.name]  # the failed one's: gone


@pytest.mark.slow  # decodes 2.45 MS of FLAC twice (several s on a shared machine)
@pytest.mark.realdata
def test_vallen_continuous_records_through_a_map_equal_the_in_memory_join(vallen_dir,
                                                                          monkeypatch):
    from aeproc.io.vallen import read_tradb

    p = vallen_dir / "bearing.tradb"  # continuous mode: records joined into long Traces
    monkeypatch.setattr(scratch, "MIN_BYTES", 0)
    for dtype in ("int16",):  # raw counts: the float32 volts are these times one step
        lazy = read_tradb(p, dtype=dtype)
        assert all(tr.stats.vallen.n_records > 1 for tr in lazy)
        ref = read_tradb(p, dtype=dtype, lazy=False)  # assembled in memory
        assert len(lazy) == len(ref)
        for a, b in zip(lazy, ref, strict=True):
            assert isinstance(a.data, np.memmap)
            assert a.data.dtype == b.data.dtype
            assert np.array_equal(a.data, b.data)
            assert a.stats == b.stats


def test_npy_columns_of_a_c_ordered_array_go_to_scratch_maps(tmp_path, rng, maps):
    from aeproc.io.arrays import read_npy

    two = rng.normal(size=(50_000, 3)).astype(np.float32)  # C order: strided columns
    np.save(tmp_path / "three.npy", two)
    lazy = read_npy(tmp_path / "three.npy", sampling_rate_Hz=1e6)
    eager = read_npy(tmp_path / "three.npy", sampling_rate_Hz=1e6, lazy=False)
    assert len(lazy) == 3
    for k, (a, b) in enumerate(zip(lazy, eager, strict=True)):
        assert isinstance(a.data, np.memmap)
        assert releasable(a.data)
        assert np.array_equal(a.data, two[:, k])  # bit for bit
        assert a.stats == b.stats
    assert not any(maps.iterdir())
