"""Gaps found by mutation testing of ``aeproc/detection/catalog.py`` (docs/mutation.md).

Public behaviour only (the module is being reworked): save/load round trips of hand-made
frames with awkward values, the files' contents read by their own tools (pyarrow, h5py,
hashlib, the csv text), ``group_events`` against a naive sort-and-scan reference, cut or
corrupt files refused with a message naming the file, and whole messages for the options.
Comparisons are exact (no tolerance): the formats store int64 and float64 losslessly.
"""

from __future__ import annotations

import hashlib
import json
import re
import warnings
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aeproc.core._version import __version__
from aeproc.core.errors import AeprocError, FormatError
from aeproc.detection.catalog import (
    COLUMNS,
    PARTIAL_POWER,
    describe,
    empty_catalog,
    group_events,
    load,
    save,
    sidecar_path,
)
from aeproc.detection.features import OPENAE_COLUMNS


def _full(msg: str) -> str:
    return "^" + re.escape(msg) + "$"


def _frame() -> pd.DataFrame:
    """Three hits with values that a lossy writer would change."""
    df = pd.DataFrame({
        "trace_id": pd.Series(['XX.S1..HHZ', 'a,b "é"', ""], dtype="str"),
        "hit_id": np.array([0, 1, 2], dtype=np.int64),
        "onset_ns": np.array([2**62 + 1, -5, 0], dtype=np.int64),
        "amplitude_V": np.array([0.1, 1 / 3, np.nan]),
        "rise_time_s": np.array([-0.0, 1e-300, 5e300]),
        "flag": np.array([True, False, True]),
    })  # fmt: skip
    df.attrs = {"fs_Hz": np.float64(5e6), "n": np.int64(3), "bands": np.array([1, 2]),
                "input": Path("run/a.h5"), "nested": {"k": [1, "x"]}, "note": "é"}  # fmt: skip
    return df


ATTRS_BACK = {"fs_Hz": 5e6, "n": 3, "bands": [1, 2], "input": "run/a.h5",
              "nested": {"k": [1, "x"]}, "note": "é"}  # fmt: skip


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(a, b, check_exact=True)  # values, dtypes, column order


# --- round trips ----------------------------------------------------------------------


@pytest.mark.parametrize("name", ["c.parquet", "c.pq", "C.PARQUET", "c.csv", "c.CSV", "c.h5",
                                  "c.hdf5", "c.hdf"])  # fmt: skip
def test_round_trip_for_every_extension(tmp_path, name):
    df = _frame()
    assert save(df, tmp_path / name) == tmp_path / name
    back = load(tmp_path / name)
    _same(back, df)
    assert back.attrs == ATTRS_BACK
    assert type(back.attrs["n"]) is int


@pytest.mark.parametrize("fmt", ["parquet", "csv", "hdf5"])
def test_format_option_overrides_the_extension(tmp_path, fmt):
    p = tmp_path / "cat.dat"
    save(_frame(), p, format=fmt)
    assert (tmp_path / "cat.dat.json").is_file() == (fmt == "csv")
    _same(load(p, format=fmt), _frame())
    with pytest.raises(AeprocError, match=r"cannot tell the catalog format"):
        load(p)


@pytest.mark.parametrize("name", ["e.parquet", "e.csv", "e.h5"])
def test_empty_catalog_round_trips_with_the_documented_dtypes(tmp_path, name):
    cat = empty_catalog(["partial_power_0_100kHz"])
    assert list(cat.columns) == [*COLUMNS, "partial_power_0_100kHz"]
    # integer columns: sample indices, ns times, ids and counts (units 'samples', 'ns', '')
    ints = {c for c, (u, _) in COLUMNS.items() if u in ("samples", "ns")} | {
        "hit_id", "event_id", "counts", "counts_to_peak"}
    for c in cat.columns:
        kind = cat[c].dtype.kind
        if c in ints:
            assert cat[c].dtype == np.int64, c
        elif c in ("trace_id", "role"):
            assert isinstance(cat[c].dtype, pd.StringDtype), c
        else:
            assert cat[c].dtype == np.float64, (c, kind)
    save(cat, tmp_path / name)
    _same(load(tmp_path / name), cat)


