"""Vallen transient data (``.tradb``) into ObsPy Streams; registered as the plugin ``VALLEN``.

What maps where
---------------
- Each transient record (TRAI) becomes a Trace; records of one channel that follow each
  other without a gap (continuous mode: consecutive blocks) are joined into one Trace.
- Samples: int16 ADC counts × TR_mV/1000 → volts **referred to the sensor** (Vallen has
  already removed the preamplifier gain CalcGain), float32 by default (as vallenae; the
  float32 rounding, 2⁻²⁴ relative, is ~500× finer than one ADC step). ``dtype="float64"``
  gives float64; ``dtype="int16"`` gives raw counts with ``stats.calib`` = V per count.
- Start time: a record's ``Time`` is its *trigger* time; its first sample lies
  ``pretrigger / fs`` earlier. The start is computed in integer ns from the integer
  ``Time`` (TimeBase ticks, 100 ns) — never through float seconds.
- Absolute time: from the pridb that belongs to the tradb (the one whose FileID equals
  the tradb's ReferenceID; found beside it), else relative (start of recording shown as
  1970-01-01). Said in ``stats.vallen.time_origin``.
- ``stats.vallen``: ``channel``, ``trai`` (first record), ``trai_last``, ``n_records``,
  ``trigger_ns`` (trigger time of the first record), ``pretrigger_samples``,
  ``threshold_V``, ``param_id``, ``status``, ``data_format`` (``"raw"``/``"flac"``),
  ``volts_per_count``, ``time_origin``, ``file_id``, ``reference_id``.
- ``stats.aeproc``: role ``"hf"``, ``gain_dB`` 0 (values already at the sensor),
  ``calibration`` = {``preamp_gain_dB``: the removed gain, when the pridb setup says},
  ``sensor`` from the setup (VSPA-Type), ``unit`` ``"V"`` (``"counts"`` for int16).

Memory: the records of a Trace are decoded one at a time into a read-only scratch map
(:mod:`aeproc.io._scratch`; in memory below 64 MiB), so a continuous recording of any
length is never in memory whole.

Hardware hit features, markers, parametric inputs, VisualAE features and the acquisition
setup are read by :mod:`aeproc.io.vallen_pridb` (re-exported here).
"""

from __future__ import annotations

import os
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError, FormatError
from aeproc.core.timing import samples_to_ns
from aeproc.io._common import aeproc_meta, existing_file, finalize
from aeproc.io.vallen_pridb import (
    TimeOrigin,
    _time_origin_for,
    connect,
    globalinfo,
    is_sqlite,
    query,
    read_pridb_hits,
    read_pridb_markers,
    read_pridb_parametric,
    read_setup,
    read_trfdb,
    recording_origin,
    sibling_pridb,
    vallen_trace_id,
)

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Stream

__all__ = [
    "is_tradb",
    "read_pridb_hits",
    "read_pridb_markers",
    "read_pridb_parametric",
    "read_pridb_parametric_stream",
    "read_setup",
    "read_tradb",
    "read_trfdb",
    "recording_origin",
    "vallen_trace_id",
]

log = get_logger(__name__)

_DATA_FORMATS = {0: "raw", 2: "flac"}
_META_SQL = (
    "SELECT d.SetID, d.TRAI, d.Time, d.Chan, d.Status, d.ParamID, d.Pretrigger, d.Thr, "
    "d.SampleRate, d.Samples, d.DataFormat, p.TR_mV, p.\"ADC_µV\" "
    "FROM tr_data d LEFT JOIN tr_params p ON p.ID = d.ParamID"
)


def is_tradb(filename: str | os.PathLike[str]) -> bool:
    """True if the file is an SQLite database with a ``tr_data`` table (ObsPy ``isFormat``)."""
    try:
        if not is_sqlite(filename):
            return False
        con = connect(filename, table="tr_data", kind="tradb")
        con.close()
        return True
    except (FormatError, OSError):
        return False


