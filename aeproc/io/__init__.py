"""Reading recordings into ObsPy Streams: one module per format, one entry point.

:func:`read` picks the reader from ``format=``, else the file extension, else the file's
content, and falls back to :func:`obspy.read` (MiniSEED, SAC, WAV, GSE2, … every format
ObsPy knows). Every reader returns an :class:`obspy.Stream` with:

- sensor samples in volts (float32 or float64 as the source holds them: Vallen float32,
  TDMS scaled float64, CSV float64, ``.npy``/HDF5/MiniSEED as stored);
- ``trace.stats.aeproc`` (AttribDict): ``role``, ``sensor``, ``gain_dB``, ``calibration``,
  ``unit``, ``source`` (see :mod:`aeproc.io._common`); roles and calibrations come from
  an experiment file (:class:`aeproc.io.experiment.Experiment`) when the format has none;
- finite samples (a NaN or inf is an error naming file, trace and index);
- start times exact to the ns (see :mod:`aeproc.core.timing`).

========  ======================  ==========================================
format    extensions              module
========  ======================  ==========================================
HDF5      .h5 .hdf5               :mod:`aeproc.io.hdf5` (aeproc's own layout)
TDMS      .tdms                   :mod:`aeproc.io.tdms` (ObsPy plugin)
VALLEN    .tradb                  :mod:`aeproc.io.vallen` (ObsPy plugin)
VALLEN_PARAMETRIC  (none)         :mod:`aeproc.io.vallen` (pridb parametric inputs PA0…)
MISTRAS   .dta                    :mod:`aeproc.io.mistras` (ObsPy plugin; waveforms)
MISTRAS_PARAMETRIC  (none)        :mod:`aeproc.io.mistras` (time-driven/parametric Traces)
MSEED     .mseed .miniseed .ms    :mod:`aeproc.io.mseed` (rejoins MHz records)
CSV       .csv .txt .dat          :mod:`aeproc.io.arrays` (needs a rate)
NPY       .npy                    :mod:`aeproc.io.arrays` (needs a rate)
others    any ObsPy format        :func:`obspy.read`
========  ======================  ==========================================

The experiment description (:mod:`aeproc.io.experiment`) lives here too: it says which
file and trace is which sensor and how to calibrate it.

May import: aeproc.core, models
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from aeproc.core.errors import AeprocError, FormatError
from aeproc.io._common import existing_file, finalize

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Stream

__all__ = ["FORMATS", "known_formats", "read", "write"]

FORMATS: dict[str, tuple[str, ...]] = {
    "HDF5": (".h5", ".hdf5"),
    "TDMS": (".tdms",),
    "VALLEN": (".tradb",),
    "VALLEN_PARAMETRIC": (),  # by format= only: the PA0… Traces of a .pridb file
    "MISTRAS": (".dta",),
    "MISTRAS_PARAMETRIC": (),  # by format= only: the parametric Traces of a .DTA file
    "MSEED": (".mseed", ".miniseed", ".ms"),
    "CSV": (".csv", ".txt", ".dat"),
    "NPY": (".npy",),
}


def _reader(fmt: str) -> Callable[..., Stream]:
    if fmt == "HDF5":
        from aeproc.io.hdf5 import read_stream
        return read_stream
    if fmt == "TDMS":
        from aeproc.io.tdms import read_tdms
        return read_tdms
    if fmt == "VALLEN":
        from aeproc.io.vallen import read_tradb
        return read_tradb
    if fmt == "VALLEN_PARAMETRIC":
        from aeproc.io.vallen import read_pridb_parametric_stream
        return read_pridb_parametric_stream
    if fmt == "MISTRAS":
        from aeproc.io.mistras import read_dta
        return read_dta
    if fmt == "MISTRAS_PARAMETRIC":
        from aeproc.io.mistras import read_dta_parametric
        return read_dta_parametric
    if fmt == "MSEED":
        from aeproc.io.mseed import read_mseed
        return read_mseed
    if fmt == "CSV":
        from aeproc.io.arrays import read_csv
        return read_csv
    if fmt == "NPY":
        from aeproc.io.arrays import read_npy
        return read_npy
    raise KeyError(fmt)


def _obspy_formats() -> list[str]:
    from obspy.core.util.base import ENTRY_POINTS

    return sorted(ENTRY_POINTS["waveform"])


def known_formats() -> list[str]:
    """Names accepted by ``read(..., format=...)``: aeproc's and every ObsPy waveform format."""
    return sorted(set(FORMATS) | set(_obspy_formats()))


