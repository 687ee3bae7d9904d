"""The hit catalog: a pandas DataFrame with one documented column per quantity.

Every column is listed in :data:`COLUMNS` (name → (unit, description)); the unit
is also in the name. Metadata (detector settings, input files with their SHA-256,
the traces, the aeproc version) live in ``df.attrs`` and travel with the file.

Files (written atomically; loading gives back the same frame — columns, order,
dtypes, exact int64 and float values, attrs — also for a catalog with no rows;
every file carries its row count, and a file that was cut is an error on load):

- **Parquet** (``.parquet``), recommended for large catalogs: one column per
  catalog column (field metadata ``unit``, ``description``), page checksums, and
  the schema's key-value metadata ``aeproc_catalog`` (JSON: ``n_rows``,
  ``columns``, ``dtypes``, ``attrs``, ``aeproc_version``). Opens as is in pandas,
  pyarrow, polars, DuckDB, Spark.
- **CSV** (``.csv``): one header row (the column names, which carry the units)
  and one line per hit, floats in their shortest round-trip form, so
  ``pandas.read_csv`` and spreadsheets open it as is (text fields are quoted where
  needed; all of them when one holds a carriage return). The metadata are in the
  **sidecar** ``<name>.csv.json`` beside it (:func:`sidecar_path`): ``n_rows``,
  the ``sha256`` of the CSV file's bytes, ``columns``, ``dtypes``, ``units``,
  ``attrs``, ``aeproc_version``. :func:`load` checks the CSV against it; a CSV
  without a sidecar (made by another tool) loads with a warning, and the layout
  before the sidecar (a first line ``# aeproc-catalog {json}``) still loads.
- **HDF5** (``.h5``/``.hdf5``): group ``catalog/`` with one dataset per column
  (attributes ``unit`` and ``description``) and group attributes ``columns``,
  ``dtypes``, ``attrs`` (JSON), ``n_rows`` and ``aeproc_version``. Other groups
  already in the file (``waveforms/`` …) are kept.

A CSV pair is written as two temporary files; the sidecar is renamed into place
first and the CSV last. A run killed between the two renames leaves the new
sidecar beside the old CSV (or beside no CSV), which :func:`load` reports as a
checksum mismatch, never as a silently wrong catalog.

``df.attrs`` must be JSON-serialisable (after a round trip tuples come back as
lists); columns must hold numbers, booleans or strings.
"""

from __future__ import annotations

import csv
import json
import os
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._util import atomic_path, sha256_file
from aeproc.core._version import __version__
from aeproc.core.errors import AeprocError, FormatError
from aeproc.detection.features import OPENAE_COLUMNS
from aeproc.detection.tails import TAIL_COLUMNS

if TYPE_CHECKING:
    import pandas as pd

#: Catalog columns: name → (unit, description). ``partial_power_<lo>_<hi>kHz``
#: columns follow :data:`PARTIAL_POWER`.
COLUMNS: dict[str, tuple[str, str]] = {
    "trace_id": ("", "SEED id of the trace (NET.STA.LOC.CHA)"),
    "role": ("", "channel role: force, lf or hf ('' when unknown)"),
    "hit_id": ("", "hit number in the catalog, 0… in time order"),
    "event_id": ("", "event of the hit (hits within the event window); -1 before association"),
    "onset_sample": ("samples", "arrival on the trace's grid: trigger_sample, or the AIC pick "
                     "(df.attrs['onset_method'])"),
    "onset_ns": ("ns", "onset time in integer nanoseconds since 1970-01-01 UTC, exact"),
    "onset_s": ("s", "onset time since the start of the record (earliest trace start)"),
    "displacement_m": ("m", "shear displacement at the onset (rate × onset_s); NaN if no rate"),
    "trigger_sample": ("samples", "trigger: first threshold crossing or STA/LTA on"),
    "aic_onset_sample": ("samples", "the AIC onset pick (where the wave leaves the noise); "
                         "onset_sample with onset='aic'"),
    "start_sample": ("samples", "first sample of the feature window (trigger minus pretrigger)"),
    "peak_sample": ("samples", "sample of the peak amplitude"),
    "end_sample": ("samples", "last threshold crossing (STA/LTA: last cf ≥ off), inclusive"),
    "amplitude_V": ("V", "peak amplitude |v| at peak_sample, as recorded"),
    "amplitude_dBAE": ("dB_AE", "20 log10(amplitude_V / 1 µV) minus the preamplifier gain"),
    "rise_time_s": ("s", "(peak_sample - trigger_sample) / fs"),
    "duration_s": ("s", "(end_sample - trigger_sample) / fs"),
    "counts": ("", "positive threshold crossings in the hit (-1 without a threshold)"),
    "counts_to_peak": ("", "positive threshold crossings up to the peak (-1 without a threshold)"),
    "signal_strength_Vs": ("V s", "∫|v| dt over the hit (the paper's AE 'energy')"),
    "energy_V2s": ("V² s", "∫v² dt over the hit (AE-standard energy; 1 eu = 1e-14 V² s)"),
    "rms_V": ("V", "RMS of the hit samples"),
    "noise_rms_V": ("V", "RMS of the pretrigger window before the hit; NaN if empty"),
    "average_frequency_Hz": ("Hz", "counts / duration_s"),
    "ra_s_per_V": ("s/V", "RA value: rise_time_s / amplitude_V"),
    "peak_frequency_Hz": ("Hz", "frequency of the maximum of the hit's power spectrum"),
    "centroid_frequency_Hz": ("Hz", "spectral centroid Σ f P / Σ P of the hit"),
    **TAIL_COLUMNS,
}

