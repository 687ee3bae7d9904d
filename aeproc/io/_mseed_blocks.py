"""MiniSEED decoded in chunks of records, into scratch maps: the eager read's result, bounded.

Compressed (Steim) records cannot be mapped, so :func:`read_in_chunks` hands ObsPy
:data:`CHUNK_BYTES` of whole records at a time (records have one length per file; the
length comes from the first record, :func:`obspy.io.mseed.util.get_record_information`)
and appends each decoded piece to a :class:`aeproc.io._scratch.Spool`. Memory is then one
chunk of decoded samples plus the pieces' headers, whatever the file's length.

What the eager read (``obspy.read`` of the whole file, then :func:`aeproc.io.mseed._rejoin`)
gives is kept exactly:

- libmseed joins a record to the last segment of its id when the record follows it
  (within half a sample, same rate and sample type). A chunk boundary would split such a
  segment, so at each boundary the last record of the id before it and the first record
  after it are decoded together by libmseed itself: one trace back means libmseed joins
  them, and the pieces are joined here too (its own rule, not a copy of it).
- The rejoining of µs-rounded pieces (``rejoin=True``) runs on the same pieces, in file
  order. It sorts pieces by start time, so a file whose pieces of one id are not in time
  order is handed back to the eager reader (:class:`NotStreamableError`), as is a file whose
  records do not all have the first record's length or are not all data records.
- ``stats.mseed`` ``number_of_records`` counts a joined segment's records and
  ``filesize`` is the file's, as in the eager read.
"""

from __future__ import annotations

import io
import warnings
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


def _record_ids(chunk: np.ndarray, reclen: int) -> list[bytes]:
    """The 12 header bytes naming each whole record's source (station … network)."""
    n = len(chunk) // reclen
    recs = chunk[: n * reclen].reshape(n, reclen)
    digits = recs[:, :6]
    if ((digits < ord("0")) | (digits > ord("9"))).any() or not np.isin(
            recs[:, 6], list(_DATA_RECORD)).all():
        raise NotStreamableError("a record that is not a data record of the first one's length")
    return [bytes(r) for r in recs[:, 8:20]]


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
    from obspy.io.mseed.util import get_record_information

    from aeproc.core._pages import release

    size = path.stat().st_size
    reclen = int(get_record_information(str(path))["record_length"])
    per = max(1, CHUNK_BYTES // reclen) * reclen
    runs: dict[str, list[_Run]] = {}
    last_rec: dict[bytes, bytes] = {}  # id bytes → raw last record before the boundary
    messages: list[str] = []
    mm = np.memmap(path, dtype=np.uint8, mode="r")
    try:
        for lo in range(0, size, per):
            chunk = np.asarray(mm[lo:lo + per])
            ids = _record_ids(chunk, reclen)
            if not ids:  # only the start of a record: the file is cut there
                messages.append(f"truncated record at byte {lo} of {size}")
                break
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                st = _decode(chunk.tobytes())
            messages += [str(w.message) for w in caught]
            first_in_chunk: dict[str, bytes] = {}
            for k, raw in enumerate(ids):
                first_in_chunk.setdefault(_obspy_id(raw), chunk[k * reclen:(k + 1) * reclen])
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
            for k, raw in enumerate(ids):
                last_rec[raw] = chunk[k * reclen:(k + 1) * reclen].tobytes()
            del st, chunk
            release(mm)
        if size % reclen:  # every record had the first one's length: the last is cut
            messages.append(_cut_message(size, reclen))
    except BaseException:
        for rs in runs.values():
            for r in rs:
                r.spool.discard()
        raise
    finally:
        del mm
    out = [r for rs in runs.values() for r in rs]
    return [r.trace(size) for r in out], messages, [r.pieces for r in out]


def _cut_message(size: int, reclen: int) -> str:
    return (f"truncated: the file ends {size % reclen} bytes into a {reclen}-byte record "
            f"(libmseed skips such a record silently when it holds 128 bytes or more)")


def cut_inside_record(path: Path) -> str | None:
    """Why ``path`` ends inside a record, if all its records have the first one's length.

    None when the file is a whole number of records, or when its records have several
    lengths (then only libmseed's own warnings can tell).
    """
    from obspy.io.mseed.util import get_record_information

    from aeproc.core._pages import release

    size = path.stat().st_size
    reclen = int(get_record_information(str(path))["record_length"])
    if size % reclen == 0:
        return None
    per = max(1, CHUNK_BYTES // reclen) * reclen
    mm = np.memmap(path, dtype=np.uint8, mode="r")
    try:
        for lo in range(0, size - size % reclen, per):
            _record_ids(np.asarray(mm[lo:min(lo + per, size - size % reclen)]), reclen)
            release(mm)
    except NotStreamableError:
        return None
    finally:
        del mm
    return _cut_message(size, reclen)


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
