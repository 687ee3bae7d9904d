"""Plain arrays: CSV/text columns and NumPy ``.npy`` files, with a rate you give.

These formats store samples only, so the sampling rate (and, if known, the start time)
come from the caller or the experiment file. One column (CSV) or one column of a 2-D
array of shape ``(n_samples, n_channels)`` (``.npy``) becomes one Trace.

- CSV: comma, semicolon, tab or whitespace separated; an optional header row gives the
  channel names; ``#`` starts a comment. Samples as float64, read in blocks (memory does
  not grow with the file: :func:`read_csv`).
- ``.npy``: loaded without pickle; the stored dtype is kept (float32 stays float32).
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._util import atomic_path
from aeproc.core.errors import AeprocError, FormatError
from aeproc.io._common import aeproc_meta, common_sampling_rate, existing_file, finalize
from aeproc.io._scratch import Spool
from models._checks import positive

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Stream, UTCDateTime

__all__ = ["read_csv", "read_npy", "write_csv", "write_npy"]


def _rate(sampling_rate_Hz: Any, path: Any) -> float:
    if sampling_rate_Hz is None:
        raise AeprocError(f"{path}: sampling_rate_Hz is required for CSV/.npy files (they do "
                          "not store a rate); pass sampling_rate_Hz=... (command line: "
                          "--sampling-rate-Hz) or set it in the experiment file")
    return positive(f"{path}: sampling_rate_Hz", sampling_rate_Hz, unit="Hz", error=AeprocError)


def _stream(columns: list[np.ndarray], names: list[str], *, fs: float, starttime: Any,
            unit: str, path: Any) -> Stream:
    from obspy import Stream, Trace, UTCDateTime

    t0 = UTCDateTime(0) if starttime is None else UTCDateTime(starttime)
    traces = []
    for name, col in zip(names, columns, strict=True):
        if col.size == 0:
            raise FormatError(f"{path}: column {name!r} holds no samples")
        if not (isinstance(col, np.memmap) and col.flags.c_contiguous):
            col = np.ascontiguousarray(col)  # (a contiguous memmap stays a lazy map)
        traces.append(Trace(data=col, header={
            "channel": name, "sampling_rate": fs, "starttime": t0,
            "aeproc": aeproc_meta(unit=unit, source=str(path))}))
    return finalize(Stream(traces), source=path)


#: Characters of text decoded at a time, and data rows parsed at a time, by :func:`read_csv`.
CSV_TEXT_CHARS = 1 << 22
CSV_BLOCK_ROWS = 1 << 16

#: What :meth:`str.splitlines` ends a line at.
_LINE_BREAKS = frozenset("\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029")


def _text_lines(path: Any) -> Iterator[list[str]]:
    """The lines of ``path`` as ``read_text(encoding="utf-8", errors="replace").splitlines()``
    gives them (blank lines aside), decoded :data:`CSV_TEXT_CHARS` at a time.

    A line cut by a read is carried to the next; a ``\r\n`` cut between two reads gives an
    extra blank line, which the caller drops as it drops every blank line.
    """
    with open(path, encoding="utf-8", errors="replace", newline="") as fh:
        rest = ""
        while text := fh.read(CSV_TEXT_CHARS):
            text = rest + text
            lines = text.splitlines()
            rest = lines.pop() if text[-1] not in _LINE_BREAKS else ""
            yield lines
        if rest:
            yield [rest]


def _data_lines(path: Any) -> Iterator[list[str]]:
    """The lines that hold something other than a ``#`` comment, a read at a time."""
    for lines in _text_lines(path):
        yield [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]


def _loadtxt(lines: list[str], delim: str | None, row0: int) -> np.ndarray:
    """``np.loadtxt`` of data rows ``row0 …``; an error names the row of the whole file's
    data rows, as one ``np.loadtxt`` of them all would."""
    try:
        return np.loadtxt(io.StringIO("\n".join(lines)), delimiter=delim, ndmin=2,
                          dtype=np.float64)
    except ValueError as exc:
        msg = re.sub(r"at row (\d+)", lambda m: f"at row {int(m.group(1)) + row0}", str(exc),
                     count=1)
        raise ValueError(msg) from None


