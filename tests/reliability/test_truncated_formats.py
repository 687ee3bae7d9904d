"""A cut file in any format is an error naming the file, unless the user asks for the intact part.

Issue 13 item 4, for the formats whose readers said nothing (or only what a library logged):
TDMS (each segment's lead-in gives its length, so a cut last segment shows) and the Vallen
SQLite files (the header gives the page count, so a cut file shows before any query). The
truth for "the intact part" is the whole file read the same way: the intact samples are
its first samples, bit for bit.
"""

from __future__ import annotations

import shutil
import sqlite3

import numpy as np
import pytest
from nptdms import ChannelObject, TdmsWriter

import aeproc.io._scratch as scratch
from aeproc.cli import main
from aeproc.core.errors import FormatError
from aeproc.io.tdms import read_tdms
from aeproc.io.vallen import read_pridb_hits, read_tradb, read_trfdb

N_SEG, N_PER = 6, 5000


def _tdms(path, rng):
    """Six segments of 5000 float64 samples (one acquisition write each)."""
    x = rng.normal(0, 1e-3, N_SEG * N_PER)
    with TdmsWriter(path) as w:
        for k in range(N_SEG):
            w.write_segment([ChannelObject("ae", "hf", x[k * N_PER:(k + 1) * N_PER],
                                           properties={"wf_increment": 1e-6})])
    return x


@pytest.mark.parametrize("lazy_map", [True, False])
def test_a_cut_tdms_names_the_file_and_its_intact_part_is_the_start(tmp_path, rng,
                                                                    monkeypatch, lazy_map):
    if lazy_map:  # every channel through the scratch map, however small
        monkeypatch.setattr(scratch, "MIN_BYTES", 0)
    whole = tmp_path / "whole.tdms"
    x = _tdms(whole, rng)
    raw = whole.read_bytes()
    cut = tmp_path / "cut.tdms"
    cut.write_bytes(raw[:-8 * 1234 - 3])  # 1234.375 samples short of the end
    with pytest.raises(FormatError, match=r"cut\.tdms: the TDMS file is truncated") as exc:
        read_tdms(cut)
    assert "\n" not in str(exc.value)
    assert "allow_truncated=True" in str(exc.value)
    with pytest.warns(UserWarning, match=r"cut\.tdms.*truncated"):
        part = read_tdms(cut, allow_truncated=True)[0]
    # npTDMS keeps the whole samples of the cut chunk: 5000 - 1235 of the last segment
    assert part.stats.npts == N_SEG * N_PER - 1235
    np.testing.assert_array_equal(part.data, x[:part.stats.npts])  # bit for bit
    full = read_tdms(whole)[0]
    assert part.stats.sampling_rate == full.stats.sampling_rate
    assert part.stats.starttime == full.stats.starttime


def test_a_tdms_cut_inside_the_last_lead_in_is_an_error_too(tmp_path, rng):
    whole = tmp_path / "whole.tdms"
    _tdms(whole, rng)
    raw = whole.read_bytes()
    seg = len(raw) // N_SEG  # equal segments: the last starts at 5/6 of the file
    cut = tmp_path / "cut.tdms"
    cut.write_bytes(raw[:(N_SEG - 1) * seg + 20])  # 20 of the 28 lead-in bytes
    with pytest.raises(FormatError, match=r"cut\.tdms.*truncated"):
        read_tdms(cut)
    with pytest.warns(UserWarning, match="truncated"):
        part = read_tdms(cut, allow_truncated=True)[0]
    assert part.stats.npts == (N_SEG - 1) * N_PER  # the five complete segments


def test_a_cut_tdms_through_the_command_is_one_line_exit_2(tmp_path, rng, capsys):
    whole = tmp_path / "whole.tdms"
    _tdms(whole, rng)
    cut = tmp_path / "cut.tdms"
    cut.write_bytes(whole.read_bytes()[:-1000])
    code = main(["detect", str(cut), "-o", str(tmp_path / "cat.h5"), "--threshold-V", "0.01"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1, err
    assert "cut.tdms: the TDMS file is truncated" in err[0], err[0]
    assert not (tmp_path / "cat.h5").exists()


def _sqlite(path, n_rows=3000):
    """An SQLite file of many pages holding a Vallen-like ``ae_data`` table."""
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE ae_data (SetID INTEGER PRIMARY KEY, SetType INT, Time INT, "
                "Data BLOB)")
    con.execute("CREATE TABLE ae_globalinfo (Key TEXT, Value TEXT)")
    con.executemany("INSERT INTO ae_data VALUES (?, 2, ?, ?)",
                    [(i, 10 * i, bytes(100)) for i in range(1, n_rows + 1)])
    con.commit()
    con.close()


def test_a_cut_sqlite_file_is_refused_saying_how_much_is_missing(tmp_path):
    from aeproc.io.vallen_pridb import connect

    whole = tmp_path / "whole.pridb"
    _sqlite(whole)
    cut = tmp_path / "cut.pridb"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    with pytest.raises(FormatError, match=r"cut\.pridb: the pridb is truncated: \d+ bytes, "
                                          r"but its SQLite header says \d+ pages") as exc:
        connect(cut, table="ae_data", kind="pridb")
    assert "\n" not in str(exc.value)
    connect(whole, table="ae_data", kind="pridb").close()  # the whole file passes
    tiny = tmp_path / "tiny.pridb"
    tiny.write_bytes(whole.read_bytes()[:60])  # the signature, half a header
    with pytest.raises(FormatError, match=r"tiny\.pridb: the pridb is truncated \(60 bytes"):
        connect(tiny, table="ae_data", kind="pridb")


@pytest.mark.realdata
@pytest.mark.parametrize(("name", "reader"), [
    ("sample.pridb", read_pridb_hits),
    ("sample.tradb", read_tradb),
    ("bearing.tradb", read_tradb),
    ("sample.trfdb", read_trfdb),
])
def test_cut_copies_of_the_real_vallen_files_name_the_file(vallen_dir, tmp_path, name, reader):
    d = tmp_path / "cut"
    d.mkdir()
    src = vallen_dir / name
    cut = d / name
    cut.write_bytes(src.read_bytes()[: int(src.stat().st_size * 0.7)])
    with pytest.raises(FormatError, match=rf"{cut.stem}\.{cut.suffix[1:]}: the "
                                          rf"{cut.suffix[1:]} is truncated") as exc:
        reader(cut)
    assert "\n" not in str(exc.value)
    shutil.copy(src, d / f"whole{cut.suffix}")
    reader(d / f"whole{cut.suffix}")  # the same file whole reads
