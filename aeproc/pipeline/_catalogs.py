"""The catalogs of a :class:`~aeproc.pipeline.Results`: in memory, or in a file and a few columns.

:func:`aeproc.pipeline.process` detects each role with
:func:`aeproc.detection.detector.detect_to_file`, which measures and writes the catalog a
superblock at a time, into a private temporary folder (:func:`catalog_folder`). The steps
after detection (spectra, stacks, coincidence, statistics) and the report read only
:data:`COLUMNS` (``trace_id`` as a categorical, a byte per hit, and five int64/float64
columns: ~41 bytes per hit instead of ~0.5 kB for the whole catalog), loaded once from the
file. :class:`Catalogs` is the mapping ``Results.catalogs``: ``catalogs[role]`` is the whole
catalog, loaded from the file on first access and kept (so it behaves as the dict of
DataFrames it was); :meth:`Catalogs.columns` is the few columns without loading the rest;
:meth:`Catalogs.path` the file (to copy instead of loading it).

The folder is removed when the :class:`Catalogs` is garbage-collected (or at exit); a process
killed with SIGKILL leaves it behind, and the next reader's scratch clean-up
(:mod:`aeproc.io._scratch`, same prefix and root: ``$AEPROC_SCRATCH_DIR`` or the system
temporary folder) removes folders whose process is gone.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import weakref
from collections.abc import Iterator, Mapping, MutableMapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

#: Columns the steps after detection and the report read: ``onset_ns`` (stacks, coincidence,
#: figures), ``onset_sample`` with ``trace_id`` (spectra), ``signal_strength_Vs`` (energy
#: stacks, statistics, figures), ``amplitude_V`` (catalog table, Fig. 7), ``amplitude_dBAE``
#: (the b-values of campaign summaries). Each is read from the file when the catalog has it.
COLUMNS = ("trace_id", "onset_ns", "onset_sample", "amplitude_V", "signal_strength_Vs",
           "amplitude_dBAE")


class _Folder:
    """A private temporary folder, removed when the last :class:`Catalogs` using it goes."""

    def __init__(self) -> None:
        from aeproc.io._scratch import _PREFIX, _remove_stale, scratch_root

        root = scratch_root()
        root.mkdir(parents=True, exist_ok=True)
        _remove_stale(root)  # folders of dead processes (this one's prefix is the scratch one)
        self.path = Path(tempfile.mkdtemp(prefix=f"{_PREFIX}{os.getpid()}-catalogs-", dir=root))
        self._finalizer = weakref.finalize(self, shutil.rmtree, str(self.path),
                                           ignore_errors=True)


def catalog_folder() -> _Folder:
    """A new private folder for a run's catalog files (module docstring)."""
    return _Folder()


def read_columns(path: Path, trace_id: pd.Categorical, attrs: Mapping[str, Any]
                 ) -> pd.DataFrame:
    """:data:`COLUMNS` of the HDF5 catalog at ``path`` (those it has), with ``trace_id`` the
    categorical :func:`~aeproc.detection.detector.detect_to_file` returned and its attrs.

    Numeric columns are read as stored (int64 / float64: the values of the whole catalog, bit
    for bit); the row count is checked against the file's.
    """
    import h5py
    import pandas as pd

    from aeproc.core.errors import FormatError

    cols: dict[str, Any] = {"trace_id": trace_id}
    with h5py.File(path, "r") as f:
        g = f["catalog"]
        n = int(g.attrs["n_rows"])
        if len(trace_id) != n:
            raise FormatError(f"catalog {str(path)!r}: {n} rows in the file, {len(trace_id)} "
                              "trace ids returned")
        for c in COLUMNS[1:]:
            if c in g:
                cols[c] = np.asarray(g[c][()])
    df = pd.DataFrame(cols)
    df.attrs = dict(attrs)
    return df


class Catalogs(MutableMapping):
    """Role -> hit catalog (``Results.catalogs``): DataFrames in memory, or files read lazily.

    A role set with ``catalogs[role] = df`` (or given to the constructor) is that DataFrame;
    a role :meth:`attach`-ed to a file is loaded whole (:func:`aeproc.detection.catalog.load`)
    on first access and kept. :meth:`columns` and :meth:`rows` never load the whole catalog.

    Examples
    --------
    >>> import pandas as pd
    >>> c = Catalogs({"hf": pd.DataFrame({"onset_ns": [1, 2]})})
    >>> list(c), c.rows("hf"), c.columns("hf") is c["hf"]
    (['hf'], 2, True)
    """

    def __init__(self, frames: Mapping[str, pd.DataFrame] | None = None) -> None:
        self._frames: dict[str, pd.DataFrame] = {}
        self._files: dict[str, Path] = {}
        self._light: dict[str, pd.DataFrame] = {}
        self._order: list[str] = []
        self._folders: list[_Folder] = []  # kept alive as long as their files are used
        for role, df in (frames or {}).items():
            self[role] = df

    # --- the mapping ----------------------------------------------------------------------

    def __getitem__(self, role: str) -> pd.DataFrame:
        if role in self._frames:
            return self._frames[role]
        if role in self._files:
            from aeproc.detection.catalog import load

            df = load(self._files[role])
            self._frames[role] = df
            return df
        raise KeyError(role)

    def __setitem__(self, role: str, df: pd.DataFrame) -> None:
        self._files.pop(role, None)
        self._light.pop(role, None)
        self._frames[role] = df
        if role not in self._order:
            self._order.append(role)

    def __delitem__(self, role: str) -> None:
        if role not in self._order:
            raise KeyError(role)
        for d in (self._frames, self._files, self._light):
            d.pop(role, None)
        self._order.remove(role)

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._order))

    def __len__(self) -> int:
        return len(self._order)

    def __contains__(self, role: object) -> bool:
        return role in self._order

    def __repr__(self) -> str:
        parts = [f"{r!r}: {self.rows(r)} rows" + (" (file)" if r in self._files
                                                  and r not in self._frames else "")
                 for r in self._order]
        return "Catalogs({" + ", ".join(parts) + "})"

    def __reduce__(self) -> tuple[Any, ...]:
        # another process cannot see this one's temporary files: the frames travel whole
        return (Catalogs, ({r: self[r] for r in self._order},))

    # --- file-backed roles ----------------------------------------------------------------

    def attach(self, role: str, path: Path, columns: pd.DataFrame, folder: _Folder) -> None:
        """``role``'s catalog is the file ``path`` (in ``folder``, kept alive with it);
        ``columns`` its :data:`COLUMNS` (:func:`read_columns`)."""
        self[role] = columns  # order and clean-up of an earlier value
        del self._frames[role]
        self._files[role] = Path(path)
        self._light[role] = columns
        if all(f is not folder for f in self._folders):
            self._folders.append(folder)

    def columns(self, role: str) -> pd.DataFrame:
        """The catalog's :data:`COLUMNS` (those it has), without loading the rest; for a
        catalog in memory, the catalog itself."""
        if role in self._light:
            return self._light[role]
        return self[role]

    def rows(self, role: str) -> int:
        """Hits in ``role``'s catalog (without loading it)."""
        return len(self.columns(role))

    def path(self, role: str) -> Path | None:
        """The temporary file holding ``role``'s catalog (valid while this object lives), or
        None for a catalog held in memory only."""
        if role not in self._order:
            raise KeyError(role)
        return self._files.get(role)

    def get_columns(self, role: str) -> pd.DataFrame | None:
        """:meth:`columns`, or None when ``role`` has no catalog."""
        return self.columns(role) if role in self else None
