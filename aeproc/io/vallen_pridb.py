"""Vallen pridb / trfdb / acquisition setup: hardware hit features, markers, parametric data.

Vallen AMSY/spotWave systems store hit features in the ``.pridb`` (SQLite), in the units
of their fieldinfo table: amplitude, threshold and RMS in µV, rise time and duration in
µs, energy in eu (1 eu = 1e-14 V²·s), signal strength in nVs. Here they come out in SI,
in the aeproc catalog's column names, so that the catalog :mod:`aeproc.detection.detector` computes
from the waveforms can be compared with what the hardware measured.

Times stay exact: the ``Time`` column is an integer count of the file's TimeBase
(10⁷ per second, 100 ns), turned into ``onset_ns`` with integer arithmetic; the absolute
origin is the pridb's first DATETIME marker plus its "TimeZone: ±hh:mm" label (wall
clock to the second; relative times between hits stay exact).
"""

from __future__ import annotations

import datetime as _dt
import os
import re
import sqlite3
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

import numpy as np

from aeproc.core._util import get_logger, sha256_file
from aeproc.core.errors import FormatError
from aeproc.io._common import existing_file, head_bytes

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = [
    "TimeOrigin",
    "read_pridb_hits",
    "read_pridb_markers",
    "read_pridb_parametric",
    "read_setup",
    "read_trfdb",
    "recording_origin",
    "vallen_trace_id",
]

log = get_logger(__name__)

_SQLITE_SIGNATURE = b"SQLite format 3\x00"
EU_V2S = 1e-14  # 1 energy unit (eu) in V²·s
_TZ_RE = re.compile(r"TimeZone:\s*(?:UTC|GMT)?\s*([+-])(\d{1,2}):?(\d{2})")


def vallen_trace_id(channel: int) -> str:
    """The ObsPy trace id aeproc gives Vallen channel ``channel``: ``"...CH<n>"``."""
    return f"...CH{int(channel)}"


def is_sqlite(path: str | os.PathLike[str]) -> bool:
    """True if the file starts with the SQLite 3 signature."""
    return head_bytes(path, 16) == _SQLITE_SIGNATURE


def connect(path: str | os.PathLike[str], *, table: str, kind: str) -> sqlite3.Connection:
    """Open a Vallen SQLite file read-only, checking that it holds ``table``.

    Read-only (``mode=ro``) so that reading never changes the input file.
    """
    p = existing_file(path, what=f"Vallen {kind} file")
    if not is_sqlite(p):
        raise FormatError(f"{p}: not a Vallen {kind} (not an SQLite database)")
    _check_length(p, kind)
    con = sqlite3.connect(f"file:{quote(str(p.resolve()))}?mode=ro", uri=True)
    try:
        names = {r[0] for r in con.execute("SELECT name FROM sqlite_master")}
    except sqlite3.DatabaseError as exc:
        con.close()
        raise FormatError(f"{p}: the {kind} is truncated or damaged (SQLite: {exc})") from None
    if table not in names:
        con.close()
        raise FormatError(f"{p}: not a Vallen {kind} (no table {table!r}; has {sorted(names)})")
    return con


def _check_length(p: Path, kind: str) -> None:
    """Refuse an SQLite file shorter than its header says (a cut copy or a full disk).

    The 100-byte header holds the page size (offset 16) and, when valid (the change
    counter at 24 equals the version-valid-for number at 92), the number of pages (28):
    a file shorter than pages × page size has lost its end. SQLite reports such a file
    as "malformed" on the queries that reach the missing pages; this check says plainly
    that the file was cut, and how much is missing, before any query.
    """
    head = head_bytes(p, 100)
    size = p.stat().st_size
    if len(head) < 100:
        raise FormatError(f"{p}: the {kind} is truncated ({size} bytes, shorter than the "
                          "100-byte SQLite header)")
    page = int.from_bytes(head[16:18], "big")
    page = 65536 if page == 1 else page
    pages = int.from_bytes(head[28:32], "big")
    if head[24:28] == head[92:96] and pages and size < pages * page:
        raise FormatError(f"{p}: the {kind} is truncated: {size} bytes, but its SQLite header "
                          f"says {pages} pages of {page} bytes ({pages * page} bytes); the "
                          "file was cut (copy it again from the acquisition PC)")


def query(con: sqlite3.Connection, sql: str, args: tuple = (), *, path: Any) -> list[tuple]:
    """Run ``sql`` and fetch all rows; SQLite corruption becomes a FormatError naming ``path``."""
    try:
        return con.execute(sql, args).fetchall()
    except sqlite3.DatabaseError as exc:
        raise FormatError(f"{path}: the Vallen file is truncated or damaged "
                          f"(SQLite: {exc})") from None