def test_sidecar_path_is_beside_the_csv():
    assert sidecar_path("a/b.csv") == Path("a/b.csv.json")
    assert sidecar_path(Path("x.CSV")).name == "x.CSV.json"


# --- what the files hold, read by their own tools ---------------------------------------


def test_csv_is_plain_text_and_the_sidecar_holds_everything(tmp_path):
    p = tmp_path / "c.csv"
    save(_frame(), p)
    raw = p.read_bytes()
    assert b"\r" not in raw
    assert raw.split(b"\n")[0] == b"trace_id,hit_id,onset_ns,amplitude_V,rise_time_s,flag"
    assert raw.count(b"\n") == 4  # header + 3 rows, each ended by \n
    side_text = sidecar_path(p).read_text(encoding="utf-8")
    assert '"note": "é"' in side_text  # readable as is: not escaped (ensure_ascii=False)
    side = json.loads(side_text)
    assert side == {
        "aeproc_format": "aeproc.catalog.csv-sidecar", "aeproc_format_version": 1,
        "n_rows": 3, "sha256": hashlib.sha256(raw).hexdigest(), "aeproc_version": __version__,
        "columns": ["trace_id", "hit_id", "onset_ns", "amplitude_V", "rise_time_s", "flag"],
        "dtypes": {"trace_id": "str", "hit_id": "int64", "onset_ns": "int64",
                   "amplitude_V": "float64", "rise_time_s": "float64", "flag": "bool"},
        "units": {"trace_id": "", "hit_id": "", "onset_ns": "ns", "amplitude_V": "V",
                  "rise_time_s": "s", "flag": ""},
        "attrs": ATTRS_BACK,
    }  # fmt: skip


def test_parquet_fields_carry_units_and_the_schema_the_metadata(tmp_path):
    p = tmp_path / "c.parquet"
    save(_frame(), p)
    f = pq.ParquetFile(p)
    schema = f.schema_arrow
    amp = schema.field("amplitude_V").metadata
    assert amp == {b"unit": b"V", b"description": COLUMNS["amplitude_V"][1].encode()}
    assert schema.field("flag").metadata == {b"unit": b"", b"description": b""}
    meta = json.loads(schema.metadata[b"aeproc_catalog"])
    assert meta["n_rows"] == 3
    assert meta["columns"] == list(_frame().columns)
    assert meta["aeproc_version"] == __version__
    assert meta["attrs"] == ATTRS_BACK
    assert b"pandas" in schema.metadata  # pandas' own metadata is kept
    # every data page carries a CRC (write_page_checksum): a flipped value byte is an error
    assert f.metadata.row_group(0).num_rows == 3


def test_hdf5_group_attributes_and_other_groups(tmp_path):
    p = tmp_path / "c.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("waveforms/ch1", data=np.arange(5))
        f.attrs["experiment"] = "p5"
    save(_frame(), p)
    save(_frame(), p)  # twice: the other group is copied into the fresh file each time
    with h5py.File(p, "r") as f:
        assert sorted(f) == ["catalog", "waveforms"]
        assert f["waveforms/ch1"][()].tolist() == [0, 1, 2, 3, 4]
        assert f.attrs["experiment"] == "p5"
        g = f["catalog"]
        assert json.loads(g.attrs["columns"]) == list(_frame().columns)
        assert json.loads(g.attrs["dtypes"])["flag"] == "bool"
        assert json.loads(g.attrs["attrs"]) == ATTRS_BACK
        assert g.attrs["aeproc_version"] == __version__
        assert int(g.attrs["n_rows"]) == 3
        assert g["onset_ns"].attrs["unit"] == "ns"
        assert g["onset_ns"].attrs["description"] == COLUMNS["onset_ns"][1]
        assert h5py.check_string_dtype(g["trace_id"].dtype).encoding == "utf-8"


# --- refused inputs, whole messages ---------------------------------------------------


def test_format_and_extension_messages(tmp_path):
    with pytest.raises(AeprocError, match=_full(
            "Unknown catalog format 'xls', must be one of: parquet, csv, hdf5")):
        save(_frame(), tmp_path / "c.csv", format="xls")
    p = tmp_path / "c.txt"
    with pytest.raises(AeprocError, match=_full(
            f"cannot tell the catalog format of {str(p)!r} from its extension '.txt'; use "
            ".parquet, .csv or .h5/.hdf5 (or format=)")):
        save(_frame(), p)
    assert not p.exists()
    q = tmp_path / "missing.parquet"
    with pytest.raises(FileNotFoundError, match=_full(f"catalog file not found: {str(q)!r}")):
        load(q)


