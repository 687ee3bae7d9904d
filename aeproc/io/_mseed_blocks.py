"""MiniSEED decoded in chunks of records, into scratch maps: the eager read's result, bounded.

Compressed (Steim) records cannot be mapped, so :func:`read_in_chunks` hands ObsPy about
:data:`CHUNK_BYTES` of whole records at a time and appends each decoded piece to a
:class:`aeproc.io._scratch.Spool`. Memory is then one chunk of decoded samples plus the
pieces' headers, whatever the file's length.

Records are found by walking the file (:func:`_chunks`): each record's length is read from
its own blockette 1000 (``2**exponent`` bytes; the header's byte order told from its
start year and day, as libmseed does), so a file whose records have several lengths (files
of different record lengths concatenated, a logger that changed its setting) is read in
chunks like any other. A record without a blockette 1000, or that is not a data record
(``D``, ``R``, ``Q`` or ``M`` after six sequence digits), is handed back to the eager reader
(:class:`NotStreamableError`): libmseed then finds the length by searching for the next
header, which is not reproduced here. A file whose last record is cut (it ends before
that record's length) is reported as such (:func:`_cut_message`).

What the eager read (``obspy.read`` of the whole file, then :func:`aeproc.io.mseed._rejoin`)
gives is kept exactly:

- libmseed joins a record to the last segment of its id when the record follows it
  (within half a sample, same rate and sample type). A chunk boundary would split such a
  segment, so at each boundary the last record of the id before it and the first record
  after it are decoded together by libmseed itself: one trace back means libmseed joins
  them, and the pieces are joined here too (its own rule, not a copy of it).
- The rejoining of µs-rounded pieces (``rejoin=True``) runs on the same pieces, in file
  order. It sorts pieces by start time, so a file whose pieces of one id are not in time
  order is handed back to the eager reader (:class:`NotStreamableError`).
- ``stats.mseed`` ``number_of_records`` counts a joined segment's records and
  ``filesize`` is the file's, as in the eager read.
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from aeproc.core.timing import onset_ns_from
from aeproc.io._common import add_processing, snap_rate
from aeproc.io._scratch import Spool

__all__ = ["CHUNK_BYTES", "NotStreamableError", "cut_inside_record", "read_in_chunks"]

#: Bytes of records handed to ObsPy at a time (rounded down to whole records).
CHUNK_BYTES = 1 << 23

_DATA_RECORD = frozenset(b"DRQM")


class NotStreamableError(Exception):
    """The file's layout needs the eager reader (module docstring)."""


#: The record lengths MiniSEED 2 allows (blockette 1000's exponent 7 … 20, as libmseed).
_MIN_EXP, _MAX_EXP = 7, 20
_HEADER_BYTES = 48


def _record_length(mm: Any, pos: int, size: int) -> tuple[int, tuple[Any, ...]] | None:
    """The length of the record at byte ``pos`` from its blockette 1000, and the header
    bytes that gave it (:func:`_same_layout`); None when fewer than the fixed header's 48
    bytes remain (a cut header). ``mm`` is a buffer of the file's bytes.

    Raises :class:`NotStreamableError` for a record that is not a data record or has no
    blockette 1000 (module docstring).
    """
    if size - pos < _HEADER_BYTES:
        return None
    h = bytes(mm[pos:pos + _HEADER_BYTES])
    if not h[:6].isdigit() or h[6] not in _DATA_RECORD:
        raise NotStreamableError(f"the record at byte {pos} is not a data record")
    big = _big_endian(int.from_bytes(h[20:22], "big"), int.from_bytes(h[22:24], "big"))
    order = "big" if big else "little"
    nxt, n_blk = int.from_bytes(h[46:48], order), h[39]
    chain = []  # the offsets of the blockettes read, up to blockette 1000
    for _ in range(n_blk):
        if nxt < _HEADER_BYTES or pos + nxt + 8 > size:
            break
        b = bytes(mm[pos + nxt:pos + nxt + 8])
        chain.append(nxt)
        if int.from_bytes(b[0:2], order) == 1000:
            exp = b[6]
            if not _MIN_EXP <= exp <= _MAX_EXP:
                break
            return 1 << exp, (big, h[39], h[46:48], tuple(chain))
        nxt = int.from_bytes(b[2:4], order)
        if not nxt:
            break
    raise NotStreamableError(f"the record at byte {pos} has no blockette 1000 (record length)")


def _big_endian(year: Any, day: Any) -> Any:
    """libmseed's byte-order test: the start year and day read big-endian are plausible."""
    return (year >= 1900) & (year <= 2500) & (day >= 1) & (day <= 366)