def globalinfo(con: sqlite3.Connection, prefix: str, *, path: Any) -> dict[str, Any]:
    """The ``<prefix>_globalinfo`` key/value table as a dict."""
    return dict(query(con, f"SELECT Key, Value FROM {prefix}_globalinfo", path=path))


class TimeOrigin:
    """Absolute time of the recording's relative time zero.

    Attributes
    ----------
    ns : int
        ns since 1970 UTC of relative time 0 (0 when unknown).
    known : bool
        Whether a pridb DATETIME marker gave it.
    description : str
        Where it came from, for ``stats.vallen.time_origin``.
    """

    def __init__(self, ns: int = 0, known: bool = False, description: str = "") -> None:
        self.ns, self.known = int(ns), bool(known)
        self.description = description or (
            "unknown (no pridb DATETIME marker): times count from the recording start, "
            "shown as 1970-01-01T00:00:00Z")

    def __repr__(self) -> str:
        return f"TimeOrigin(ns={self.ns}, known={self.known})"


def recording_origin(pridb: str | os.PathLike[str]) -> TimeOrigin:
    """Read the absolute time of relative time 0 from a pridb's first DATETIME marker.

    The marker text is local wall-clock time to the second (``2019-09-20 10:54:52``); a
    label ``TimeZone: +02:00 …`` (written by Vallen Acquisition) gives the offset to UTC,
    else UTC is assumed and said in the description.
    """
    con = connect(pridb, table="ae_data", kind="pridb")
    with con:
        timebase = int(globalinfo(con, "ae", path=pridb).get("TimeBase", 10_000_000))
        rows = query(con, "SELECT d.SetType, d.Time, m.Data FROM ae_markers m "
                     "JOIN ae_data d ON d.SetID = m.SetID WHERE d.SetType IN (4, 5) "
                     "ORDER BY d.SetID", path=pridb)
    con.close()
    stamp = next(((t, txt) for kind, t, txt in rows if kind == 5 and txt), None)
    if stamp is None:
        return TimeOrigin()
    ticks, text = stamp
    try:
        wall = _dt.datetime.fromisoformat(str(text).strip())
    except ValueError:
        log.warning("%s: DATETIME marker %r not understood; times stay relative", pridb, text)
        return TimeOrigin()
    tz = next((m for kind, _, txt in rows if kind == 4 and (m := _TZ_RE.search(str(txt)))),
              None)
    if tz is not None:
        sign = 1 if tz.group(1) == "+" else -1
        offset = _dt.timedelta(hours=int(tz.group(2)), minutes=int(tz.group(3))) * sign
        zone = f"UTC{tz.group(1)}{int(tz.group(2)):02d}:{tz.group(3)}"
    else:
        offset, zone = _dt.timedelta(0), "UTC (no TimeZone label; assumed)"
    utc = wall.replace(tzinfo=_dt.timezone(offset)).astimezone(_dt.UTC)
    epoch_s = int((utc - _dt.datetime(1970, 1, 1, tzinfo=_dt.UTC)).total_seconds())
    marker_ns = int(ticks) * 1_000_000_000 // timebase
    return TimeOrigin(
        epoch_s * 1_000_000_000 - marker_ns, True,
        f"pridb DATETIME marker {text!r} ({zone}) at t = {int(ticks) / timebase} s, "
        f"{Path(pridb).name}; wall clock to 1 s, relative times exact")


def _time_origin_for(path: Path, pridb: Any) -> TimeOrigin:
    """Origin for a tradb/pridb ``path``: ``pridb`` = a path, None (unknown) or "auto"."""
    if pridb is None:
        return TimeOrigin()
    if pridb != "auto":
        return recording_origin(pridb)
    if path.suffix.lower() == ".pridb":
        return recording_origin(path)
    sibling = sibling_pridb(path)
    return recording_origin(sibling) if sibling is not None else TimeOrigin()


