"""MiniSEED at MHz rates: what survives, a guarded writer, and a reader that rejoins records.

Finding (measured with ObsPy 1.5 / libmseed, ``docs/formats.md`` has the table): MiniSEED 2
stores each record's start time to **1 µs** (BTIME's 100 µs plus blockette 1001's µs
offset) and the rate as a float32 (blockette 100) / factor-multiplier pair. Consequences:

- A start time that is not a whole µs comes back rounded (e.g. 200 ns lost at 5 MHz).
- When the sample period is not a whole µs (every rate above 1 MHz, and e.g. 3 MHz below
  it), record start times inside a continuous trace get rounded, the reader sees µs
  jitter and splits one trace into hundreds of pieces (5 MHz, 200 000 samples, 512-byte
  Steim-2 records: ~290 traces; ``merge()`` then gives masked gaps). Fixed-size encodings
  (FLOAT32) survive at 2 and 4 MHz only because 112·period happens to be whole µs.
- A rate that float32 cannot hold (333 333.33 Hz → 333 333.34375 Hz) drifts: 3e-8
  relative, a sample every ~3·10⁷ samples. 3.90625 MHz comes back as two different
  floats in different records, which ``Stream.merge`` refuses.

So MiniSEED is sample-exact only if the rate is float32-exact, the period is a whole
number of µs, and the start is a whole µs: at 0.5–5 MHz that is 500 kHz and 1 MHz only.
:func:`write_mseed` checks this and raises (or warns) otherwise, recommending the HDF5
layout (:func:`aeproc.io.hdf5.write_stream`), which is exact at any rate.
:func:`read_mseed` rejoins the pieces a MHz MiniSEED file falls into: consecutive pieces
of one id whose start is within the format's resolution (1 µs) of where the previous
piece ends are concatenated, the first piece's start kept (so sample *indices* and
relative times are exact again; the absolute start is known to the µs the file holds).
"""

from __future__ import annotations

import contextlib
import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from aeproc.core._util import atomic_path, get_logger
from aeproc.core.errors import AeprocError, FormatError
from aeproc.core.timing import onset_ns_from, period_ns
from aeproc.io._common import add_processing, existing_file, finalize, snap_rate

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Stream, Trace

__all__ = ["MSEED_TIME_RESOLUTION_NS", "mseed_timing_problems", "read_mseed", "write_mseed"]

log = get_logger(__name__)

MSEED_TIME_RESOLUTION_NS = 1_000  # record start times: 100 µs BTIME + blockette-1001 µs


def mseed_timing_problems(trace: Trace) -> list[str]:
    """Why a MiniSEED round trip of ``trace`` would not be sample-exact (empty if it would).

    Checks the three conditions of the module docstring: float32-exact rate, whole-µs
    sample period, whole-µs start time.
    """
    fs = float(trace.stats.sampling_rate)
    problems = []
    if float(np.float32(fs)) != fs:
        problems.append(f"rate {fs!r} Hz is stored as float32 {float(np.float32(fs))!r} Hz")
    per = period_ns(fs)
    if per % MSEED_TIME_RESOLUTION_NS != 0:
        problems.append(f"sample period {float(per):g} ns is not a whole µs, so record start "
                        "times inside the trace get rounded and the trace splits on reading")
    start = int(trace.stats.starttime.ns)
    if start % MSEED_TIME_RESOLUTION_NS:
        problems.append(f"start time has {start % MSEED_TIME_RESOLUTION_NS} ns below the µs, "
                        "which MiniSEED drops")
    return problems


def write_mseed(
    stream: Stream,
    path: str | os.PathLike[str],
    *,
    on_inexact: Literal["raise", "warn", "ignore"] = "raise",
    encoding: str | None = None,
    reclen: int = 4096,
    **kwargs: Any,
) -> Path:
    """Write MiniSEED atomically, refusing (by default) what would lose sample-exact timing.

    Parameters
    ----------
    stream : obspy.Stream
    path : path-like
    on_inexact : {"raise", "warn", "ignore"}
        What to do when :func:`mseed_timing_problems` finds a problem for some trace
        (default: raise :class:`aeproc.core.errors.AeprocError`, naming the trace and the
        problem, and recommending HDF5).
    encoding, reclen, **kwargs
        Passed to ObsPy's MiniSEED writer (default encoding: ObsPy's choice for the dtype).

    Returns
    -------
    pathlib.Path
    """
    if on_inexact not in ("raise", "warn", "ignore"):
        raise AeprocError(f"Unknown on_inexact {on_inexact!r}, must be one of: raise, warn, "
                          "ignore")
    report = [f"trace {tr.id!r}: " + "; ".join(pr)
              for tr in stream if (pr := mseed_timing_problems(tr))]
    if report and on_inexact != "ignore":
        msg = (f"{path}: MiniSEED would not keep sample-exact timing — " + " | ".join(report)
               + ". Write HDF5 instead (aeproc.io.hdf5.write_stream), which is exact at any "
               "rate, or pass on_inexact='warn'")
        if on_inexact == "raise":
            raise AeprocError(msg)
        warnings.warn(msg, stacklevel=2)
    final = Path(path)
    with atomic_path(final) as tmp:
        opts = dict(kwargs, reclen=reclen)
        if encoding is not None:
            opts["encoding"] = encoding
        out = stream.copy()
        for tr in out:  # stats.aeproc is not a MiniSEED field; it does not survive
            tr.stats.pop("aeproc", None)
        out.write(str(tmp), format="MSEED", **opts)
    return final