def read_csv(
    path: str | os.PathLike[str],
    *,
    sampling_rate_Hz: float | None = None,
    starttime: UTCDateTime | str | None = None,
    columns: list[str] | None = None,
    unit: str = "V",
) -> Stream:
    """Read numeric columns of a CSV/text file into Traces.

    Parameters
    ----------
    path : path-like
        The text file. A first row that is not numeric is taken as channel names.
    sampling_rate_Hz : float
        Sampling rate of every column (required).
    starttime : obspy.UTCDateTime or ISO str, optional
        Time of the first sample (default 1970-01-01, i.e. relative times).
    columns : list of str, optional
        Read only these columns (by header name, or ``"0"``, ``"1"``, … without a header).
    unit : str
        Unit of the samples (``stats.aeproc.unit``), default ``"V"``.

    Returns
    -------
    obspy.Stream
        One float64 Trace per column; its channel code is the column name.

    Notes
    -----
    The file is read in blocks (:data:`CSV_TEXT_CHARS` characters decoded,
    :data:`CSV_BLOCK_ROWS` rows parsed at a time) and each column is appended to a
    :class:`aeproc.io._scratch.Spool`: memory does not grow with the file (a long column
    is a read-only scratch map). The rows are parsed by ``np.loadtxt`` block by block, so
    the samples are those of one ``np.loadtxt`` of all rows, bit for bit, and so are the
    errors: a bad row is named by its number among the data rows, a row whose column count
    differs from the first row's is found at its own row, and the errors found after
    parsing (columns versus header names, unknown ``columns``) come after every row was
    parsed, as they did when the file was read whole.
    """
    p = existing_file(path, what="CSV file")
    fs = _rate(sampling_rate_Hz, p)
    lines = _data_lines(p)
    later: list[str] = next((ls for ls in lines if ls), [])
    line0 = later.pop(0) if later else None
    if line0 is None:
        raise FormatError(f"{p}: no data rows (the file holds only blank or comment lines)")
    try:
        delim: str | None = csv.Sniffer().sniff(line0, delimiters=",;\t ").delimiter
    except csv.Error:
        delim = ","
    if delim == " ":
        delim = None  # any run of whitespace

    def split(line: str) -> list[str]:
        return [c.strip() for c in line.split(delim) if c.strip() != ""]

    first = split(line0)
    try:
        [float(c) for c in first]
        header = None
        later.insert(0, line0)
    except ValueError:
        header = first
    width = len(header) if header is not None else len(first)
    names = header if header is not None else [str(i) for i in range(width)]
    keep = list(range(width))
    missing: list[str] = []
    if columns is not None:
        missing = [c for c in columns if c not in names]
        keep = [names.index(c) for c in columns if c in names]
    spools = [Spool(np.float64) for _ in keep]
    try:
        n_cols, row0, first_row = None, 0, None
        for block in _blocks(later, lines):
            try:
                if first_row is not None:  # the block's first row against the file's first
                    _loadtxt([first_row, block[0]], delim, row0 - 1)
                arr = _loadtxt(block, delim, row0)
            except ValueError as exc:
                raise FormatError(f"{p}: cannot parse the data rows, the file is ragged, "
                                  f"truncated or holds non-numbers ({exc})") from None
            if first_row is None:
                first_row, n_cols = block[0], arr.shape[1]
            if n_cols == width and not missing:
                for sp, k in zip(spools, keep, strict=True):
                    sp.append(arr[:, k])
            row0 += len(block)
        if first_row is None:
            raise FormatError(f"{p}: a header row but no data rows")
        if n_cols != width:
            raise FormatError(f"{p}: {n_cols} data columns but {width} header names")
        if missing:
            raise AeprocError(f"{p}: columns {missing} not found; the file has: "
                              f"{', '.join(names)}")
        data = [sp.finish() for sp in spools]
    finally:
        for sp in spools:
            sp.discard()
    return _stream(data, [names[k] for k in keep], fs=fs, starttime=starttime, unit=unit,
                   path=p)


def _blocks(first: list[str], lines: Iterator[list[str]]) -> Iterator[list[str]]:
    """The data rows (``first``, then the reads of ``lines``) in lists of at least
    :data:`CSV_BLOCK_ROWS` rows (at most one read's rows more), the last one shorter."""
    block = list(first)
    for ls in lines:
        block.extend(ls)
        if len(block) >= CSV_BLOCK_ROWS:
            yield block
            block = []
    if block:
        yield block


