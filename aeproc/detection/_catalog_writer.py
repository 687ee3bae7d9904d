"""A catalog written in parts: what :func:`aeproc.detection.catalog.save` writes, streamed.

:class:`CatalogWriter` takes the catalog's rows in consecutive parts (DataFrames, or dicts of
column arrays — numbers, or object arrays of str for the frame's ``str`` columns — with the
same columns and dtypes) and writes them as they come (an HDF5 catalog from such dicts
without pandas): CSV lines appended (the SHA-256 of
the bytes computed on the way, the sidecar written at the end), Parquet row groups
(``pyarrow.parquet.ParquetWriter``), HDF5 datasets (the parts are held until they make a
chunk's worth of rows, :data:`_H5_CHUNK_ROWS`: a smaller catalog is written at the close as
:func:`~aeproc.detection.catalog.save` writes it, datasets the size of the catalog, a larger
one to resizable datasets of such chunks). Everything goes to the temporary file of
:func:`aeproc.core._util.atomic_path`, renamed into place only when the last part is in and
the row count matches the one declared at the start (or, with ``n_rows=None``, the count is
taken when the last part is in: a Parquet file, whose schema holds the count, is then written
from a spool of its row groups at the end): a run killed or failing half-way leaves the old
file (or none), never a partial catalog. The file then loads
(:func:`aeproc.detection.catalog.load`) to the same frame the whole-frame ``save`` of
the concatenated parts gives: rows, order, columns, dtypes and attrs.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

from aeproc.core._util import atomic_path
from aeproc.core.errors import AeprocError

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

__all__ = ["CatalogWriter"]

#: Rows per HDF5 chunk of the resizable catalog datasets; a catalog of fewer rows is
#: written whole at the close (the parts held until then, at most this many rows).
_H5_CHUNK_ROWS = 1 << 16


class CatalogWriter:
    """Write a catalog of ``n_rows`` rows in parts, atomically (module docstring).

    Parameters
    ----------
    path : path
        The catalog file; the extension gives the format unless ``format`` is given.
    n_rows : int or None
        The rows the parts will hold in all (recorded in the file before the rows are);
        ``None``: not known in advance, the rows written.
    attrs : dict
        The catalog's ``df.attrs`` (JSON-serialisable).
    format : {'parquet', 'csv', 'hdf5'}, optional
        The format, whatever the extension.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import pandas as pd
    >>> from aeproc.detection.catalog import load
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "c.csv"
    >>> with CatalogWriter(p, n_rows=3, attrs={"a": 1}) as wr:
    ...     wr.write(pd.DataFrame({"x": [1, 2]}))
    ...     wr.write(pd.DataFrame({"x": [3]}))
    >>> load(p).x.tolist(), load(p).attrs
    ([1, 2, 3], {'a': 1})
    """

    def __init__(self, path: str | Path, *, n_rows: int | None, attrs: dict[str, Any],
                 format: str | None = None) -> None:
        from aeproc.detection.catalog import _kind

        self.path = Path(path)
        self.kind = _kind(self.path, format)
        self.n_rows = None if n_rows is None else int(n_rows)
        self.attrs = attrs
        self.written = 0
        self.meta: dict[str, Any] | None = None
        self._stack = contextlib.ExitStack()
        self._tmp: Path | None = None
        self._fh: Any = None
        self._sha: Any = None
        self._spool: Path | None = None  # Parquet row groups before the count is known
        self._held: list[Any] | None = []  # HDF5 parts before the datasets exist
        self._header = False  # CSV: the header line written

    def __enter__(self) -> CatalogWriter:
        self._tmp = self._stack.enter_context(atomic_path(self.path))
        return self

    def write(self, part: pd.DataFrame | Mapping[str, np.ndarray]) -> None:
        """Append the rows of ``part`` (same columns and dtypes as the first part)."""
        from aeproc.detection.catalog import _bare, _frame_of, _meta, _meta_columns, _n_rows

        if isinstance(part, Mapping):
            meta = _meta_columns(part, self.attrs)  # checks the columns' contents
            df = part if self.kind == "hdf5" else _frame_of(part)
        else:
            df = _bare(part)  # pandas copies attrs on every column access: none here
            meta = _meta(df, self.attrs)  # checks the columns' contents, as save() does
        if self.meta is None:
            self.meta = {**meta, "n_rows": self.n_rows}
            self._open(df)
        elif (meta["columns"], meta["dtypes"]) != (self.meta["columns"], self.meta["dtypes"]):
            raise AeprocError(f"catalog part for {str(self.path)!r} has columns/dtypes "
                              f"{meta['dtypes']}, the first part {self.meta['dtypes']}")
        n = _n_rows(df)
        if self.n_rows is not None and self.written + n > self.n_rows:
            raise AeprocError(f"catalog {str(self.path)!r}: more rows than the {self.n_rows} "
                              "declared")
        {"csv": self._csv, "parquet": self._parquet, "hdf5": self._hdf5}[self.kind](df)
        self.written += n

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if exc_type is None:
                if self.meta is None:
                    raise AeprocError(f"catalog {str(self.path)!r}: no part was written "
                                      "(a catalog with no rows is written as one empty part)")
                if self.n_rows is not None and self.written != self.n_rows:
                    raise AeprocError(f"catalog {str(self.path)!r}: {self.written} rows "
                                      f"written, {self.n_rows} declared")
                self._close()
        except BaseException as err:
            self._abort()
            self._stack.__exit__(type(err), err, err.__traceback__)
            raise
        if exc_type is not None:
            self._abort()
        self._stack.__exit__(exc_type, exc, tb)

    # --- formats -------------------------------------------------------------------------

    def _open(self, df: Any) -> None:
        assert self._tmp is not None
        assert self.meta is not None
        if self.kind == "csv":
            self._fh = open(self._tmp, "w", encoding="utf-8", newline="")  # noqa: SIM115
            self._sha = hashlib.sha256()
        elif self.kind == "parquet":
            from aeproc.detection.catalog import _parquet_schema, _pyarrow

            pa, pq = _pyarrow()
            table = pa.Table.from_pandas(df, preserve_index=False)
            self._schema = _parquet_schema(table, self.meta, self.attrs)
            target = self._tmp
            if self.n_rows is None:  # the schema holds the count: row groups spooled first
                target = self._spool = _spool_path(self.path)
            self._fh = pq.ParquetWriter(target, self._schema, write_page_checksum=True)
        else:
            self._open_hdf5(df)

    def _open_hdf5(self, df: Any) -> None:
        import h5py

        from aeproc.detection.catalog import _copy_other_groups

        self._fh = h5py.File(self._tmp, "w")
        _copy_other_groups(self.path, self._fh)
        self._group = self._fh.create_group("catalog")  # datasets: with the held parts

    def _csv(self, df: pd.DataFrame) -> None:
        # the header with the first part, even one without rows (then not again)
        text = df.to_csv(index=False, lineterminator="\n", header=not self._header)
        self._header = True
        data = text.encode("utf-8")
        self._sha.update(data)
        self._fh.write(text)

    def _parquet(self, df: pd.DataFrame) -> None:
        from aeproc.detection.catalog import _pyarrow

        pa, _ = _pyarrow()
        if len(df) or not self.n_rows:
            table = pa.Table.from_pandas(df, preserve_index=False)
            self._fh.write_table(table.cast(self._schema))

    def _hdf5(self, df: Any) -> None:
        from aeproc.detection.catalog import _n_rows

        if self._held is None:
            self._append(df, self.written)
            return
        self._held.append(df)
        if sum(_n_rows(p) for p in self._held) >= _H5_CHUNK_ROWS:
            self._resizable(self._held)
            self._held = None

    def _resizable(self, parts: list[Any]) -> None:
        """The catalog's resizable datasets, with the rows of the held ``parts``."""
        from aeproc.detection.catalog import _h5_describe, _h5_dtype, _n_rows

        first = parts[0]
        for c in first:
            ds = self._group.create_dataset(str(c), shape=(0,), maxshape=(None,),
                                            dtype=_h5_dtype(first[c]),
                                            chunks=(_H5_CHUNK_ROWS,))
            _h5_describe(ds, str(c))
        n0 = 0
        for p in parts:
            self._append(p, n0)
            n0 += _n_rows(p)

    def _append(self, df: Any, n0: int) -> None:
        """Write the rows of ``df`` (a frame or a dict of arrays) as the rows from ``n0`` on."""
        from aeproc.detection.catalog import _h5_values, _n_rows

        n = _n_rows(df)
        for c in df:
            ds = self._group[str(c)]
            ds.resize((n0 + n,))
            if n:
                ds[n0:n0 + n] = _h5_values(df[c])

    def _close(self) -> None:
        assert self.meta is not None
        if self.n_rows is None:
            self.meta["n_rows"] = self.written
        if self.kind == "csv":
            from aeproc.detection.catalog import _write_sidecar

            self._fh.close()
            _write_sidecar(self.path, self.meta, self._sha.hexdigest())
        elif self.kind == "parquet":
            self._fh.close()
            if self._spool is not None:
                self._unspool()
        else:
            from aeproc.detection.catalog import _h5_columns, _h5_meta

            if self._held is not None:  # fewer rows than a chunk: the datasets save() writes
                _h5_columns(self._group, self._held)
                self._held = None
            _h5_meta(self._group, self.meta)
            self._fh.close()
        self._fh = None

    def _unspool(self) -> None:
        """Copy the spooled row groups into the file, under the schema with the count."""
        from aeproc.detection.catalog import _PARQUET_KEY, _pyarrow

        assert self._spool is not None
        assert self.meta is not None
        _, pq = _pyarrow()
        meta = {**(self._schema.metadata or {}), _PARQUET_KEY: json.dumps(self.meta)}
        schema = self._schema.with_metadata(meta)
        src = pq.ParquetFile(self._spool)
        with pq.ParquetWriter(self._tmp, schema, write_page_checksum=True) as out:
            for i in range(src.num_row_groups):  # one row group in memory at a time
                out.write_table(src.read_row_group(i).cast(schema))
        src.close()
        self._spool.unlink()
        self._spool = None

    def _abort(self) -> None:
        self._held = None
        if self._fh is not None:
            with contextlib.suppress(Exception):
                self._fh.close()
            self._fh = None
        if self._spool is not None:
            self._spool.unlink(missing_ok=True)
            self._spool = None


def _spool_path(final: Path) -> Path:
    """A temporary file beside ``final``, named as :func:`atomic_path`'s temporaries (so the
    next write of ``final`` removes it if this process dies)."""
    import os
    import tempfile

    fd, name = tempfile.mkstemp(prefix=f".{final.name}.{os.getpid()}-", suffix=".tmp",
                                dir=final.parent)
    os.close(fd)
    return Path(name)

