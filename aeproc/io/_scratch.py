"""Samples decoded block by block into a read-only scratch map (bounded memory on reading).

Formats whose samples cannot be mapped in place (compressed MiniSEED records, scaled or
segmented TDMS channels, Vallen records) are decoded a block at a time and each block is
written to a scratch file; the file is then mapped read-only (mode ``"r"``, so
:func:`aeproc.core._pages.release` can drop its pages during a pass) and unlinked at
once. The samples never sit in memory whole: writing goes through the file (no dirty
pages of a writable map), and the map costs nothing until it is read.

Where the scratch file lives: a private folder ``aeproc-scratch-<pid>-*`` in
``$AEPROC_SCRATCH_DIR`` or else the system temporary folder (:func:`tempfile.gettempdir`,
``$TMPDIR``). The folder exists only while the blocks are written: it is removed as soon
as the map is open, and on any error; the disk space is freed when the samples are. A
reader killed with SIGKILL leaves its folder behind; the next reader removes folders
whose process is gone (as :func:`aeproc.core._util.atomic_path` does for temporaries).
Records smaller than :data:`MIN_BYTES` are assembled in memory (the map would gain
nothing), so small files behave exactly as before.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from aeproc.core._util import process_alive
from aeproc.core.errors import FormatError

__all__ = ["MIN_BYTES", "Spool", "assemble", "scratch_root"]

#: Records of at least this many bytes of samples go to a scratch map, smaller ones to memory.
MIN_BYTES = 1 << 26

_PREFIX = "aeproc-scratch-"


def scratch_root() -> Path:
    """The folder scratch folders are made in (``$AEPROC_SCRATCH_DIR`` or the temp folder)."""
    return Path(os.environ.get("AEPROC_SCRATCH_DIR") or tempfile.gettempdir())


def _remove_stale(root: Path) -> None:
    for d in root.glob(f"{_PREFIX}*-*"):
        pid = d.name.removeprefix(_PREFIX).split("-", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not process_alive(int(pid)):
            shutil.rmtree(d, ignore_errors=True)


class Spool:
    """Blocks appended one after another: in memory up to ``min_bytes``, then a scratch file.

    Parameters
    ----------
    dtype : numpy dtype
        The samples' type (each block is converted to it).
    min_bytes : int, optional
        Spill to a scratch file once this many bytes are held (default :data:`MIN_BYTES`;
        0 spills at the first block).
    """

    def __init__(self, dtype: Any, *, min_bytes: int | None = None) -> None:
        self.dtype = np.dtype(dtype)
        self.n = 0
        self._limit = MIN_BYTES if min_bytes is None else min_bytes
        self._held: list[np.ndarray] = []
        self._folder: Path | None = None
        self._fh: Any = None

    def append(self, block: np.ndarray) -> None:
        """Add ``block`` (flattened) after the samples already held."""
        b = np.ascontiguousarray(block, dtype=self.dtype).ravel()
        if not len(b):
            return
        self.n += len(b)
        if self._fh is None:
            self._held.append(b.copy() if np.may_share_memory(b, block) else b)
            if self.n * self.dtype.itemsize < self._limit:
                return
            self._spill()
            return
        self._fh.write(memoryview(b).cast("B"))

    def _spill(self) -> None:
        root = scratch_root()
        root.mkdir(parents=True, exist_ok=True)
        _remove_stale(root)
        self._folder = Path(tempfile.mkdtemp(prefix=f"{_PREFIX}{os.getpid()}-", dir=root))
        self._fh = open(self._folder / "samples.bin", "wb")  # noqa: SIM115 (closed in finish)
        for b in self._held:
            self._fh.write(memoryview(b).cast("B"))
        self._held = []

    def finish(self) -> np.ndarray:
        """The samples: in memory (small) or a read-only map of the unlinked scratch file."""
        try:
            if self._fh is None:
                if len(self._held) == 1:
                    return self._held[0]
                return (np.concatenate(self._held) if self._held
                        else np.empty(0, dtype=self.dtype))
            self._fh.close()
            return np.memmap(self._folder / "samples.bin", dtype=self.dtype, mode="r",
                             shape=(self.n,))
        finally:
            self.discard()

    def discard(self) -> None:
        """Forget the samples and remove the scratch folder (a map already made stays valid)."""
        self._held = []
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if self._folder is not None:
            with contextlib.suppress(OSError):
                shutil.rmtree(self._folder)
            self._folder = None


def assemble(blocks: Iterable[np.ndarray], *, n: int, dtype: Any, source: Any,
             min_bytes: int | None = None) -> np.ndarray:
    """Concatenate ``blocks`` (``n`` samples in all) into one 1-D array without holding them all.

    Parameters
    ----------
    blocks : iterable of numpy.ndarray
        The samples in order; each block is converted to ``dtype`` as it comes (callers
        give blocks of that type already).
    n : int
        The total number of samples the blocks hold (checked).
    dtype : numpy dtype
        The samples' type.
    source : object
        Named in the error if the blocks do not hold ``n`` samples.
    min_bytes : int, optional
        Below this size the array is assembled in memory (default :data:`MIN_BYTES`).

    Returns
    -------
    numpy.ndarray
        An in-memory array (small records), or a read-only :class:`numpy.memmap` of an
        unlinked scratch file.
    """
    dtype = np.dtype(dtype)
    limit = MIN_BYTES if min_bytes is None else min_bytes
    spool = Spool(dtype, min_bytes=0 if n * dtype.itemsize >= limit else limit)
    try:
        for b in blocks:
            spool.append(b)
            if spool.n > n:
                raise FormatError(f"{source}: more samples than the {n} the header says")
        if spool.n != n:
            raise FormatError(f"{source}: {spool.n} samples decoded, the header says {n}")
        return spool.finish()
    finally:
        spool.discard()