#: Unit and description of the partial-power columns.
PARTIAL_POWER = ("", "fraction of the hit's spectral power in [lo, hi) kHz")
_PP = re.compile(r"^partial_power_([0-9.e+-]+)_([0-9.e+-]+)kHz$")

_INT_COLS = {"hit_id", "event_id", "onset_sample", "onset_ns", "trigger_sample", "start_sample",
             "peak_sample", "end_sample", "counts", "counts_to_peak", "aic_onset_sample",
             "tail_end_sample"}  # fmt: skip
_STR_COLS = {"trace_id", "role"}


def describe(column: str) -> tuple[str, str]:
    """``(unit, description)`` of a catalog column (``('', '')`` if it is an extra column)."""
    if column in COLUMNS:
        return COLUMNS[column]
    if column in OPENAE_COLUMNS:
        return OPENAE_COLUMNS[column]
    if _PP.match(column.removeprefix("openae_")):
        return PARTIAL_POWER
    return ("", "")


def empty_catalog(bands_columns: list[str] | None = None) -> pd.DataFrame:
    """A catalog with no rows and the standard columns and dtypes."""
    import pandas as pd

    cols: dict[str, Any] = {}
    for c in [*COLUMNS, *(bands_columns or [])]:
        if c in _INT_COLS:
            cols[c] = np.empty(0, dtype=np.int64)
        elif c in _STR_COLS:
            cols[c] = pd.Series([], dtype="str")
        else:
            cols[c] = np.empty(0, dtype=np.float64)
    return pd.DataFrame(cols)


def group_events(df: pd.DataFrame, *, window_s: float) -> pd.DataFrame:
    """Group hits (of any channels) into events: a copy of ``df`` with ``event_id`` set.

    Hits are taken in time order (``onset_ns``); the earliest hit not yet in an
    event opens one, and every later hit whose onset lies within ``window_s`` of
    that first hit (``Δt ≤ window_s``) joins it. Events are numbered 0… in time
    order. ``df`` is not modified.

    Examples
    --------
    >>> import pandas as pd
    >>> df = pd.DataFrame({"onset_ns": np.array([0, 500, 3_000, 3_100, 9_000], dtype=np.int64)})
    >>> group_events(df, window_s=1e-6).event_id.tolist()
    [0, 0, 1, 1, 2]
    """
    w = float(window_s)
    if not (np.isfinite(w) and w >= 0):
        raise AeprocError(f"window_s must be finite and ≥ 0 s, got {window_s!r}")
    if "onset_ns" not in df:
        raise AeprocError("group_events needs an 'onset_ns' column")
    out = df.copy()
    t = out["onset_ns"].to_numpy(dtype=np.int64)
    order = np.argsort(t, kind="stable")
    ts = t[order]
    window_ns = round(w * 1e9)
    ev_sorted = np.empty(len(ts), dtype=np.int64)
    i = ev = 0
    while i < len(ts):
        j = int(np.searchsorted(ts, ts[i] + window_ns, side="right"))
        ev_sorted[i:j] = ev
        ev += 1
        i = j
    ev_id = np.empty_like(ev_sorted)
    ev_id[order] = ev_sorted
    out["event_id"] = ev_id
    out.attrs = {**df.attrs, "event_window_s": w}
    return out