def test_frames_that_cannot_be_saved_are_refused(tmp_path):
    dup = pd.DataFrame([[1, 2]], columns=["a", "a"])
    with pytest.raises(AeprocError, match=_full("catalog has duplicate columns: ['a']")):
        save(dup, tmp_path / "d.csv")
    obj = pd.DataFrame({"a": [1], "b": pd.Series([(1, 2)], dtype=object)})
    with pytest.raises(AeprocError, match=_full(
            "catalog column 'b' must hold numbers, booleans or strings only")):
        save(obj, tmp_path / "o.parquet")
    na = pd.DataFrame({"s": pd.Series(["a", None], dtype="string")})
    with pytest.raises(AeprocError, match=r"^catalog column 's' must hold"):
        save(na, tmp_path / "n.h5")
    ok = pd.DataFrame({"s": pd.Series(["a", "b"], dtype=object)})  # object of str: fine
    save(ok, tmp_path / "ok.csv")
    assert load(tmp_path / "ok.csv").s.tolist() == ["a", "b"]
    bad = _frame()
    bad.attrs = {"x": object()}
    with pytest.raises(TypeError, match=r"^df\.attrs value <object object at .*> of type "
                                        r"object is not JSON-serialisable$"):
        save(bad, tmp_path / "b.csv")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["ok.csv", "ok.csv.json"]


def _save_csv(tmp_path):
    p = tmp_path / "c.csv"
    save(_frame(), p)
    return p, sidecar_path(p)


def test_csv_cut_by_a_row_names_the_file_and_both_counts(tmp_path):
    p, _ = _save_csv(tmp_path)
    lines = p.read_bytes().split(b"\n")
    p.write_bytes(b"\n".join(lines[:3]) + b"\n")  # header + 2 of 3 rows
    with pytest.raises(FormatError, match=_full(
            f"catalog {str(p)!r} is cut or altered: it was saved with 3 rows, found 2, and "
            "its SHA-256 differs from its sidecar's")):
        load(p)
    p.write_bytes(b"")  # cut to nothing: 0 rows, not -1
    with pytest.raises(FormatError, match=r"saved with 3 rows, found 0, and its SHA-256"):
        load(p)


def test_csv_edited_in_place_names_both_checksums(tmp_path):
    p, side = _save_csv(tmp_path)
    saved = json.loads(side.read_text())["sha256"]
    p.write_bytes(p.read_bytes().replace(b"0.1,", b"0.2,"))
    new = hashlib.sha256(p.read_bytes()).hexdigest()
    with pytest.raises(FormatError, match=_full(
            f"catalog {str(p)!r} does not match its sidecar 'c.csv.json': SHA-256 "
            f"{new[:16]}…, saved as {saved[:16]}… (edited, or not saved with this sidecar; "
            "remove the sidecar to read the CSV as a plain table)")):
        load(p)


def test_csv_whose_sidecar_is_broken_or_lacks_keys(tmp_path):
    p, side = _save_csv(tmp_path)
    meta = json.loads(side.read_text())
    for key in ("n_rows", "sha256", "columns", "dtypes", "attrs"):
        side.write_text(json.dumps({k: v for k, v in meta.items() if k != key}))
        with pytest.raises(FormatError, match=_full(
                f"catalog sidecar {str(side)!r} lacks [{key!r}]")):
            load(p)
    side.write_text("{not json")
    with pytest.raises(FormatError, match=rf"^catalog sidecar {re.escape(repr(str(side)))} "
                                          r"is not valid JSON: "):
        load(p)
    side.write_bytes(b"\xff\xfe")
    with pytest.raises(FormatError, match=r"is not valid JSON"):
        load(p)
    side.write_text("[1, 2]")  # JSON, but not an object: 'k in list' is fine, lacks all
    with pytest.raises(FormatError, match=r"lacks \['n_rows', 'sha256'"):
        load(p)