def read_npy(
    path: str | os.PathLike[str],
    *,
    sampling_rate_Hz: float | None = None,
    starttime: UTCDateTime | str | None = None,
    unit: str = "V",
    lazy: bool = True,
) -> Stream:
    """Read a ``.npy`` array (1-D, or 2-D as ``(n_samples, n_channels)``) into Traces.

    Parameters are those of :func:`read_csv`; channel codes are ``"0"``, ``"1"``, ….
    The stored dtype is kept; the file is loaded with ``allow_pickle=False``.
    ``lazy=True`` (default) maps the file read-only (``np.load(mmap_mode="r")``): a 1-D
    array (or one column, or a Fortran-ordered array) costs no memory until it is used,
    and writing into its samples raises ``ValueError`` (copy first to change them). The
    columns of a C-ordered multi-column array are not contiguous and are copied into
    memory when small, and block by block into read-only scratch maps when long
    (:mod:`aeproc.io._scratch`; each column is one pass over the file, so store long
    records one channel per file, or as HDF5). ``lazy=False`` reads the whole file into
    memory.
    """
    p = existing_file(path, what=".npy file")
    fs = _rate(sampling_rate_Hz, p)
    try:
        try:
            arr = np.load(p, allow_pickle=False, mmap_mode="r" if lazy else None)
        except ValueError:
            if not lazy:
                raise
            arr = np.load(p, allow_pickle=False)  # e.g. an empty array cannot be mapped
    except (ValueError, EOFError, OSError) as exc:
        raise FormatError(f"{p}: not a readable .npy file, it is truncated or damaged "
                          f"({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise FormatError(f"{p}: dtype {arr.dtype} is not numeric (int, uint or float)")
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise FormatError(f"{p}: array of shape {arr.shape}; expected (n_samples,) or "
                          "(n_samples, n_channels)")
    return _stream([_column(arr, k, p) for k in range(arr.shape[1])],
                   [str(k) for k in range(arr.shape[1])], fs=fs, starttime=starttime,
                   unit=unit, path=p)


def _column(arr: np.ndarray, k: int, path: Any) -> np.ndarray:
    """Column ``k``; a strided column of a long map is copied in blocks to a scratch map."""
    col = arr[:, k]
    if not isinstance(arr, np.memmap) or col.flags.c_contiguous:
        return col
    from aeproc.core._pages import release
    from aeproc.io._scratch import assemble

    def blocks():
        step = max(1, (1 << 24) // max(1, arr.strides[0]))  # ~16 MiB of rows at a time
        for lo in range(0, len(col), step):
            yield np.ascontiguousarray(col[lo:lo + step])
            release(arr)

    return assemble(blocks(), n=len(col), dtype=col.dtype, source=path)


def _columns(stream: Stream) -> np.ndarray:
    common_sampling_rate(stream, what="a stream written as one array")
    lengths = {tr.stats.npts for tr in stream}
    starts = {tr.stats.starttime.ns for tr in stream}
    if len(lengths) > 1 or len(starts) > 1:
        raise AeprocError("a stream written as one array needs traces of equal length and "
                          f"start; got npts {sorted(lengths)} and starts {sorted(starts)} ns")
    return np.column_stack([tr.data for tr in stream])


def write_npy(stream: Stream, path: str | os.PathLike[str]) -> None:
    """Write equal-length, equal-rate traces as one ``(n_samples, n_traces)`` ``.npy``, atomically.

    The rate and start are not stored (the format has no place for them): keep them, or
    use :func:`aeproc.io.hdf5.write_stream`, which stores everything.
    """
    arr = _columns(stream)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.save(fh, arr, allow_pickle=False)


def write_csv(stream: Stream, path: str | os.PathLike[str]) -> None:
    """Write equal-length, equal-rate traces as CSV columns (header = channel codes), atomically.

    Samples are written with ``repr`` precision (17 significant digits), so float64
    values read back bit-identical.
    """
    arr = _columns(stream)
    with atomic_path(path) as tmp:
        np.savetxt(tmp, arr, delimiter=",", fmt="%.17g",
                   header=",".join(tr.stats.channel or str(i) for i, tr in enumerate(stream)),
                   comments="")