#: Catalog file formats and their extensions (the first one is what the docs use).
FORMATS: dict[str, tuple[str, ...]] = {
    "parquet": (".parquet", ".pq"),
    "csv": (".csv",),
    "hdf5": (".h5", ".hdf5", ".hdf"),
}
_LEGACY_CSV = "# aeproc-catalog "
_SIDECAR_FORMAT = "aeproc.catalog.csv-sidecar"
_PARQUET_KEY = b"aeproc_catalog"


def sidecar_path(path: str | os.PathLike[str]) -> Path:
    """The metadata file of a catalog CSV: ``x.csv`` → ``x.csv.json``, beside it.

    Examples
    --------
    >>> sidecar_path("run3/catalog.csv").as_posix()
    'run3/catalog.csv.json'
    """
    path = Path(path)
    return path.with_name(path.name + ".json")


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, os.PathLike):
        return os.fspath(o)
    raise TypeError(f"df.attrs value {o!r} of type {type(o).__name__} is not JSON-serialisable")


def _bare(df: pd.DataFrame) -> pd.DataFrame:
    """``df``'s columns without its ``attrs`` (the data not copied, nor the attrs).

    pandas deep-copies a frame's ``attrs`` into every column taken from it and every
    result of an operation on it: a catalog is checked and written from this frame,
    its attrs passed on their own.
    """
    import pandas as pd

    out = pd.DataFrame(df, copy=False)
    out.attrs = {}
    return out


def _meta(df: pd.DataFrame, attrs: dict[str, Any]) -> dict[str, Any]:
    """The metadata a catalog file records, the columns' contents checked.

    ``df`` is best a frame without attrs (:func:`_bare`; its own attrs are not used):
    ``attrs`` are the catalog's.
    """
    import pandas as pd

    dup = df.columns[df.columns.duplicated()].tolist()
    if dup:
        raise AeprocError(f"catalog has duplicate columns: {dup}")
    dtypes = {}
    for c in df.columns:
        col = df[c]
        if isinstance(col.dtype, pd.StringDtype):
            bad = bool(col.isna().any())  # missing strings would come back as ''
        else:
            bad = col.dtype.kind not in "biuf" and any(not isinstance(v, str) for v in col)
        if bad:
            raise AeprocError(f"catalog column {c!r} must hold numbers, booleans or strings only")
        dtypes[str(c)] = str(col.dtype)
    return _meta_of(len(df), dtypes, attrs)


def _meta_columns(cols: Mapping[str, np.ndarray], attrs: dict[str, Any]) -> dict[str, Any]:
    """:func:`_meta` of a catalog held as column arrays (numbers, booleans, or object arrays
    of str: the ``str`` columns of the frame the arrays stand for)."""
    dtypes = {}
    for c, v in cols.items():
        if v.dtype.kind not in "biuf" and any(not isinstance(s, str) for s in v):
            raise AeprocError(f"catalog column {c!r} must hold numbers, booleans or strings only")
        dtypes[str(c)] = str(v.dtype) if v.dtype.kind in "biuf" else "str"
    return _meta_of(_n_rows(cols), dtypes, attrs)


def _frame_of(cols: Mapping[str, np.ndarray]) -> pd.DataFrame:
    """The frame a catalog part held as column arrays stands for (object arrays of str as
    pandas' ``str`` columns, whatever the number of rows)."""
    import pandas as pd

    return pd.DataFrame({c: pd.Series(v, dtype="str") if v.dtype.kind == "O" else v
                         for c, v in cols.items()})


def _n_rows(part: Any) -> int:
    """The rows of a catalog part: a DataFrame, or a dict of column arrays."""
    if isinstance(part, Mapping):
        return len(next(iter(part.values()))) if part else 0
    return len(part)


def _meta_of(n_rows: int, dtypes: dict[str, str], attrs: dict[str, Any]) -> dict[str, Any]:
    return {
        "n_rows": n_rows,
        "columns": list(dtypes),
        "dtypes": dtypes,
        "attrs": json.loads(json.dumps(attrs, default=_jsonable)),
        "aeproc_version": __version__,
    }


def _kind(path: Path, format: str | None) -> str:
    if format is not None:
        if format not in FORMATS:
            raise AeprocError(
                f"Unknown catalog format {format!r}, must be one of: {', '.join(FORMATS)}"
            )
        return format
    ext = path.suffix.lower()
    for kind, exts in FORMATS.items():
        if ext in exts:
            return kind
    raise AeprocError(
        f"cannot tell the catalog format of {str(path)!r} from its extension {ext!r}; "
        "use .parquet, .csv or .h5/.hdf5 (or format=)"
    )