def sibling_pridb(tradb: Path) -> Path | None:
    """The pridb that belongs to a tradb/trfdb: the one whose FileID is its ReferenceID.

    Looks at the same-stem ``.pridb`` first, then the other ``.pridb`` files in its folder.
    Without a ReferenceID only the same-stem file is accepted.
    """
    prefix = {".tradb": "tr", ".trfdb": "trf"}.get(tradb.suffix.lower())
    ref = None
    if prefix is not None:
        try:
            con = connect(tradb, table=f"{prefix}_globalinfo", kind=tradb.suffix[1:])
            with con:
                ref = globalinfo(con, prefix, path=tradb).get("ReferenceID")
            con.close()
        except (FormatError, OSError):
            return None
    same = tradb.with_suffix(".pridb")
    candidates = [same, *sorted(p for p in tradb.parent.glob("*.pridb") if p != same)]
    for cand in candidates:
        if not cand.is_file():
            continue
        if ref is None:
            return same if cand == same else None
        try:
            con = connect(cand, table="ae_globalinfo", kind="pridb")
            with con:
                fid = globalinfo(con, "ae", path=cand).get("FileID")
            con.close()
        except (FormatError, OSError):
            continue
        if fid == ref:
            return cand
    return None


# ------------------------------------------------------------------------ hit features

_HIT_COLUMNS = {  # vallenae name -> (aeproc name, factor to SI)
    "amplitude": ("amplitude_V", 1.0),             # vallenae: V
    "threshold": ("threshold_V", 1.0),             # V
    "rise_time": ("rise_time_s", 1.0),             # s
    "duration": ("duration_s", 1.0),               # s
    "counts": ("counts", None),
    "energy": ("energy_V2s", EU_V2S),              # eu -> V²s
    "signal_strength": ("signal_strength_Vs", 1e-9),  # nVs -> V·s
    "rms": ("noise_rms_V", 1.0),                   # V, RMS of the noise before the hit
    "cascade_hits": ("cascade_hits", None),
    "cascade_counts": ("cascade_counts", None),
    "cascade_energy": ("cascade_energy_V2s", EU_V2S),
    "cascade_signal_strength": ("cascade_signal_strength_Vs", 1e-9),
}