class _Record:
    __slots__ = (
        "adc_uV",
        "chan",
        "fmt",
        "n",
        "param",
        "pretrig",
        "rate",
        "set_id",
        "start",
        "status",
        "thr",
        "ticks",
        "tr_mV",
        "trai",
    )

    def __init__(self, row: tuple, timebase: int, path: Path) -> None:
        (self.set_id, self.trai, self.ticks, self.chan, self.status, self.param, self.pretrig,
         self.thr, self.rate, self.n, self.fmt, self.tr_mV, self.adc_uV) = row
        if not self.rate or self.rate <= 0:
            raise FormatError(f"{path}: TRAI {self.trai}: SampleRate must be > 0, "
                              f"got {self.rate!r}")
        if self.tr_mV is None:
            raise FormatError(f"{path}: TRAI {self.trai}: no TR_mV for ParamID {self.param} "
                              "(tr_params incomplete), cannot convert counts to volts")
        self.pretrig = int(self.pretrig or 0)
        # exact first-sample time in seconds: trigger time - pretrigger / fs
        self.start = Fraction(int(self.ticks), timebase) - Fraction(self.pretrig, int(self.rate))

    def end(self) -> Fraction:
        return self.start + Fraction(int(self.n), int(self.rate))


def _runs(records: list[_Record], merge: bool) -> list[list[_Record]]:
    """Group records into runs of gap-free, same-rate records per channel."""
    by_chan: dict[int, list[_Record]] = {}
    for r in records:
        by_chan.setdefault(int(r.chan), []).append(r)
    runs: list[list[_Record]] = []
    for recs in by_chan.values():
        recs.sort(key=lambda r: (r.start, r.trai))
        for r in recs:
            prev = runs[-1][-1] if runs and runs[-1][0].chan == r.chan else None
            # contiguous: same rate and the next first sample within half a sample of where
            # the previous record ends (Time is quantised to the TimeBase, 100 ns)
            if (merge and prev is not None and prev.rate == r.rate
                    and abs(r.start - prev.end()) * int(r.rate) < Fraction(1, 2)):
                runs[-1].append(r)
            else:
                runs.append([r])
    runs.sort(key=lambda run: run[0].trai)
    return runs


def _record_samples(con: Any, run: list[_Record], path: Path, dtype: str) -> Any:
    """The samples of each record of ``run`` in turn, decoded one blob at a time."""
    from vallenae.io.compression import decode_data_blob

    for r in run:
        blob = query(con, "SELECT Data FROM tr_data WHERE SetID = ?", (r.set_id,),
                     path=path)[0][0]
        try:
            counts = decode_data_blob(blob, int(r.fmt), float(r.tr_mV), raw=True)
        except Exception as exc:
            raise FormatError(f"{path}: TRAI {r.trai}: cannot decode samples "
                              f"({type(exc).__name__}: {exc})") from None
        if len(counts) != int(r.n):
            raise FormatError(f"{path}: TRAI {r.trai}: {len(counts)} samples decoded, "
                              f"header says {r.n}; the file is damaged")
        if dtype == "int16":
            yield np.asarray(counts, dtype=np.int16)
        else:  # the same product vallenae forms, in the requested precision
            yield np.multiply(counts, 1e-3 * float(r.tr_mV), dtype=dtype)