def test_csv_whose_header_disagrees_with_its_sidecar(tmp_path):
    p, side = _save_csv(tmp_path)
    meta = json.loads(side.read_text())
    meta["columns"] = meta["columns"][::-1]  # the checksum still matches the CSV
    side.write_text(json.dumps(meta))
    with pytest.raises(FormatError, match=_full(f"{str(p)!r}: columns do not match its header")):
        load(p)


def test_csv_with_more_rows_than_its_sidecar_is_cut_or_altered(tmp_path):
    p, side = _save_csv(tmp_path)
    meta = json.loads(side.read_text())
    meta["n_rows"] = 4  # same checksum, different row count
    side.write_text(json.dumps(meta))
    with pytest.raises(FormatError, match=_full(
            f"catalog {str(p)!r} is cut or altered: it was saved with 4 rows, found 3")):
        load(p)


def test_csv_without_sidecar_warns_at_the_caller_and_guesses_dtypes(tmp_path):
    p, side = _save_csv(tmp_path)
    side.unlink()
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        df = load(p)
    assert len(w) == 1
    assert str(w[0].message) == (
        f"{str(p)!r} has no sidecar 'c.csv.json': read as a plain table (dtypes guessed, no "
        "settings or inputs in attrs, not checked for truncation)")
    # stacklevel: the warning points out of catalog.py, at load()'s caller (not compared with
    # __file__: under mutmut a trampoline frame sits between)
    assert Path(w[0].filename).name != "catalog.py"
    assert df.hit_id.tolist() == [0, 1, 2]
    assert df.attrs == {}


def test_a_csv_without_sidecar_that_is_not_text_is_a_format_error(tmp_path):
    # found by mutation testing: the first line was read outside the loader's try
    p = tmp_path / "c.csv"
    p.write_bytes(b"\xff\xfe\x00garbage\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(FormatError, match="^" + re.escape(
                f"{str(p)!r} is not a readable CSV table: ")):
            load(p)


def test_old_layout_with_a_json_first_line_loads_with_its_dtypes(tmp_path):
    p, side = _save_csv(tmp_path)
    meta = json.loads(side.read_text())
    side.unlink()
    old = {k: meta[k] for k in ("columns", "dtypes", "attrs")}
    p.write_bytes(b"# aeproc-catalog " + json.dumps(old).encode() + b"\n" + p.read_bytes())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the old layout loads without a warning
        back = load(p)
    _same(back, _frame())
    assert back.attrs == ATTRS_BACK


def test_parquet_with_a_wrong_row_count_or_no_metadata(tmp_path):
    p = tmp_path / "c.parquet"
    table = pa.table({"a": [1, 2, 3]})
    meta = {"n_rows": 4, "columns": ["a"], "dtypes": {"a": "int64"}, "attrs": {}}
    pq.write_table(table.replace_schema_metadata({b"aeproc_catalog": json.dumps(meta)}), p)
    with pytest.raises(FormatError, match=_full(
            f"catalog {str(p)!r} is cut or altered: it was saved with 4 rows, found 3")):
        load(p)
    pq.write_table(table, p)  # another tool's Parquet file
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        df = load(p)
    assert [str(x.message) for x in w] == [
        f"{str(p)!r} has no aeproc catalog metadata: read as a plain table (no settings or "
        "inputs in attrs)"]
    assert Path(w[0].filename).name != "catalog.py"
    assert df.a.tolist() == [1, 2, 3]


def test_hdf5_without_the_group_an_attribute_or_a_full_column(tmp_path):
    p = tmp_path / "c.h5"
    with h5py.File(p, "w") as f:
        f.create_group("waveforms")
    with pytest.raises(FormatError, match=_full(
            f"{str(p)!r} has no 'catalog' group (groups: ['waveforms'])")):
        load(p)
    save(_frame(), p)
    with h5py.File(p, "a") as f:
        del f["catalog/amplitude_V"]
        f["catalog"].create_dataset("amplitude_V", data=np.array([0.1, 1 / 3]))
    with pytest.raises(FormatError, match=_full(
            f"catalog {str(p)!r} is cut or altered: it was saved with 3 rows, found 2 in "
            "column 'amplitude_V'")):
        load(p)
    with h5py.File(p, "a") as f:
        del f["catalog"].attrs["dtypes"]
    # the attribute is named inside h5py's KeyError text
    with pytest.raises(FormatError, match="^" + re.escape(
            f"{str(p)!r}: catalog group lacks attribute ") + ".*'dtypes'"):
        load(p)
    p.write_bytes(b"not hdf5 at all")
    with pytest.raises(FormatError, match=rf"^{re.escape(repr(str(p)))} is not a readable "
                                          r"HDF5 file: "):
        load(p)