def _rejoin(stream: Stream) -> Stream:
    """Concatenate consecutive pieces whose start is within 1 µs of the expected one."""
    from obspy import Stream

    out = []
    groups: dict[str, list] = {}
    for tr in stream:
        tr.stats.sampling_rate = snap_rate(tr.stats.sampling_rate)
        groups.setdefault(tr.id, []).append(tr)
    for pieces in groups.values():
        pieces.sort(key=lambda t: t.stats.starttime.ns)
        run, n = [pieces[0]], len(pieces[0].data)
        for tr in pieces[1:]:
            head = run[0]
            fs = head.stats.sampling_rate
            expected = onset_ns_from(head.stats.starttime.ns, n, fs=fs)
            if (tr.stats.sampling_rate == fs and tr.data.dtype == head.data.dtype
                    and abs(tr.stats.starttime.ns - expected) <= MSEED_TIME_RESOLUTION_NS):
                run.append(tr)
                n += len(tr.data)
            else:
                out.append(_concat(run))
                run, n = [tr], len(tr.data)
        out.append(_concat(run))
    return Stream(out)


def _concat(run: list) -> Any:
    if len(run) == 1:
        return run[0]
    head = run[0].copy()
    head.data = np.concatenate([t.data for t in run])
    add_processing(head, f"rejoined {len(run)} MiniSEED pieces split by µs-rounded starts")
    log.info("%s: rejoined %d MiniSEED pieces", head.id, len(run))
    return head


#: Warnings of ObsPy's MiniSEED reader that mean the file ends inside a record (cut);
#: compared lower-case (libmseed says "Corrupt data?" when under 128 bytes remain).
_CUT_MARKS = ("unexpected end of file", "truncated", "corrupt", "not enough to constitute")


def read_mseed(path: str | os.PathLike[str], *, rejoin: bool = True,
               allow_truncated: bool = False, lazy: bool = True, **kwargs: Any) -> Stream:
    """Read MiniSEED with ObsPy and rejoin the pieces MHz rates fall into (module docstring).

    Parameters
    ----------
    path : path-like
    rejoin : bool
        Concatenate pieces split only by the format's 1 µs time resolution (default).
    allow_truncated : bool
        A file that ends inside a record (cut by a full disk, a crash or a copy) is an
        error naming the file; ``True`` reads the intact records before the cut, with a
        warning. A file cut exactly at a record boundary cannot be told from a shorter
        recording: MiniSEED stores no total length.
    lazy : bool
        Decode the records in chunks into read-only scratch maps (default; memory does not
        grow with the file, :mod:`aeproc.io._mseed_blocks`; records of any lengths), with
        the samples and headers of the eager read. ``False``, any ``**kwargs``, or a file
        whose layout needs it (a record without a blockette 1000 or that is not a data
        record, pieces of one id out of time order) read the whole file at once.
    **kwargs
        Passed to :func:`obspy.read`.

    Returns
    -------
    obspy.Stream
        Sensor samples as stored (unit ``"V"`` assumed unless an experiment says otherwise).
    """
    from obspy import Stream

    from aeproc.io import _mseed_blocks

    p = existing_file(path, what="MiniSEED file")
    st = None
    if lazy and not kwargs:
        try:
            traces, messages, pieces = _mseed_blocks.read_in_chunks(
                p, rejoin=rejoin, resolution_ns=MSEED_TIME_RESOLUTION_NS)
            st = Stream(traces)
        except _mseed_blocks.NotStreamableError as exc:
            log.info("%s: read whole (%s)", p, exc)
        except Exception as exc:  # ObsPy raises various errors on damaged records
            raise FormatError(f"{p}: cannot read MiniSEED, it is truncated or damaged "
                              f"({type(exc).__name__}: {exc})") from None
    if st is None:
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                st = obspy_read_mseed(p, **kwargs)
        except Exception as exc:  # ObsPy raises various errors on damaged records
            raise FormatError(f"{p}: cannot read MiniSEED, it is truncated or damaged "
                              f"({type(exc).__name__}: {exc})") from None
        messages, pieces = list(caught), None
        if not any(any(m in str(w.message).lower() for m in _CUT_MARKS) for w in caught):
            with contextlib.suppress(Exception):  # a file the header reader cannot parse
                extra = _mseed_blocks.cut_inside_record(p)
                if extra is not None:
                    messages.append(extra)
    _check_cut(p, messages, allow_truncated)
    if not len(st):
        raise FormatError(f"{p}: no MiniSEED records")
    if rejoin and pieces is None:
        st = _rejoin(st)
    elif pieces is not None:
        from aeproc.io._mseed_blocks import note_rejoined

        note_rejoined(list(st), pieces, log)
    return finalize(st, source=p)


def obspy_read_mseed(p: Path, **kwargs: Any) -> Stream:
    """The whole file through :func:`obspy.read` (the eager read)."""
    import obspy

    return obspy.read(str(p), format="MSEED", **kwargs)


def _check_cut(p: Path, caught: list, allow_truncated: bool) -> None:
    """Raise (or warn) on a record cut by the end of the file; re-issue other warnings."""
    text = [str(getattr(w, "message", w)) for w in caught]
    cut = [t for t in text if any(m in t.lower() for m in _CUT_MARKS)]
    for w, t in zip(caught, text, strict=True):
        if t in cut:
            continue
        if isinstance(w, str):
            warnings.warn(w, stacklevel=3)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if cut and not allow_truncated:
        raise FormatError(f"{p}: the MiniSEED file is cut inside a record ({cut[0]}); "
                          "pass allow_truncated=True (--allow-truncated) to use the intact "
                          "part before the cut")
    if cut:
        warnings.warn(f"{p}: cut inside a record; using the intact records before it",
                      stacklevel=3)
