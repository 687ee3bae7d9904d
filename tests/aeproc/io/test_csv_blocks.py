"""CSV recordings read in blocks (read_csv): the samples and errors of the whole-file read.

The truth is the reader as it was before blocks (:func:`_whole_file`, below: the whole text
decoded, ``splitlines``, one ``np.loadtxt`` of every data row): the blocked reader must give
the same samples bit for bit (compared as the integers of their bits, so NaN, -0.0 and
subnormals count) and the same error, message included, for every bad file. The text is
decoded a few characters at a time and parsed a few rows at a time, so every boundary
(inside a line, a ``\\r\\n``, a multi-byte character, a header) is crossed; ``MIN_BYTES`` 0
sends every column through a scratch map. Input files are hashed before and after.
"""

from __future__ import annotations

import csv
import hashlib
import io

import numpy as np
import pytest

import aeproc.io._scratch as scratch
import aeproc.io.arrays as arrays
from aeproc.core.errors import AeprocError, FormatError
from aeproc.io.arrays import read_csv


def _whole_file(p, columns=None):
    """The pre-block reader's names and columns (the reference; raises as it did)."""
    text = p.read_text(encoding="utf-8", errors="replace")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise FormatError(f"{p}: no data rows (the file holds only blank or comment lines)")
    try:
        delim = csv.Sniffer().sniff(lines[0], delimiters=",;\t ").delimiter
    except csv.Error:
        delim = ","
    if delim == " ":
        delim = None
    first = [c.strip() for c in lines[0].split(delim) if c.strip() != ""]
    try:
        [float(c) for c in first]
        header = None
    except ValueError:
        header = first
        lines = lines[1:]
    if not lines:
        raise FormatError(f"{p}: a header row but no data rows")
    width = len(header) if header is not None else len(first)
    names = header if header is not None else [str(i) for i in range(width)]
    try:
        arr = np.loadtxt(io.StringIO("\n".join(lines)), delimiter=delim, ndmin=2,
                         dtype=np.float64)
    except ValueError as exc:
        raise FormatError(f"{p}: cannot parse the data rows, the file is ragged, truncated "
                          f"or holds non-numbers ({exc})") from None
    if arr.shape[1] != width:
        raise FormatError(f"{p}: {arr.shape[1]} data columns but {width} header names")
    keep = list(range(width))
    if columns is not None:
        missing = [c for c in columns if c not in names]
        if missing:
            raise AeprocError(f"{p}: columns {missing} not found; the file has: "
                              f"{', '.join(names)}")
        keep = [names.index(c) for c in columns]
    return [names[k] for k in keep], [arr[:, k] for k in keep]


@pytest.fixture
def tiny_blocks(monkeypatch, tmp_path):
    monkeypatch.setattr(arrays, "CSV_TEXT_CHARS", 7)  # a read ends inside most lines
    monkeypatch.setattr(arrays, "CSV_BLOCK_ROWS", 3)
    monkeypatch.setattr(scratch, "MIN_BYTES", 0)  # every column through a scratch map
    monkeypatch.setenv("AEPROC_SCRATCH_DIR", str(tmp_path / "scratch"))


def _sha(p) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _bits(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64).view(np.uint64)


GOOD = {
    "header, commas, LF": b"a,b\n1.5,2\n3,4\n5,6\n7,8\n9,10\n11,12\n13,14\n",
    "no header, CRLF, a comment and blank lines":
        b"# made by hand\r\n1,2\r\n\r\n3,4\r\n  # in between\r\n5,6\r\n7,8\r\n9,10",
    "lone CR and form feeds": b"x;y\r1;2\r3;4\x0c5;6\r7;8\x0b9;10\r",
    "whitespace, tabs, in-line comments":
        b"0.1  0.2\n0.3\t0.4 # a note\n 0.5   0.6\n0.7 0.8 # last\n0.9 1.0\n",
    "17 digits, -0, subnormals, the largest and smallest normal":
        b"p,q\n0.12345678901234567,-0.0\n-1.7976931348623157e308,1e-320\n4.9e-324,1e308\n"
        b"2.2250738585072014e-308,-2.5e-310\n0.1,0.2\n",
    "multi-byte channel names across reads":
        "Kanal\u00e4\u00f6\u00fc\u20ac,\u00b5V\u2603\n1,2\n3,4\n5,6\n7,8\n".encode(),
    "invalid UTF-8 in the header": b"a\xff\xfeb,c\n1,2\n3,4\n5,6\n7,8\n",
    "one column, no trailing newline": b"1\n2\n3\n4\n5\n6\n7",
    "one row": b"1,2,3",
}