def save(df: pd.DataFrame, path: str | os.PathLike[str], *, format: str | None = None) -> Path:
    """Write a catalog to Parquet, CSV (+ sidecar) or HDF5, atomically.

    Parameters
    ----------
    df : pandas.DataFrame
        The catalog; columns of numbers, booleans or strings, JSON-serialisable ``attrs``.
    path : path
        The file; its extension gives the format (``.parquet``, ``.csv``, ``.h5``/``.hdf5``)
        unless ``format`` is given. A CSV also writes :func:`sidecar_path` ``(path)``.
    format : {'parquet', 'csv', 'hdf5'}, optional
        The format, whatever the extension.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    kind = _kind(path, format)
    body = _bare(df)  # no attrs: pandas would copy them on every column access
    meta = _meta(body, df.attrs)
    if kind == "parquet":
        _save_parquet(body, path, meta, df.attrs)
    else:
        {"hdf5": _save_hdf5, "csv": _save_csv}[kind](body, path, meta)
    return path


def _save_csv(df: pd.DataFrame, path: Path, meta: dict[str, Any]) -> None:
    # The data file is renamed last, after its sidecar (see the module docstring).
    # The csv writer quotes a text field holding "\n" but not one holding a lone "\r",
    # which readers take as a line end: then every text field (and the header) is quoted.
    cr = any("\r" in str(c) for c in df.columns) or any(
        df[c].astype(str).str.contains("\r", regex=False).any()
        for c in df.columns if df[c].dtype.kind not in "biuf")
    quoting = csv.QUOTE_NONNUMERIC if cr else csv.QUOTE_MINIMAL
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            df.to_csv(fh, index=False, lineterminator="\n", quoting=quoting)
        _write_sidecar(path, meta, sha256_file(tmp))


def _write_sidecar(path: Path, meta: dict[str, Any], sha256: str) -> None:
    """Write the sidecar of the CSV ``path`` (atomically), ``sha256`` its data's checksum."""
    side = {
        "aeproc_format": _SIDECAR_FORMAT,
        "aeproc_format_version": 1,
        "n_rows": meta["n_rows"],
        "sha256": sha256,
        "aeproc_version": meta["aeproc_version"],
        "columns": meta["columns"],
        "dtypes": meta["dtypes"],
        "units": {c: describe(c)[0] for c in meta["columns"]},
        "attrs": meta["attrs"],
    }
    with atomic_path(sidecar_path(path)) as tmp_side:
        tmp_side.write_text(json.dumps(side, ensure_ascii=False, indent=1) + "\n",
                            encoding="utf-8")  # fmt: skip


def _pyarrow() -> Any:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - pyarrow is a runtime dependency
        raise AeprocError("Parquet catalogs need pyarrow: pip install pyarrow") from None
    return pa, pq


def _save_parquet(df: pd.DataFrame, path: Path, meta: dict[str, Any],
                  attrs: dict[str, Any]) -> None:
    pa, pq = _pyarrow()
    table = pa.Table.from_pandas(df, preserve_index=False)
    table = table.cast(_parquet_schema(table, meta, attrs))
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, write_page_checksum=True)


def _parquet_schema(table: Any, meta: dict[str, Any], attrs: dict[str, Any]) -> Any:
    """The schema of a catalog table: units and descriptions per field, aeproc's metadata.

    ``table`` is made from a frame without attrs (:func:`_bare`); ``attrs`` go into its
    ``pandas`` metadata as ``pyarrow.Table.from_pandas`` puts a frame's attrs there (JSON,
    left out when not serialisable), which ``pandas.read_parquet`` gives back.
    """
    pa, _ = _pyarrow()
    fields = []
    for f in table.schema:
        unit, desc = describe(f.name)
        fields.append(f.with_metadata({"unit": unit, "description": desc}))
    schema_meta = {**(table.schema.metadata or {}), _PARQUET_KEY: json.dumps(meta)}
    pandas_meta = schema_meta.get(b"pandas")
    if pandas_meta is not None and attrs:
        try:
            json.dumps(attrs)
        except (TypeError, ValueError):  # what pyarrow writes then: no attributes
            pass
        else:
            described = json.loads(pandas_meta)
            described["attributes"] = attrs
            schema_meta[b"pandas"] = json.dumps(described).encode("utf8")
    return pa.schema(fields, metadata=schema_meta)