def _same_layout(mm: Any, pos: int, n: int, k: int, layout: tuple[Any, ...]) -> int:
    """How many of the ``k`` records of ``n`` bytes from ``pos`` (the first one's layout
    ``layout``, :func:`_record_length`) are data records whose walk reads the same header
    bytes and finds the same length: the first ``g`` of them are records of ``n`` bytes, as
    the record-by-record walk finds (vectorised, the usual file of one record length)."""
    big, n_blk, first, chain = layout
    if k <= 1 or chain[-1] + 8 > n:  # (a blockette read past the record: one at a time)
        return min(k, 1)
    r = np.frombuffer(mm[pos:pos + k * n], dtype=np.uint8).reshape(k, n)
    ok = ((r[:, :6] >= ord("0")) & (r[:, :6] <= ord("9"))).all(axis=1)
    ok &= np.isin(r[:, 6], list(_DATA_RECORD))
    year = r[:, 20].astype(np.int64) * 256 + r[:, 21]
    day = r[:, 22].astype(np.int64) * 256 + r[:, 23]
    ok &= _big_endian(year, day) == big
    ok &= r[:, 39] == n_blk
    ok &= (r[:, 46:48] == np.frombuffer(first, dtype=np.uint8)).all(axis=1)
    for off in chain:  # each blockette's type and next offset, and blockette 1000's length
        ok &= (r[:, off:off + 4] == r[0, off:off + 4]).all(axis=1)
    ok &= r[:, chain[-1] + 6] == r[0, chain[-1] + 6]
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if len(bad) else k


class _Chunk:
    """Whole records ``lo … hi`` of the file, with each record's offset in the chunk."""

    def __init__(self, lo: int, starts: list[int], hi: int) -> None:
        self.lo, self.hi = lo, hi
        self.starts = starts  # record starts, relative to lo
        self.ends = [*starts[1:], hi - lo]

    def records(self, chunk: np.ndarray) -> list[np.ndarray]:
        return [chunk[a:b] for a, b in zip(self.starts, self.ends, strict=True)]