@pytest.mark.parametrize("content", GOOD.values(), ids=GOOD.keys())
def test_blocked_csv_read_is_the_whole_file_read_bit_for_bit(tmp_path, tiny_blocks, content):
    p = tmp_path / "rec.csv"
    p.write_bytes(content)
    before = _sha(p)
    names, cols = _whole_file(p)
    st = read_csv(p, sampling_rate_Hz=1e6)
    assert [tr.stats.channel for tr in st] == names
    for tr, ref in zip(st, cols, strict=True):
        assert tr.data.dtype == np.float64
        np.testing.assert_array_equal(_bits(tr.data), _bits(ref))  # exact, bits compared
        assert tr.stats.npts == len(ref)
    assert _sha(p) == before


def test_long_csv_columns_are_scratch_maps_with_the_whole_read_samples(tmp_path, tiny_blocks,
                                                                        monkeypatch, rng):
    """Three columns of random float64 written at 17 digits (round-trip exact), blocks of
    64 rows: each column is a read-only scratch map, the samples those of the whole read."""
    monkeypatch.setattr(arrays, "CSV_TEXT_CHARS", 4096)
    monkeypatch.setattr(arrays, "CSV_BLOCK_ROWS", 64)
    x = rng.normal(size=(5000, 3))
    p = tmp_path / "long.csv"
    np.savetxt(p, x, delimiter=",", fmt="%.17g", header="a,b,c", comments="")
    st = read_csv(p, sampling_rate_Hz=1e6, columns=["c", "a"])
    names, cols = _whole_file(p, columns=["c", "a"])
    assert [tr.stats.channel for tr in st] == names == ["c", "a"]
    for tr, ref, k in zip(st, cols, (2, 0), strict=True):
        assert isinstance(tr.data, np.memmap)
        assert not tr.data.flags.writeable
        np.testing.assert_array_equal(_bits(tr.data), _bits(ref))
        np.testing.assert_array_equal(_bits(tr.data), _bits(x[:, k]))  # %.17g round trip
    assert not any((tmp_path / "scratch").iterdir())  # the scratch folders are gone


BAD = {
    "a non-number in a later block": (b"a,b\n1,2\n3,4\n5,6\n7,8\n9,x\n11,12\n", None),
    "a short row inside a later block": (b"1,2\n3,4\n5,6\n7,8\n9,10\n11\n13,14\n", None),
    "a later block's first row is longer": (b"1,2\n3,4\n5,6\n7,8,9\n10,11,12\n", None),
    "a later block of its own column count": (b"1,2\n3,4\n5,6\n7,8,9\n1,2,3\n4,5,6\n", None),
    "an empty field": (b"a,b\n1,2\n3,4\n5,6\n,8\n", None),
    "more data columns than names": (b"a,b\n1,2,3\n4,5,6\n7,8,9\n1,2,3\n", None),
    "fewer data columns than names": (b"a,b,c\n1,2\n3,4\n5,6\n7,8\n", None),
    "ragged after a header mismatch": (b"a,b\n1,2,3\n4,5,6\n7,8,9\n1,2\n", None),
    "an unknown column": (b"a,b\n1,2\n3,4\n5,6\n7,8\n", ["b", "z"]),
    "an unknown column in a ragged file": (b"a,b\n1,2\n3,4\n5,6\n7\n", ["z"]),
    "only comments and blank lines": (b"# nothing\n\n   \n# more\n", None),
    "a header and no data rows": (b"a,b\n# none\n\n", None),
    "a cut last row": (b"a,b\n1,2\n3,4\n5,6\n7,", None),
    "an in-line comment on the first row (read as names)":
        (b"0.1  0.2 # first\n0.3\t0.4\n 0.5   0.6\n0.7 0.8\n", None),
}


@pytest.mark.parametrize(("content", "columns"), BAD.values(), ids=BAD.keys())
def test_blocked_csv_read_raises_the_whole_file_error(tmp_path, tiny_blocks, content,
                                                      columns):
    p = tmp_path / "bad.csv"
    p.write_bytes(content)
    before = _sha(p)
    with pytest.raises((FormatError, AeprocError)) as ref:
        _whole_file(p, columns=columns)
    with pytest.raises(type(ref.value)) as got:
        read_csv(p, sampling_rate_Hz=1e6, columns=columns)
    assert str(got.value) == str(ref.value)  # the same message, row numbers included
    assert _sha(p) == before
    assert not (tmp_path / "scratch").exists() or not any((tmp_path / "scratch").iterdir())