def _copy_other_groups(path: Path, f: Any) -> None:
    """Copy the groups of the HDF5 file ``path`` other than ``catalog`` (and its attributes)
    into the open file ``f``."""
    import h5py

    if path.is_file() and h5py.is_hdf5(path):
        # Keep the file's other groups by copying them into a fresh file (not by
        # deleting "catalog" in a copy: HDF5 does not reclaim that space, and every
        # re-save grew the file by the catalog's size).
        with h5py.File(path, "r") as old:
            for name in old:
                if name != "catalog":
                    old.copy(old[name], f, name)
            f.attrs.update(old.attrs)


def _save_hdf5(df: pd.DataFrame, path: Path, meta: dict[str, Any]) -> None:
    import h5py

    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        _copy_other_groups(path, f)
        g = f.create_group("catalog")
        _h5_columns(g, [df])
        _h5_meta(g, meta)


def _h5_dtype(col: pd.Series | np.ndarray) -> Any:
    """The HDF5 dtype of a catalog column (strings, checked by :func:`_meta`: UTF-8 text,
    explicit for zero rows)."""
    import h5py

    return np.asarray(col).dtype if col.dtype.kind in "biuf" else h5py.string_dtype("utf-8")


def _h5_values(col: pd.Series | np.ndarray) -> np.ndarray:
    """The values of a catalog column as an HDF5 dataset takes them."""
    if isinstance(col, np.ndarray):
        return col if col.dtype.kind in "biuf" else col.astype(object, copy=False)
    return col.to_numpy() if col.dtype.kind in "biuf" else col.to_numpy(dtype=object)


def _h5_describe(ds: Any, column: str) -> None:
    """The ``unit`` and ``description`` attributes of a column's dataset."""
    unit, desc = describe(column)
    ds.attrs["unit"] = unit
    ds.attrs["description"] = desc


def _h5_columns(g: Any, parts: list[Any]) -> None:
    """One dataset per column in the group ``g``, all rows at once: the rows of ``parts``
    (consecutive frames, or dicts of column arrays, with the same columns and dtypes), one
    after the other."""
    for c in parts[0]:
        values = [_h5_values(p[c]) for p in parts]
        data = values[0] if len(values) == 1 else np.concatenate(values)
        ds = g.create_dataset(str(c), data=data, dtype=_h5_dtype(parts[0][c]))
        _h5_describe(ds, str(c))


def _h5_meta(g: Any, meta: dict[str, Any]) -> None:
    """The catalog group's attributes (module docstring)."""
    for k in ("columns", "dtypes", "attrs"):
        g.attrs[k] = json.dumps(meta[k], ensure_ascii=False)
    g.attrs["aeproc_version"] = meta["aeproc_version"]
    g.attrs["n_rows"] = meta["n_rows"]


def load(path: str | os.PathLike[str], *, format: str | None = None) -> pd.DataFrame:
    """Read a catalog written by :func:`save` (same columns, dtypes and attrs).

    Parameters
    ----------
    path : path
        A ``.parquet``, ``.csv`` (with its sidecar :func:`sidecar_path`) or
        ``.h5``/``.hdf5`` catalog file.
    format : {'parquet', 'csv', 'hdf5'}, optional
        The format, whatever the extension.

    Returns
    -------
    pandas.DataFrame
        The catalog. A CSV without a sidecar, or a Parquet file without aeproc's
        metadata (made by another tool), is read as a plain table, with a warning.

    Raises
    ------
    aeproc.core.errors.FormatError
        The file is unreadable, or cut: its rows (or a CSV's checksum) disagree with
        the row count (and checksum) it was saved with.
    """
    path = Path(path)
    kind = _kind(path, format)
    if not path.is_file():
        raise FileNotFoundError(f"catalog file not found: {str(path)!r}")
    return {"hdf5": _load_hdf5, "csv": _load_csv, "parquet": _load_parquet}[kind](path)


def _restore(cols: dict[str, Any], meta: dict[str, Any], path: Path) -> pd.DataFrame:
    import pandas as pd

    df = pd.DataFrame({c: cols[c] for c in meta["columns"]})
    for c, dt in meta["dtypes"].items():
        if str(df[c].dtype) != dt:
            df[c] = df[c].astype(dt)
    df.attrs = meta["attrs"]
    return df


def _check_rows(path: Path, expected: int, found: int, detail: str = "") -> None:
    if expected != found:
        raise FormatError(
            f"catalog {str(path)!r} is cut or altered: it was saved with {expected} rows, "
            f"found {found}{detail}"
        )