def _chunks(mm: Any, size: int, chunk_bytes: int) -> Iterator[_Chunk | str]:
    """Consecutive whole records of about ``chunk_bytes`` (a chunk ends with the first
    record that reaches ``chunk_bytes`` past its start); the last item is the message of a
    cut last record (a str) when the file ends inside one. Each record's length is read
    from its header; the records that follow with the same layout are taken at once."""
    buf = memoryview(np.asarray(mm)) if size else memoryview(b"")
    try:
        pos, lo, starts, last_len = 0, 0, [], None
        while pos < size:
            got = _record_length(buf, pos, size)
            n = None if got is None else got[0]
            if n is None or pos + n > size:
                if starts:
                    yield _Chunk(lo, starts, pos)
                # a header cut under 48 bytes has no length: the previous record's is named
                yield _cut_message(size - pos, n if n is not None else last_len, at=pos)
                return
            assert got is not None
            need = -(-(lo + chunk_bytes - pos) // n)  # records until the chunk is full
            g = _same_layout(buf, pos, n, max(1, min(need, (size - pos) // n)), got[1])
            starts.extend(range(pos - lo, pos - lo + g * n, n))
            pos += g * n
            last_len = n
            if pos - lo >= chunk_bytes:
                yield _Chunk(lo, starts, pos)
                lo, starts = pos, []
        if starts:
            yield _Chunk(lo, starts, pos)
    finally:
        buf.release()


def _obspy_id(raw: bytes) -> str:
    sta, loc, cha, net = raw[0:5], raw[5:7], raw[7:10], raw[10:12]
    return ".".join(x.decode("ascii", "replace").strip() for x in (net, sta, loc, cha))


def _decode(buf: bytes) -> Any:
    import obspy

    return obspy.read(io.BytesIO(buf), format="MSEED")


class _Run:
    """One output trace being built: its head's header, sample count and spool."""

    def __init__(self, tr: Any, min_bytes: int | None, *, snap: bool) -> None:
        self.head = tr
        if snap:  # as _rejoin does to every piece
            self.head.stats.sampling_rate = snap_rate(tr.stats.sampling_rate)
        self.head_data_dtype = tr.data.dtype
        self.spool = Spool(tr.data.dtype, min_bytes=min_bytes)
        self.n = 0
        self.pieces = 0  # pieces of the eager read (segments libmseed gives) joined here
        self.records = 0
        self.last_start_ns = tr.stats.starttime.ns
        self.add(tr, new_piece=True)
        tr.data = np.empty(0, dtype=self.head_data_dtype)  # the samples live in the spool

    def add(self, tr: Any, *, new_piece: bool) -> None:
        self.spool.append(tr.data)
        self.n += len(tr.data)
        self.pieces += int(new_piece)
        if self.pieces == 1:  # the head piece's records (the eager read keeps the head's stats)
            self.records += int(tr.stats.mseed.number_of_records)

    def expected_ns(self) -> int:
        return onset_ns_from(self.head.stats.starttime.ns, self.n, fs=self.head.stats.sampling_rate)

    def trace(self, filesize: int) -> Any:
        tr = self.head
        tr.data = self.spool.finish()
        tr.stats.mseed.number_of_records = self.records
        tr.stats.mseed.filesize = filesize
        return tr


def read_in_chunks(path: Path, *, rejoin: bool, resolution_ns: int,
                   min_bytes: int | None = None) -> tuple[list[Any], list[str], int]:
    """Decode ``path`` chunk by chunk (module docstring).

    Returns
    -------
    traces : list of obspy.Trace
        In the eager read's order (ids by first appearance, then time).
    messages : list of str
        The warnings ObsPy gave (a cut last record among them).
    n_pieces : list of int
        For each trace, how many eager pieces it joins (``rejoin`` notes it).
    """
    from aeproc.core._pages import release

    size = path.stat().st_size
    runs: dict[str, list[_Run]] = {}
    last_rec: dict[bytes, bytes] = {}  # id bytes → raw last record before the boundary
    messages: list[str] = []
    mm = np.memmap(path, dtype=np.uint8, mode="r") if size else np.empty(0, np.uint8)
    try:
        for c in _chunks(mm, size, CHUNK_BYTES):
            if isinstance(c, str):
                messages.append(c)
                break
            chunk = np.asarray(mm[c.lo:c.hi])
            recs = c.records(chunk)
            ids = [bytes(r[8:20]) for r in recs]
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                st = _decode(chunk.tobytes())
            messages += [str(w.message) for w in caught]
            first_in_chunk: dict[str, np.ndarray] = {}
            for raw, r in zip(ids, recs, strict=True):
                first_in_chunk.setdefault(_obspy_id(raw), r)
            seen: set[str] = set()
            for tr in st:
                cont = False
                if tr.id not in seen and tr.id in runs:
                    prev = last_rec.get(_raw_id(tr.id, last_rec))
                    head = first_in_chunk.get(tr.id)
                    cont = prev is not None and head is not None and _joins(prev, head)
                seen.add(tr.id)
                _place(runs, tr, cont=cont, rejoin=rejoin, resolution_ns=resolution_ns,
                       min_bytes=min_bytes)
            for raw, r in zip(ids, recs, strict=True):
                last_rec[raw] = r.tobytes()
            del st, chunk, recs
            release(mm)
    except BaseException:
        for rs in runs.values():
            for r in rs:
                r.spool.discard()
        raise
    finally:
        del mm
    out = [r for rs in runs.values() for r in rs]
    return [r.trace(size) for r in out], messages, [r.pieces for r in out]


def _cut_message(remaining: int, reclen: int | None, *, at: int) -> str:
    if reclen is None:
        return (f"truncated: the file ends {remaining} bytes into its first record, before "
                "the record's length")
    return (f"truncated: the file ends {remaining} bytes into a {reclen}-byte record at byte "
            f"{at} (libmseed skips such a record silently when it holds 128 bytes or more)")


def cut_inside_record(path: Path) -> str | None:
    """Why ``path`` ends inside a record (records of any lengths), or None when it ends at
    a record's end or its records cannot be walked (then only libmseed's own warnings can
    tell: :class:`NotStreamableError`)."""
    from aeproc.core._pages import release

    size = path.stat().st_size
    if not size:
        return None
    mm = np.memmap(path, dtype=np.uint8, mode="r")
    try:
        for c in _chunks(mm, size, CHUNK_BYTES):
            if isinstance(c, str):
                return c
            release(mm)
    except NotStreamableError:
        return None
    finally:
        del mm
    return None


def _raw_id(obspy_id: str, known: dict[bytes, bytes]) -> bytes | None:
    return next((raw for raw in known if _obspy_id(raw) == obspy_id), None)


def _joins(prev: bytes, head: np.ndarray) -> bool:
    """Whether libmseed joins record ``head`` to the segment ending with record ``prev``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return len(_decode(prev + head.tobytes())) == 1


def _place(runs: dict[str, list[_Run]], tr: Any, *, cont: bool, rejoin: bool,
           resolution_ns: int, min_bytes: int | None) -> None:
    """Append ``tr`` to its id's current run, or start a new run (see module docstring)."""
    mine = runs.setdefault(tr.id, [])
    cur = mine[-1] if mine else None
    if cur is not None and cont:
        cur.add(tr, new_piece=False)  # the same libmseed segment, cut by the chunk boundary
        return
    start = tr.stats.starttime.ns
    if rejoin and cur is not None and start < cur.last_start_ns:
        raise NotStreamableError(f"pieces of {tr.id} out of time order")
    if (rejoin and cur is not None
            and snap_rate(tr.stats.sampling_rate) == cur.head.stats.sampling_rate
            and tr.data.dtype == cur.head_data_dtype
            and abs(start - cur.expected_ns()) <= resolution_ns):
        cur.add(tr, new_piece=True)
        cur.last_start_ns = start
        return
    mine.append(_Run(tr, min_bytes, snap=rejoin))


def note_rejoined(traces: list[Any], pieces: list[int], log: Any) -> None:
    """What :func:`aeproc.io.mseed._concat` notes on a trace joined from several pieces."""
    for tr, k in zip(traces, pieces, strict=True):
        if k > 1:
            add_processing(tr, f"rejoined {k} MiniSEED pieces split by µs-rounded starts")
            log.info("%s: rejoined %d MiniSEED pieces", tr.id, k)