def _sniff(path: Path) -> str | None:
    """Format from content, for files whose extension says nothing."""
    from aeproc.io.hdf5 import is_hdf5
    from aeproc.io.mistras import is_dta
    from aeproc.io.tdms import is_tdms
    from aeproc.io.vallen import is_tradb

    if is_hdf5(path):
        return "HDF5"
    if is_tdms(path):
        return "TDMS"
    if is_tradb(path):
        return "VALLEN"
    if is_dta(path):
        return "MISTRAS"
    try:
        from obspy.io.mseed.core import _is_mseed

        if _is_mseed(str(path)):
            return "MSEED"
    except Exception:  # a sniffer must never raise
        pass
    return None


def read(path: str | os.PathLike[str], *, format: str | None = None, **kw: Any) -> Stream:
    """Read a recording into an ObsPy Stream (sensor samples in volts).

    Parameters
    ----------
    path : path-like
        The file. It is never modified.
    format : str, optional
        One of :func:`known_formats` (case-insensitive); default: from the extension,
        else from the content, else whatever :func:`obspy.read` detects.
    **kw
        Passed to the format's reader (e.g. ``sampling_rate_Hz=`` for CSV/.npy,
        ``channels=`` for Vallen, ``headonly=True``).

    Returns
    -------
    obspy.Stream
        Uncompressed HDF5 datasets and ``.npy`` arrays come back as read-only
        :class:`numpy.memmap` samples (nothing is read until used, so a long record
        costs no memory of its own); ``lazy=False`` reads them into memory. TDMS,
        MiniSEED (records of any lengths) and Vallen tradb records are decoded in blocks
        into read-only scratch maps, CSV rows are parsed in blocks into them, and MISTRAS
        ``.DTA`` waveforms are decoded message by message from a map of the file into one
        (``docs/formats.md``, "Long records").

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    aeproc.core.errors.FormatError
        Empty, truncated or unrecognised file (the message lists the known formats).
    aeproc.core.errors.AeprocError
        Unknown ``format=`` (the message lists the known ones), missing rate, NaN/inf.

    Examples
    --------
    >>> import aeproc
    >>> st = aeproc.read("recording.tradb")  # doctest: +SKIP
    >>> st = aeproc.read("piezo.csv", sampling_rate_Hz=5e6)  # doctest: +SKIP
    """
    p = existing_file(path)
    fmt = None
    if format is not None:
        fmt = str(format).upper()
        if fmt not in known_formats():
            raise AeprocError(f"Unknown format {format!r}, must be one of: "
                              f"{', '.join(known_formats())}")
    else:
        ext = p.suffix.lower()
        fmt = next((f for f, exts in FORMATS.items() if ext in exts), None) or _sniff(p)
    if fmt in FORMATS:
        return _reader(fmt)(p, **kw)
    if p.suffix.lower() in (".pridb", ".trfdb"):
        raise FormatError(f"{p}: a Vallen {p.suffix[1:]} holds features, not waveforms; read "
                          "it with aeproc.io.vallen.read_pridb_hits / read_trfdb, and the "
                          "waveforms from the .tradb")
    import obspy

    try:
        st = obspy.read(str(p), format=fmt, **kw)
    except TypeError as exc:
        if "Unknown format" in str(exc) or "unknown format" in str(exc).lower():
            raise FormatError(f"{p}: unknown format (extension {p.suffix!r} not recognised and "
                              "the content matches no reader); known formats: "
                              f"{', '.join(known_formats())} — pass format=...") from None
        raise
    except Exception as exc:
        raise FormatError(f"{p}: cannot read as {fmt or 'any ObsPy format'}, the file is "
                          f"truncated or damaged ({type(exc).__name__}: {exc})") from None
    return finalize(st, source=p)


def write(stream: Stream, path: str | os.PathLike[str], *, format: str | None = None,
          **kw: Any) -> Path:
    """Write ``stream`` atomically; the format from ``format=`` or the extension.

    HDF5 (exact, recommended), MiniSEED (guarded, see :mod:`aeproc.io.mseed`), CSV/NPY
    (samples only), or any format ObsPy writes.
    """
    from aeproc.core._util import atomic_path

    p = Path(path)
    fmt = (str(format).upper() if format is not None else
           next((f for f, exts in FORMATS.items() if p.suffix.lower() in exts), None))
    if fmt == "HDF5":
        from aeproc.io.hdf5 import write_stream
        return write_stream(stream, p, **kw)
    if fmt == "MSEED":
        from aeproc.io.mseed import write_mseed
        return write_mseed(stream, p, **kw)
    if fmt in ("CSV", "NPY"):
        from aeproc.io import arrays
        (arrays.write_csv if fmt == "CSV" else arrays.write_npy)(stream, p)
        return p
    if fmt is None:
        raise AeprocError(f"{p}: cannot tell the format from extension {p.suffix!r}; pass "
                          f"format=, one of: {', '.join(known_formats())}")
    with atomic_path(p) as tmp:
        stream.write(str(tmp), format=fmt, **kw)
    return p