def _load_hdf5(path: Path) -> pd.DataFrame:
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise FormatError(f"{str(path)!r} is not a readable HDF5 file: {exc}") from None
    with f:
        if "catalog" not in f:
            raise FormatError(f"{str(path)!r} has no 'catalog' group (groups: {list(f)})")
        g = f["catalog"]
        try:
            meta = {k: json.loads(g.attrs[k]) for k in ("columns", "dtypes", "attrs")}
        except KeyError as exc:
            raise FormatError(f"{str(path)!r}: catalog group lacks attribute {exc}") from None
        cols = {}
        for c in meta["columns"]:
            ds = g[c]
            if "n_rows" in g.attrs:
                _check_rows(path, int(g.attrs["n_rows"]), len(ds), f" in column {c!r}")
            cols[c] = ds.asstr()[()] if h5py.check_string_dtype(ds.dtype) else ds[()]
    return _restore(cols, meta, path)


def _load_parquet(path: Path) -> pd.DataFrame:
    pa, pq = _pyarrow()
    try:
        table = pq.ParquetFile(path, page_checksum_verification=True).read()
    except (pa.ArrowException, OSError) as exc:
        raise FormatError(f"{str(path)!r} is not a readable Parquet file: {exc}") from None
    raw = (table.schema.metadata or {}).get(_PARQUET_KEY)
    if raw is None:
        warnings.warn(f"{str(path)!r} has no aeproc catalog metadata: read as a plain table "
                      "(no settings or inputs in attrs)", stacklevel=3)  # fmt: skip
        return table.to_pandas()
    meta = json.loads(raw)
    _check_rows(path, meta["n_rows"], table.num_rows)
    df = table.to_pandas()
    return _restore({c: df[c] for c in df.columns}, meta, path)


def _load_csv(path: Path) -> pd.DataFrame:
    import pandas as pd

    side = sidecar_path(path)
    if side.is_file():
        return _load_csv_pair(path, side)
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            head = fh.readline()
            if head.startswith(_LEGACY_CSV):  # the layout before the sidecar
                return _read_csv_table(fh, json.loads(head[len(_LEGACY_CSV) :]), path)
    except UnicodeDecodeError as exc:
        raise FormatError(f"{str(path)!r} is not a readable CSV table: {exc}") from None
    warnings.warn(f"{str(path)!r} has no sidecar {side.name!r}: read as a plain table (dtypes "
                  "guessed, no settings or inputs in attrs, not checked for truncation)",
                  stacklevel=3)  # fmt: skip
    try:
        return pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise FormatError(f"{str(path)!r} is not a readable CSV table: {exc}") from None


def _load_csv_pair(path: Path, side: Path) -> pd.DataFrame:
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
        keys = ("n_rows", "sha256", "columns", "dtypes", "attrs")
        missing = [k for k in keys if k not in meta]
    except (json.JSONDecodeError, UnicodeDecodeError, TypeError) as exc:
        raise FormatError(f"catalog sidecar {str(side)!r} is not valid JSON: {exc}") from None
    if missing:
        raise FormatError(f"catalog sidecar {str(side)!r} lacks {missing}")
    sha = sha256_file(path)
    if sha != meta["sha256"]:
        with open(path, encoding="utf-8", errors="replace", newline="") as fh:
            found = max(sum(1 for _ in csv.reader(fh)) - 1, 0)
        _check_rows(path, meta["n_rows"], found, ", and its SHA-256 differs from its sidecar's")
        raise FormatError(
            f"catalog {str(path)!r} does not match its sidecar {side.name!r}: SHA-256 "
            f"{sha[:16]}…, saved as {str(meta['sha256'])[:16]}… (edited, or not saved with "
            "this sidecar; remove the sidecar to read the CSV as a plain table)"
        )
    with open(path, encoding="utf-8", newline="") as fh:
        df = _read_csv_table(fh, meta, path)
    _check_rows(path, meta["n_rows"], len(df))
    return df


def _read_csv_table(fh: Any, meta: dict[str, Any], path: Path) -> pd.DataFrame:
    import pandas as pd

    dtypes = meta["dtypes"]
    str_cols = [c for c, d in dtypes.items() if d in ("str", "string", "object")]
    raw = pd.read_csv(
        fh,
        dtype={c: str for c in str_cols},
        keep_default_na=False,
        na_values={c: [""] for c in dtypes if c not in str_cols},
    )
    if list(raw.columns) != meta["columns"]:
        raise FormatError(f"{str(path)!r}: columns do not match its header")
    return _restore({c: raw[c] for c in raw.columns}, meta, path)
