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

import contextlib
import hashlib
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


def _concat_files(tmp_path, name, parts):
    """One file of the bytes of MiniSEED files written with different record lengths."""
    out = tmp_path / name
    out.write_bytes(b"".join(p.read_bytes() for p in parts))
    return out


def _written(tmp_path, name, st, reclen, enc="STEIM2", byteorder=">"):
    p = tmp_path / name
    st.write(str(p), format="MSEED", encoding=enc, reclen=reclen, byteorder=byteorder)
    return p


@pytest.mark.parametrize("rejoin", [True, False])
def test_mseed_records_of_several_lengths_are_read_in_chunks(tmp_path, rng, maps, rejoin,
                                                             monkeypatch):
    """512-, 256- and 4096-byte records in one file (three continuous pieces of one id, a
    second id and a little-endian part): read in chunks (the eager reader is never
    called), the eager read's samples and headers bit for bit."""
    import aeproc.io.mseed as mseed

    whole = _trace(1e6, 30_000, rng)
    t0 = whole.stats.starttime
    pieces = [whole.slice(t0, t0 + 0.01 - 1e-6), whole.slice(t0 + 0.01, t0 + 0.02 - 1e-6),
              whole.slice(t0 + 0.02, None)]
    assert sum(len(t.data) for t in pieces) == 30_000
    files = [_written(tmp_path, "a.mseed", Stream([pieces[0]]), 512),
             _written(tmp_path, "b.mseed", Stream([pieces[1]]), 256),
             _written(tmp_path, "c.mseed", Stream([pieces[2]]), 4096),
             _written(tmp_path, "d.mseed", Stream([_trace(1e6, 5000, rng, cha="HHN")]), 1024,
                      byteorder="<")]
    p = _concat_files(tmp_path, "mixed.mseed", files)
    before = hashlib.sha256(p.read_bytes()).hexdigest()
    eager = read_mseed(p, rejoin=rejoin, lazy=False)

    def no_eager(*a, **k):
        raise AssertionError("the whole-file reader was used")

    monkeypatch.setattr(mseed, "obspy_read_mseed", no_eager)
    lazy = read_mseed(p, rejoin=rejoin)
    _same(lazy, eager)
    # the three pieces of one id are one continuous trace (libmseed joins them)
    assert [tr.stats.npts for tr in lazy] == [30_000, 5000]
    np.testing.assert_array_equal(lazy[0].data, whole.data)  # exact integers
    assert not any(maps.iterdir())
    assert hashlib.sha256(p.read_bytes()).hexdigest() == before  # the input untouched


@pytest.mark.parametrize("extra", [20, 100, 300])
def test_mseed_of_several_lengths_cut_inside_its_last_record(tmp_path, rng, maps, extra):
    """A file of 512- then 4096-byte records cut ``extra`` bytes into a 4096-byte record
    (under the 48-byte header, under and over libmseed's 128-byte minimum): an error naming
    the file by default, the intact records with allow_truncated, as the eager read."""
    a = _written(tmp_path, "a.mseed", Stream([_trace(1e6, 8000, rng)]), 512)
    b = _written(tmp_path, "b.mseed", Stream([_trace(1e6, 8000, rng, off_ns=10**9)]), 4096)
    raw = a.read_bytes() + b.read_bytes()
    cut = tmp_path / f"cut{extra}.mseed"
    n_keep = len(a.read_bytes()) + 4096
    cut.write_bytes(raw[:n_keep + extra])
    with pytest.raises(FormatError, match=rf"^{cut}: the MiniSEED file is cut inside a record "
                                          rf"\(truncated: the file ends {extra} bytes into a "
                                          rf"4096-byte record at byte {n_keep} "):
        read_mseed(cut)
    with pytest.warns(UserWarning, match="using the intact records"):
        lazy = read_mseed(cut, allow_truncated=True)
    with pytest.warns(UserWarning, match="using the intact records"):
        eager = read_mseed(cut, allow_truncated=True, lazy=False)
    _same(lazy, eager)
    assert lazy[0].stats.npts == 8000  # the first file's records whole
    assert sum(tr.stats.npts for tr in lazy) < 16_000


def _blockette_1000_at(rec: bytes) -> int:
    """The offset of a (big-endian) record's blockette 1000, by its blockette chain."""
    nxt = int.from_bytes(rec[46:48], "big")
    while int.from_bytes(rec[nxt:nxt + 2], "big") != 1000:
        nxt = int.from_bytes(rec[nxt + 2:nxt + 4], "big")
        assert nxt  # the chain ends: ObsPy always writes a blockette 1000
    return nxt


def test_mseed_record_without_blockette_1000_goes_to_the_whole_file_read(tmp_path, rng,
                                                                         monkeypatch):
    """A record whose blockette 1000 is gone (its type overwritten, in the last record)
    cannot be walked: the whole-file reader is used for that file, and only for it."""
    import aeproc.io.mseed as mseed

    p = _written(tmp_path, "a.mseed", Stream([_trace(1e6, 3000, rng)]), 512)
    raw = bytearray(p.read_bytes())
    last = len(raw) - 512
    at = last + _blockette_1000_at(bytes(raw[last:]))
    bad = tmp_path / "bad.mseed"
    bad.write_bytes(bytes(raw[:at]) + (999).to_bytes(2, "big") + bytes(raw[at + 2:]))
    mm = np.memmap(bad, dtype=np.uint8, mode="r")
    assert mseed_blocks._record_length(mm, 0, len(mm))[0] == 512
    with pytest.raises(mseed_blocks.NotStreamableError, match="no blockette 1000"):
        mseed_blocks._record_length(mm, last, len(mm))
    calls = []
    real = mseed.obspy_read_mseed

    def counted(*a, **k):
        calls.append(a[0])
        return real(*a, **k)

    monkeypatch.setattr(mseed, "obspy_read_mseed", counted)
    read_mseed(p)
    assert calls == []  # the intact file is walked
    with contextlib.suppress(FormatError):  # whatever libmseed makes of it: its verdict
        read_mseed(bad)
    assert calls == [bad]


def test_mseed_walk_finds_every_record_length(tmp_path, rng):
    """The walk's record starts are the cumulative sums of the lengths each part was written
    with (closed form: 512-, 256-, 4096-byte records, then 512-byte little-endian ones, whose
    layout differs from the first part's at the same length), whatever the chunk size."""
    spec = [(512, ">"), (256, ">"), (4096, ">"), (512, "<")]
    files = [_written(tmp_path, f"{k}.mseed",
                      Stream([_trace(1e6, 4000, rng, off_ns=k * 10**9)]), n, byteorder=bo)
             for k, (n, bo) in enumerate(spec)]
    p = _concat_files(tmp_path, "mixed.mseed", files)
    lengths = [n for f, (n, _) in zip(files, spec, strict=True)
               for _ in range(f.stat().st_size // n)]
    ref = np.cumsum([0, *lengths[:-1]]).tolist()
    mm = np.memmap(p, dtype=np.uint8, mode="r")
    for chunk_bytes in (1, 1000, 5000, 1 << 23):
        chunks = list(mseed_blocks._chunks(mm, len(mm), chunk_bytes))
        assert [c.lo + s for c in chunks for s in c.starts] == ref
        # each chunk ends with the first record that reaches chunk_bytes past its start
        assert all(c.hi - c.lo >= chunk_bytes > c.starts[-1] for c in chunks[:-1])