def read_tradb(
    filename: str | os.PathLike[str],
    headonly: bool = False,
    *,
    channels: int | list[int] | None = None,
    trai: int | list[int] | None = None,
    merge: bool = True,
    pridb: str | os.PathLike[str] | Literal["auto"] | None = "auto",
    dtype: Literal["float32", "float64", "int16"] = "float32",
    lazy: bool = True,
    **kwargs: Any,
) -> Stream:
    """Read a Vallen ``.tradb`` into a Stream (ObsPy ``readFormat`` for ``VALLEN``).

    Parameters
    ----------
    filename : path-like
        The tradb (raw or FLAC-compressed records).
    headonly : bool
        Stats only, no samples decoded.
    channels : int or list of int, optional
        Vallen channel numbers to read (default all).
    trai : int or list of int, optional
        Transient recorder indices to read (e.g. the ``trai`` of pridb hits).
    merge : bool
        Join gap-free consecutive records of a channel (continuous mode) into one Trace
        (default). ``False`` gives one Trace per record.
    pridb : path, "auto" or None
        Where the absolute time comes from (module docstring); None keeps times relative.
    dtype : {"float32", "float64", "int16"}
        Sample type: volts in float32 (default) or float64, or raw ADC counts.
    lazy : bool
        Long Traces (64 MiB of samples or more) come back as read-only scratch maps
        (default, module docstring "Memory"); ``False`` assembles every Trace in memory.
    **kwargs
        Ignored (ObsPy passes its own options through).

    Returns
    -------
    obspy.Stream
        Traces in order of their first TRAI.

    Examples
    --------
    >>> st = read_tradb("sample.tradb")  # doctest: +SKIP
    >>> st[0].stats.sampling_rate, st[0].stats.vallen.pretrigger_samples  # doctest: +SKIP
    (5000000.0, 500)
    """
    from obspy import Stream, Trace, UTCDateTime
    from obspy.core.util import AttribDict

    from aeproc.io._scratch import assemble

    if dtype not in ("float32", "float64", "int16"):
        raise AeprocError(f"Unknown dtype {dtype!r}, must be one of: float32, float64, int16")
    path = existing_file(filename, what="Vallen tradb file")
    origin: TimeOrigin = _time_origin_for(path, pridb)
    con = connect(path, table="tr_data", kind="tradb")
    try:
        info = globalinfo(con, "tr", path=path)
        timebase = int(info.get("TimeBase", 10_000_000))
        sql, args = _META_SQL, []
        conds = []
        for col, sel in (("d.Chan", channels), ("d.TRAI", trai)):
            if sel is not None:
                sel = [int(s) for s in np.atleast_1d(sel)]
                conds.append(f"{col} IN ({','.join('?' * len(sel))})")
                args += sel
        if conds:
            sql += " WHERE " + " AND ".join(conds)
        records = [_Record(row, timebase, path) for row in query(con, sql + " ORDER BY d.TRAI",
                                                                  tuple(args), path=path)]
        setup = {}
        sib = sibling_pridb(path) if pridb == "auto" else (None if pridb is None else Path(pridb))
        if sib is not None:
            try:
                setup = read_setup(sib)
            except Exception as exc:  # a damaged setup blob must not stop the waveforms
                log.warning("%s: acquisition setup unreadable (%s)", sib, exc)
        traces = []
        for run in _runs(records, merge):
            first, rate = run[0], int(run[0].rate)
            n_total = sum(int(r.n) for r in run)
            start_ns = (origin.ns + int(first.ticks) * 1_000_000_000 // timebase
                        - samples_to_ns(first.pretrig, rate))
            step_V = float(first.tr_mV) * 1e-3
            ch_setup = setup.get(int(first.chan), {})
            gain = ch_setup.get("preamp_gain_dB") or ch_setup.get("calc_gain_dB")
            hdr: dict[str, Any] = {
                "network": "", "station": "", "location": "", "channel": f"CH{int(first.chan)}",
                "sampling_rate": float(rate), "starttime": UTCDateTime(ns=int(start_ns)),
                "calib": step_V if dtype == "int16" else 1.0,
                "vallen": AttribDict({
                    "channel": int(first.chan), "trai": int(first.trai),
                    "trai_last": int(run[-1].trai), "n_records": len(run),
                    "trigger_ns": int(origin.ns + int(first.ticks) * 1_000_000_000 // timebase),
                    "pretrigger_samples": first.pretrig,
                    "threshold_V": (float(first.thr) * float(first.adc_uV) * 1e-6
                                    if first.thr is not None and first.adc_uV is not None
                                    else None),
                    "param_id": int(first.param), "status": int(first.status or 0),
                    "data_format": _DATA_FORMATS.get(int(first.fmt), str(first.fmt)),
                    "volts_per_count": step_V,
                    "time_origin": origin.description,
                    "file_id": info.get("FileID"), "reference_id": info.get("ReferenceID"),
                }),
                "aeproc": aeproc_meta(
                    role="hf", sensor=ch_setup.get("sensor"), gain_dB=0.0,
                    calibration={} if gain is None else {"preamp_gain_dB": float(gain),
                                                         "gain_removed_by": "Vallen"},
                    unit="counts" if dtype == "int16" else "V", source=str(path)),
            }
            if headonly:
                hdr["npts"] = n_total
                traces.append(Trace(header=hdr))
                continue
            data = assemble(_record_samples(con, run, path, dtype), n=n_total, dtype=dtype,
                            source=path, min_bytes=None if lazy else 1 << 62)
            traces.append(Trace(data=data, header=hdr))
    finally:
        con.close()
    if not traces:
        sel = ("" if channels is None and trai is None
               else f" for channels={channels!r}, trai={trai!r}")
        raise FormatError(f"{path}: no transient records{sel}")
    st = Stream(traces)
    return st if headonly else finalize(st, source=path)


def read_pridb_parametric_stream(filename: str | os.PathLike[str], **kwargs: Any) -> Stream:
    """Parametric inputs PA0… of a pridb as Traces in volts (format ``VALLEN_PARAMETRIC``).

    Each input ``PA<k>`` becomes ``..PAR.PA<k>``: the pridb's ADC value × the ``PA<k>_mV``
    step of its ``ae_params`` row (what :func:`read_pridb_parametric` gives), in V, at the
    rate of the parametric records (their common time step, exact in the pridb's TimeBase).
    Records that do not follow each other exactly one step apart start a new Trace. Usable
    as the ``force`` role of an experiment (``format = "VALLEN_PARAMETRIC"``, ``trace =
    "*PA0"``, ``calibration_N_per_V``). ``stats.aeproc.calibration`` holds
    ``pa_mV_per_count`` (the step, or a list when it changes within the Trace) and
    ``pridb_param_ids``.

    Parameters
    ----------
    filename : path-like
        The ``.pridb`` file. It is never modified.
    **kwargs
        Ignored (passed by :func:`aeproc.io.read`).

    Returns
    -------
    obspy.Stream
        One Trace per input and regular run of records.
    """
    import itertools

    from obspy import Stream, Trace, UTCDateTime

    path = existing_file(filename, what="Vallen pridb file")
    if not is_sqlite(path):
        raise FormatError(f"{path}: not a Vallen pridb (no SQLite 3 signature)")
    df = read_pridb_parametric(path)
    inputs = [c[:-2] for c in df.columns if c.startswith("pa") and c.endswith("_V")]
    if len(df) < 2 or not inputs:
        raise FormatError(f"{path}: no parametric input (PA0…) with at least two records; "
                          "nothing parametric to read")
    ns = df["onset_ns"].to_numpy(np.int64)
    gaps, n = np.unique(np.diff(ns), return_counts=True)
    step = int(gaps[n.argmax()])  # the records' interval: the most common time step
    if step <= 0:
        raise FormatError(f"{path}: parametric records are not in time order")
    steps = _pa_steps(path, inputs)
    cut = np.flatnonzero(np.diff(ns) != step) + 1
    edges = [0, *cut.tolist(), len(ns)]
    pid = df["param_id"].to_numpy()
    traces = []
    for name in inputs:
        vals = df[f"{name}_V"].to_numpy(np.float64)
        for a, b in itertools.pairwise(edges):
            ids = sorted({int(i) for i in pid[a:b]})
            mv = sorted({steps.get((i, name)) for i in ids}, key=str)
            cal = {"pa_mV_per_count": mv[0] if len(mv) == 1 else mv, "pridb_param_ids": ids}
            hdr = {"network": "", "station": "", "location": "PAR",
                   "channel": name.upper(), "sampling_rate": 1e9 / step,
                   "starttime": UTCDateTime(ns=int(ns[a])),
                   "aeproc": aeproc_meta(unit="V", calibration=cal, source=str(path))}
            traces.append(Trace(data=vals[a:b].copy(), header=hdr))
    return finalize(Stream(traces), source=path)


def _pa_steps(path: Path, inputs: list[str]) -> dict[tuple[int, str], float]:
    """{(ParamID, "pa<k>"): mV per ADC count} from the pridb's ``ae_params`` table."""
    con = connect(path, table="ae_params", kind="pridb")
    try:
        cols = [r[1] for r in query(con, "PRAGMA table_info(ae_params)", path=path)]
        want = [c for c in cols if c.lower().removesuffix("_mv") in inputs
                and c.lower().endswith("_mv")]
        if not want:
            return {}
        sel = ", ".join(f'"{c}"' for c in want)
        rows = query(con, f"SELECT ID, {sel} FROM ae_params", path=path)
    finally:
        con.close()
    return {(int(r[0]), c.lower().removesuffix("_mv")): float(r[k + 1])
            for r in rows for k, c in enumerate(want) if r[k + 1] is not None}