def read_pridb_hits(
    path: str | os.PathLike[str], *, channels: list[int] | None = None
) -> pd.DataFrame:
    """Read the hardware hit features of a Vallen pridb into an aeproc-style catalog.

    Parameters
    ----------
    path : path-like
        The ``.pridb`` file.
    channels : list of int, optional
        Keep only these Vallen channel numbers.

    Returns
    -------
    pandas.DataFrame
        One row per hit, time-ordered, columns (SI, unit in the name): ``trace_id``
        (``"...CH<n>"`` as :func:`aeproc.io.vallen.read_tradb` names traces), ``channel``,
        ``role`` (``"hf"``), ``hit_id``, ``event_id`` (−1), ``set_id``, ``trai`` (link to
        the tradb record; <NA> without one), ``onset_ns`` (int64 ns since 1970, exact),
        ``onset_s`` (since the recording start), ``amplitude_V``, ``amplitude_dBAE``
        (re 1 µV at the sensor: Vallen values are referred to the sensor), ``threshold_V``,
        ``rise_time_s``, ``duration_s``, ``counts``, ``energy_V2s`` (1 eu = 1e-14 V²s),
        ``signal_strength_Vs`` (nVs·1e-9), ``noise_rms_V`` (RMS before the hit, not of it),
        the ``cascade_*`` sums, ``status``, ``param_id``. ``df.attrs`` holds the source
        file, its SHA-256, the time origin and the unit conventions.

    Examples
    --------
    >>> hits = read_pridb_hits("sample.pridb")  # doctest: +SKIP
    >>> hits[["channel", "amplitude_V", "energy_V2s"]]  # doctest: +SKIP
    """
    import pandas as pd
    import vallenae as vae

    p = existing_file(path, what="Vallen pridb file")
    con = connect(p, table="ae_data", kind="pridb")
    with con:
        info = globalinfo(con, "ae", path=p)
        raw = query(con, "SELECT SetID, Time FROM ae_data WHERE SetType = 2", path=p)
    con.close()
    timebase = int(info.get("TimeBase", 10_000_000))
    origin = _time_origin_for(p, "auto")
    try:
        with vae.io.PriDatabase(str(p)) as db:
            df = db.read_hits(show_progress=False)
    except Exception as exc:  # vallenae raises sqlite3/ValueError on damaged files
        raise FormatError(f"{p}: cannot read hits ({type(exc).__name__}: {exc})") from None
    ticks = pd.Series({int(s): int(t) for s, t in raw}, dtype="int64")
    df = df.sort_values("time", kind="stable")
    if channels is not None:
        df = df[df["channel"].isin(list(channels))]
    out = pd.DataFrame(index=pd.RangeIndex(len(df)))
    chan = df["channel"].to_numpy(dtype=np.int64)
    out["trace_id"] = [vallen_trace_id(c) for c in chan]
    out["channel"] = chan
    out["role"] = "hf"
    out["hit_id"] = np.arange(len(df), dtype=np.int64)
    out["event_id"] = np.full(len(df), -1, dtype=np.int64)
    out["set_id"] = df.index.to_numpy(dtype=np.int64)
    out["trai"] = pd.array(df["trai"].to_numpy(), dtype="Int64")
    t = ticks.reindex(df.index).to_numpy(dtype=np.int64)
    rel_ns = (t // timebase) * 1_000_000_000 + (t % timebase) * 1_000_000_000 // timebase
    out["onset_ns"] = origin.ns + rel_ns
    out["onset_s"] = t / timebase
    for src, (dst, factor) in _HIT_COLUMNS.items():
        if src not in df:
            continue
        col = df[src].to_numpy()
        if factor is None:
            out[dst] = pd.array(col, dtype="Int64")
        else:
            out[dst] = np.asarray(col, dtype=np.float64) * factor
        if dst == "amplitude_V":
            with np.errstate(divide="ignore"):
                out["amplitude_dBAE"] = 20.0 * np.log10(out["amplitude_V"] / 1e-6)
    out["status"] = df["status"].to_numpy(dtype=np.int64)
    out["param_id"] = df["param_id"].to_numpy(dtype=np.int64)
    out.attrs.update({
        "source": str(p),
        "source_sha256": sha256_file(p),
        "kind": "Vallen hardware hit features (pridb)",
        "time_origin": origin.description,
        "units": "SI; Vallen stores µV, µs, eu (1e-14 V²s), nVs: converted here",
        "amplitude_reference": "dB_AE re 1 µV at the sensor (Vallen removes the preamp gain)",
    })
    return out


def read_pridb_markers(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Markers of a pridb: labels, DATETIME stamps, section starts.

    Columns ``set_id``, ``onset_ns`` (int64 ns since 1970, origin as in
    :func:`read_pridb_hits`), ``onset_s``, ``kind`` (``"label"``, ``"datetime"``,
    ``"section"``), ``number``, ``text``.
    """
    import pandas as pd

    p = existing_file(path, what="Vallen pridb file")
    con = connect(p, table="ae_markers", kind="pridb")
    with con:
        timebase = int(globalinfo(con, "ae", path=p).get("TimeBase", 10_000_000))
        rows = query(con, "SELECT m.SetID, d.Time, d.SetType, m.Number, m.Data FROM ae_markers m"
                     " JOIN ae_data d ON d.SetID = m.SetID ORDER BY d.SetID", path=p)
    con.close()
    origin = recording_origin(p)
    kinds = {4: "label", 5: "datetime", 6: "section"}
    return pd.DataFrame({
        "set_id": np.array([r[0] for r in rows], dtype=np.int64),
        "onset_ns": np.array([origin.ns + int(r[1]) * 1_000_000_000 // timebase for r in rows],
                             dtype=np.int64),
        "onset_s": np.array([int(r[1]) / timebase for r in rows]),
        "kind": [kinds.get(int(r[2]), str(r[2])) for r in rows],
        "number": pd.array([r[3] for r in rows], dtype="Int64"),
        "text": [r[4] if r[4] is not None else "" for r in rows],
    })


def read_pridb_parametric(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Parametric records of a pridb (external inputs PA0…, counters), in SI.

    Columns ``onset_ns``, ``onset_s``, ``param_id``, ``status``, ``pctd``, ``pcta`` and one
    ``pa<k>_V`` column per parametric input (Vallen stores mV). A load cell or
    displacement transducer wired to a PA input shows up here.
    """
    import pandas as pd
    import vallenae as vae

    p = existing_file(path, what="Vallen pridb file")
    con = connect(p, table="ae_data", kind="pridb")
    with con:
        timebase = int(globalinfo(con, "ae", path=p).get("TimeBase", 10_000_000))
        raw = dict(query(con, "SELECT SetID, Time FROM ae_data WHERE SetType = 1", path=p))
    con.close()
    origin = recording_origin(p)
    with vae.io.PriDatabase(str(p)) as db:
        df = db.read_parametric(show_progress=False)
    t = np.array([raw[int(s)] for s in df.index], dtype=np.int64)
    out = pd.DataFrame({"onset_ns": origin.ns + t * 1_000_000_000 // timebase,
                        "onset_s": t / timebase})
    for col in df.columns:
        if col == "time":
            continue
        if re.fullmatch(r"pa\d+", col):
            out[f"{col}_V"] = df[col].to_numpy(dtype=np.float64) * 1e-3  # mV -> V
        else:
            out[col] = df[col].to_numpy()
    return out


_TRF_COLUMNS = {  # trfdb field -> (aeproc name, factor to SI)
    "FFT_CoG": ("centroid_frequency_Hz", 1e3),     # kHz
    "FFT_FoM": ("peak_frequency_Hz", 1e3),         # kHz
    "PA": ("amplitude_V", 1e-3),                   # mV
    "RT": ("rise_time_s", 1e-6),                   # µs
    "Dur": ("duration_s", 1e-6),                   # µs
    "CTP": ("counts_to_peak", None),
    "FI": ("initiation_frequency_Hz", 1e3),        # kHz
    "FR": ("reverberation_frequency_Hz", 1e3),     # kHz
}


def read_trfdb(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Features VisualAE computed from the transient records (``.trfdb``), in SI.

    One row per ``trai``; known fields renamed to catalog names (``centroid_frequency_Hz``
    from FFT_CoG, ``peak_frequency_Hz`` from FFT_FoM, ``counts_to_peak`` from CTP, …);
    other fields keep their trfdb name and unit.
    """
    import pandas as pd

    p = existing_file(path, what="Vallen trfdb file")
    con = connect(p, table="trf_data", kind="trfdb")
    with con:
        cur = con.execute("SELECT * FROM trf_data ORDER BY TRAI")
        names = [d[0] for d in cur.description]
        rows = cur.fetchall()
    con.close()
    raw = pd.DataFrame(rows, columns=names)
    out = pd.DataFrame({"trai": raw["TRAI"].to_numpy(dtype=np.int64)})
    for col in names:
        if col == "TRAI":
            continue
        dst, factor = _TRF_COLUMNS.get(col, (col, None))
        values = raw[col].to_numpy()
        out[dst] = values if factor is None else values.astype(np.float64) * factor
    out.attrs.update({"source": str(p), "source_sha256": sha256_file(p)})
    return out


def _number(text: str) -> Any:
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return {"True": True, "False": False}.get(text, text)


def read_setup(path: str | os.PathLike[str]) -> dict[int, dict[str, Any]]:
    """The acquisition settings stored in a pridb, per AE channel.

    Returns
    -------
    dict
        ``{channel: settings}`` with SI keys ``threshold_dBAE`` (Thr), ``ddt_s`` (the hit
        definition time DDT, µs in the file), ``pretrigger_samples``, ``calc_gain_dB``
        (CalcGain, the gain Vallen removes to refer values to the sensor),
        ``preamp_gain_dB`` (PreampGain where stored), ``sensor`` (VSPA-Type where
        stored), ``tr_sampling_rate_Hz`` (1 / TR Clock), ``enabled``, and ``xml``: every
        attribute of the channel's XML elements (``"AE.DDT"``, ``"Input.Mode"``, …) as
        stored, for anything not converted here.
    """
    import xml.etree.ElementTree as ET

    p = existing_file(path, what="Vallen pridb file")
    con = connect(p, table="acq_setup", kind="pridb")
    con.text_factory = bytes
    with con:
        rows = query(con, "SELECT ID, Data FROM acq_setup ORDER BY ID DESC", path=p)
    con.close()
    if not rows:
        return {}
    blob = rows[0][1]
    try:
        text = zlib.decompress(blob)
    except zlib.error:
        text = blob
    root = ET.fromstring(text.decode("utf-8-sig", errors="replace").lstrip("\ufeff"))
    setup = root.find("AcquisitionSetup")
    clock = None
    tr_global = setup.find("TR") if setup is not None else None
    if tr_global is not None and tr_global.get("Clock"):
        clock = float(tr_global.get("Clock"))
    out: dict[int, dict[str, Any]] = {}
    for ch in root.iter("AEChannel"):
        xml = {f"AEChannel.{k}": _number(v) for k, v in ch.attrib.items()}
        for sub in ch:
            xml.update({f"{sub.tag}.{k}": _number(v) for k, v in sub.attrib.items()})
        settings: dict[str, Any] = {
            "enabled": bool(xml.get("AE.Enabled", True)),
            "threshold_dBAE": xml.get("AE.Thr"),
            "ddt_s": xml["AE.DDT"] * 1e-6 if "AE.DDT" in xml else None,
            "pretrigger_samples": xml.get("TR.PreTrigger"),
            "calc_gain_dB": xml.get("AE.CalcGain"),
            "preamp_gain_dB": xml.get("Input.PreampGain"),
            "sensor": xml.get("Input.VSPA-Type"),
            "tr_sampling_rate_Hz": 1.0 / clock if clock else None,
            "xml": xml,
        }
        out[int(ch.get("Channel"))] = settings
    return out