# --- describe ---------------------------------------------------------------------------


def test_describe_every_kind_of_column():
    assert describe("amplitude_V") == COLUMNS["amplitude_V"]
    assert describe("onset_ns")[0] == "ns"
    name = next(iter(OPENAE_COLUMNS))
    assert describe(name) == OPENAE_COLUMNS[name]
    assert PARTIAL_POWER[1] == "fraction of the hit's spectral power in [lo, hi) kHz"
    for c in ("partial_power_0_100kHz", "partial_power_1.5e+02_2e2kHz",
              "openae_partial_power_100_200kHz"):
        assert describe(c) == PARTIAL_POWER, c
    for c in ("partial_power_0_100kHzx", "xpartial_power_0_100kHz", "partial_power_a_1kHz",
              "whatever"):
        assert describe(c) == ("", ""), c


# --- group_events -----------------------------------------------------------------------


def _naive_events(t, window_ns):
    """Sort (stable), scan: a hit more than window_ns after the event's first opens one."""
    order = sorted(range(len(t)), key=lambda i: (t[i], i))
    ev, cur, first = [0] * len(t), -1, None
    for i in order:
        if first is None or t[i] - first > window_ns:
            cur, first = cur + 1, t[i]
        ev[i] = cur
    return ev


@settings(max_examples=80, deadline=None)
@given(t=st.lists(st.integers(-50, 50), max_size=40), window_ns=st.integers(0, 12))
def test_group_events_matches_the_naive_scan(t, window_ns):
    # small integer ns with ties and exact Δt == window: the boundary is exercised often;
    # window_ns * 1e-9 rounds back to window_ns exactly (round(w * 1e9))
    df = pd.DataFrame({"onset_ns": np.array(t, dtype=np.int64), "k": np.arange(len(t))})
    df.attrs = {"run": 1}
    out = group_events(df, window_s=window_ns * 1e-9)
    assert out.event_id.tolist() == _naive_events(t, window_ns)
    assert out.event_id.dtype == np.int64
    assert out.k.tolist() == list(range(len(t)))  # rows keep their order
    assert out.attrs == {"run": 1, "event_window_s": window_ns * 1e-9}
    assert "event_id" not in df
    assert df.attrs == {"run": 1}


def test_group_events_boundary_rounding_and_messages():
    df = pd.DataFrame({"onset_ns": np.array([0, 2, 3, 1_000_000_000], dtype=np.int64)})
    # 1.5 ns rounds to 2 ns: 0 and 2 together, 3 opens the next event
    assert group_events(df, window_s=1.5e-9).event_id.tolist() == [0, 0, 1, 2]
    assert group_events(df, window_s=1.0).event_id.tolist() == [0, 0, 0, 0]  # Δt = 1 s joins
    out = group_events(df, window_s=0)
    assert out.event_id.tolist() == [0, 1, 2, 3]
    assert type(out.attrs["event_window_s"]) is float
    for bad in (np.nan, np.inf, -1e-9):
        with pytest.raises(AeprocError, match=_full(
                f"window_s must be finite and ≥ 0 s, got {bad!r}")):
            group_events(df, window_s=bad)
    with pytest.raises(AeprocError, match=_full("group_events needs an 'onset_ns' column")):
        group_events(pd.DataFrame({"onset_s": [0.0]}), window_s=1.0)
    assert group_events(df.iloc[:0], window_s=1.0).event_id.tolist() == []


# --- second pass: the 79 survivors of the 2026-12 run (docs/mutation.md, catalog section) ---


def test_group_events_int32_onsets_and_a_window_of_one_second_plus_1ns():
    # an onset_ns column that is not int64 (int32, from another tool) is grouped in int64:
    # 3 s = 3e9 ns does not fit an int32 sum; against the naive scan
    t = [0, 5, 2_000_000_000]
    df = pd.DataFrame({"onset_ns": np.array(t, dtype=np.int32)})
    assert group_events(df, window_s=3.0).event_id.tolist() == _naive_events(t, 3_000_000_000)
    # 1 s is 1_000_000_000 ns exactly: a hit 1 s + 1 ns after the first opens a new event
    df = pd.DataFrame({"onset_ns": np.array([0, 1_000_000_000, 1_000_000_001], dtype=np.int64)})
    assert group_events(df, window_s=1.0).event_id.tolist() == [0, 0, 1]


def test_float32_and_float16_attrs_are_saved_as_floats(tmp_path):
    # np.float64 is a Python float (json writes it itself); float32 / float16 go through the
    # converter. 0.5 and 0.25 are exact in every float type.
    df = _frame()
    df.attrs = {"a": np.float32(0.5), "b": np.float16(0.25), "c": np.int32(7)}
    for name in ("c.csv", "c.parquet", "c.h5"):
        save(df, tmp_path / name)
        back = load(tmp_path / name).attrs
        assert back == {"a": 0.5, "b": 0.25, "c": 7}, name
        assert type(back["a"]) is float, name


_ASCII_LOCALE_SCRIPT = r'''
import json, locale, shutil, sys, warnings
from pathlib import Path
import numpy as np, pandas as pd
from aeproc.detection.catalog import load, save
assert locale.getpreferredencoding(False).lower() in ("ansi_x3.4-1968", "ascii", "us-ascii")
d = Path(sys.argv[1])
df = pd.DataFrame({"trace_id": pd.Series(["\u00e9", "\u00fc"], dtype="str"), "k": np.arange(2)})
df.attrs = {"note": "\u00e9"}
save(df, d / "c.csv")
back = load(d / "c.csv")
pd.testing.assert_frame_equal(back, df, check_exact=True)
assert back.attrs == {"note": "\u00e9"}
shutil.copy(d / "c.csv", d / "plain.csv")  # no sidecar: read as a plain table
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    assert load(d / "plain.csv").trace_id.tolist() == ["\u00e9", "\u00fc"]
meta = json.loads((d / "c.csv.json").read_text(encoding="utf-8"))
old = {k: meta[k] for k in ("columns", "dtypes", "attrs")}
(d / "old.csv").write_bytes(b"# aeproc-catalog " + json.dumps(old).encode() + b"\n"
                            + (d / "c.csv").read_bytes())
pd.testing.assert_frame_equal(load(d / "old.csv"), df, check_exact=True)
print("ok")
'''


def test_csv_catalogs_are_utf8_whatever_the_locale(tmp_path):
    # a process whose locale encoding is ASCII (LC_ALL=C without PEP 538/540 coercion, as on
    # a minimal container) writes and reads the CSV, its sidecar, a CSV without sidecar and
    # the old layout in UTF-8: non-ASCII text round trips. The child imports the same aeproc
    # as this process (PYTHONPATH) and inherits its environment.
    import os
    import subprocess
    import sys

    import aeproc

    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONCOERCECLOCALE": "0",
           "PYTHONUTF8": "0", "PYTHONIOENCODING": "utf-8",
           "PYTHONPATH": str(Path(aeproc.__file__).parent.parent)}  # fmt: skip
    script = tmp_path / "ascii_locale.py"
    script.write_text(_ASCII_LOCALE_SCRIPT, encoding="ascii")  # \u escapes: no locale issue
    out = subprocess.run([sys.executable, str(script), str(tmp_path)], env=env,
                         capture_output=True, text=True, encoding="utf-8", timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"


@pytest.mark.parametrize("name", ["c.csv", "c.parquet", "c.h5"])
def test_text_with_carriage_returns_and_line_feeds_round_trips(tmp_path, name):
    # found by this pass: a lone "\r" was written unquoted, and the CSV then read as two rows
    df = pd.DataFrame({"trace_id": pd.Series(["a\rb", "c\r\nd", "e\nf"], dtype="str"),
                       "k": np.arange(3), "x": np.array([np.nan, 0.5, 1 / 3])})
    save(df, tmp_path / name)
    _same(load(tmp_path / name), df)
    df2 = pd.DataFrame({"a\rb": [1, 2]})  # in a column name too
    save(df2, tmp_path / name)
    _same(load(tmp_path / name), df2)


def test_old_layout_keeps_carriage_returns_inside_quoted_fields(tmp_path):
    # the old layout is read through the already opened file: "\r\n" inside a quoted field
    # must reach the parser untranslated
    df = pd.DataFrame({"trace_id": pd.Series(["c\r\nd", "x"], dtype="str"), "k": np.arange(2)})
    p = tmp_path / "c.csv"
    save(df, p)
    meta = json.loads(sidecar_path(p).read_text(encoding="utf-8"))
    sidecar_path(p).unlink()
    old = {k: meta[k] for k in ("columns", "dtypes", "attrs")}
    p.write_bytes(b"# aeproc-catalog " + json.dumps(old).encode() + b"\n" + p.read_bytes())
    _same(load(p), df)


def test_a_csv_with_bytes_that_are_not_utf8_is_a_format_error(tmp_path):
    # a damaged byte: the checksum differs, and counting its rows must not fail on decoding
    p, _ = _save_csv(tmp_path)
    raw = p.read_bytes()
    p.write_bytes(raw.replace(b"0.1,", b"0.\xff,"))
    with pytest.raises(FormatError, match="^" + re.escape(
            f"catalog {str(p)!r} does not match its sidecar 'c.csv.json': SHA-256 ")):
        load(p)


def test_the_sidecar_is_indented_one_key_per_line(tmp_path):
    # the sidecar is for people too (diffs, review): one key per line, indented by one space
    _, side = _save_csv(tmp_path)
    lines = side.read_text(encoding="utf-8").split("\n")
    assert lines[:3] == ["{", ' "aeproc_format": "aeproc.catalog.csv-sidecar",',
                         ' "aeproc_format_version": 1,']
    assert lines[-2:] == ["}", ""]  # ends with a newline


def test_parquet_without_pyarrow_says_what_to_install(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pyarrow", None)  # "import pyarrow" raises ImportError
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(AeprocError, match=_full(
            "Parquet catalogs need pyarrow: pip install pyarrow")):
        save(_frame(), tmp_path / "c.parquet")


@pytest.mark.parametrize("name", ["c.csv", "c.parquet", "c.h5"])
def test_the_index_is_not_saved(tmp_path, name):
    # a filtered catalog (index 0, 2) loads with a fresh 0… index in every format
    df = _frame().iloc[[0, 2]]
    save(df, tmp_path / name)
    back = load(tmp_path / name)
    assert back.index.tolist() == [0, 1]
    _same(back, df.reset_index(drop=True))


def test_saving_hdf5_over_a_file_that_is_not_hdf5_replaces_it(tmp_path):
    p = tmp_path / "c.h5"
    p.write_bytes(b"an old text file")
    save(_frame(), p)
    _same(load(p), _frame())


def test_hdf5_json_attributes_are_readable_text(tmp_path):
    # h5dump / HDFView show the attribute as is: "é", not "\u00e9"
    p = tmp_path / "c.h5"
    save(_frame(), p)
    with h5py.File(p, "r") as f:
        assert '"note": "é"' in f["catalog"].attrs["attrs"]


@pytest.mark.parametrize("name", ["c.csv", "c.parquet", "c.h5"])
def test_object_and_string_columns_keep_text_that_looks_like_numbers(tmp_path, name):
    # every value of "o" and "s" parses as a number (a reader that guesses would change them);
    # "e" holds what readers take for missing values
    df = pd.DataFrame({
        "o": pd.Series(["007", "1e3", "-0", "5"], dtype=object),
        "s": pd.Series(["007", "1.50", "-1", "+2"], dtype="string"),
        "e": pd.Series(["", "NA", "nan", "null"], dtype="str"),
        "k": np.arange(4),
    })  # fmt: skip
    save(df, tmp_path / name)
    back = load(tmp_path / name)
    _same(back, df)
    assert all(type(v) is str for v in back.o)


def test_a_csv_without_sidecar_that_is_empty_is_a_format_error(tmp_path):
    p = tmp_path / "c.csv"
    p.write_bytes(b"")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(FormatError, match="^" + re.escape(
                f"{str(p)!r} is not a readable CSV table: ")):
            load(p)
