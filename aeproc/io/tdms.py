"""NI TDMS files (LabVIEW, NI DAQ) via npTDMS; registered as the ObsPy plugin ``TDMS``.

Each TDMS channel holding samples becomes one Trace:

==========================  ==================================================================
TDMS                        Trace
==========================  ==================================================================
group name                  ``stats.station``
channel name                ``stats.channel``
``wf_increment`` (s)        ``stats.sampling_rate = 1 / wf_increment`` (snapped to a whole Hz
                            within 1e-12, see :func:`aeproc.io._common.snap_rate`)
``wf_start_time``           ``stats.starttime``, read as a raw TDMS timestamp (2⁻⁶⁴ s) and
                            rounded to the ns, so the start is exact at MHz rates
``wf_start_offset`` (s)     added to the start (rounded to the ns)
``NI_Scale[...]`` scaling   applied by npTDMS: the samples come out in physical units
``unit_string``             ``stats.aeproc.unit``; µV/mV are converted to V
all properties              ``stats.tdms`` (AttribDict; timestamps as UTCDateTime)
==========================  ==================================================================

Samples are float64 when a scaling applies (npTDMS's result) and otherwise keep the stored
dtype (float32 stays float32; raw integers without scaling stay integers, unit ``"counts"``
unless ``unit_string`` says otherwise).

Memory: the file is opened for streaming (``TdmsFile.open``: metadata only) and each
channel is read in blocks, never whole. A channel stored as one contiguous run of
little-endian samples without scaling or unit conversion (one segment of one chunk, not
interleaved) becomes a read-only :class:`numpy.memmap` of the file itself (zero copy).
Otherwise the channel is copied block by block into a read-only scratch map
(:mod:`aeproc.io._scratch`): from maps of its runs in the file where the segments are
contiguous (blocks of :data:`_BLOCK` samples, scaled per block), else chunk by chunk
through npTDMS (memory then bounded by the largest chunk: DAQmx raw data and
interleaved segments). ``lazy=False`` reads the whole file into memory (the previous
reader, which the tests compare with bit for bit).
"""

from __future__ import annotations

import logging
import os
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError, FormatError
from aeproc.io._common import aeproc_meta, existing_file, finalize, head_bytes, snap_rate

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Stream

__all__ = ["is_tdms", "read_tdms"]

log = get_logger(__name__)

_TDMS_EPOCH_TO_UNIX_S = 2_082_844_800  # seconds from 1904-01-01 to 1970-01-01 (UTC)
_LEAD_IN_BYTES = 28
_VOLT_PREFIX = {"V": 1.0, "mV": 1e-3, "µV": 1e-6, "uV": 1e-6, "μV": 1e-6}
_BLOCK = 1 << 22  # samples per block when copying a channel to its scratch map


class _NptdmsWarnings(logging.Handler):
    """Collect the warnings npTDMS logs (its only signal of a truncated file)."""

    def __init__(self) -> None:
        super().__init__(level=logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())

    def __enter__(self) -> list[str]:
        logging.getLogger("nptdms").addHandler(self)
        return self.messages

    def __exit__(self, *exc: object) -> None:
        logging.getLogger("nptdms").removeHandler(self)


def _cut_report(path: Any) -> str | None:
    """Where the file ends inside a segment, by the segments' own lead-ins; None if whole.

    Each segment starts with a 28-byte lead-in: ``TDSm``, the ToC mask, the version, and
    the length of the rest of the segment (``next_segment_offset``, all ones when the
    writer died before it could write it). A file is whole when these lengths lead
    exactly to its end.
    """
    size = os.path.getsize(path)
    pos = 0
    with open(path, "rb") as fh:
        while pos < size:
            fh.seek(pos)
            lead = fh.read(_LEAD_IN_BYTES)
            if len(lead) < _LEAD_IN_BYTES:
                return (f"the last segment's lead-in at byte {pos} holds {len(lead)} of "
                        f"{_LEAD_IN_BYTES} bytes")
            if lead[:4] not in (b"TDSm", b"TDSh"):
                return f"no segment tag at byte {pos} where a segment should start"
            order = ">" if int.from_bytes(lead[4:8], "little") & (1 << 6) else "<"
            nxt = int(np.frombuffer(lead[12:20], dtype=f"{order}u8")[0])
            if nxt == 0xFFFF_FFFF_FFFF_FFFF:
                return f"the segment at byte {pos} was never closed (length unknown)"
            end = pos + _LEAD_IN_BYTES + nxt
            if end > size:
                return (f"the segment at byte {pos} says it ends at byte {end}, the file "
                        f"ends at {size}")
            pos = end
    return None


def is_tdms(filename: str | os.PathLike[str]) -> bool:
    """True if the file starts with the TDMS lead-in tag ``TDSm`` (ObsPy ``isFormat``)."""
    return head_bytes(filename, 4) == b"TDSm"


def _timestamp_ns(ts: Any) -> int:
    """A raw npTDMS timestamp (seconds since 1904 + 2⁻⁶⁴ fractions) in int ns since 1970."""
    frac_ns = (int(ts.second_fractions) * 1_000_000_000 + (1 << 63)) >> 64  # round half up
    return (int(ts.seconds) - _TDMS_EPOCH_TO_UNIX_S) * 1_000_000_000 + frac_ns


def _plain(value: Any) -> Any:
    """A TDMS property value as a plain Python/ObsPy value for stats."""
    from obspy import UTCDateTime

    if hasattr(value, "second_fractions"):
        return UTCDateTime(ns=_timestamp_ns(value))
    if isinstance(value, np.generic):
        return value.item()
    return value


def _runs(tdms: Any, ch: Any) -> list[tuple[int, np.dtype, int]] | None:
    """(byte offset, dtype, samples) of each run of ``ch``'s samples in the file, in order.

    None when a segment holding the channel is not plainly contiguous (DAQmx raw data,
    interleaved, a cropped last chunk) or the sample type has no fixed size: the caller
    then reads chunk by chunk through npTDMS. Uses npTDMS's segment index (1.x).
    """
    from nptdms.tdms_segment import toc_properties

    try:
        runs = []
        for seg in tdms._reader._segments:
            objs = [o for o in (seg.ordered_objects or []) if o.has_data]
            target = next((o for o in objs if o.path == ch.path), None)
            if target is None or seg.num_chunks == 0:
                continue
            if (seg._have_daqmx_objects() or seg._have_interleaved_data()
                    or seg.final_chunk_lengths_override is not None):
                return None
            t = target.data_type
            if t is None or t.nptype is None or t.size is None:
                return None
            endian = ">" if seg.toc_mask & toc_properties["kTocBigEndian"] else "<"
            dt = np.dtype(t.nptype).newbyteorder(endian)
            if dt.kind not in "iuf" or dt.itemsize != t.size:
                return None
            before = sum(o.data_size for o in objs[:objs.index(target)])
            chunk = seg._get_chunk_size()
            runs += [(seg.data_position + k * chunk + before, dt, int(target.number_values))
                     for k in range(seg.num_chunks)]
    except (AttributeError, TypeError, ValueError):  # another npTDMS layout: stream it
        return None
    return runs if sum(r[2] for r in runs) == len(ch) else None


def _run_blocks(path: Any, runs: list, convert: Any) -> Any:
    """Blocks of at most :data:`_BLOCK` samples from maps of the runs, converted."""
    from aeproc.core._pages import release

    mm = np.memmap(path, dtype=np.uint8, mode="r")
    try:
        for off, dt, n in runs:
            for lo in range(0, n, _BLOCK):
                k = min(_BLOCK, n - lo)
                raw = mm[off + lo * dt.itemsize: off + (lo + k) * dt.itemsize].view(dt)
                yield convert(raw)
                release(mm)
    finally:
        del mm


def _samples(tdms: Any, ch: Any, path: Any, scale: float | None) -> np.ndarray:
    """The channel's samples, read in blocks (module docstring, "Memory")."""
    from nptdms.base_segment import RawChannelDataChunk

    from aeproc.io._scratch import assemble

    n = len(ch)
    factor = None if scale is None or scale == 1.0 else scale
    runs = _runs(tdms, ch) if n else None
    scaled = ch._scaling is not None
    if runs is not None and len(runs) == 1 and not scaled and factor is None \
            and runs[0][1].isnative:
        off, dt, _ = runs[0]
        return np.memmap(path, dtype=dt, mode="r", offset=off, shape=(n,))  # zero copy

    def convert(raw: np.ndarray) -> np.ndarray:
        # the eager reader's operations, per block: npTDMS's scaling, then the unit factor
        x = ch._scale_data(RawChannelDataChunk.channel_data(raw)) if scaled else raw
        if not scaled and not x.dtype.isnative:
            x = x.astype(x.dtype.newbyteorder("="))
        return x if factor is None else x * factor

    if runs is not None:
        blocks = _run_blocks(path, runs, convert)
        dtype = convert(np.zeros(1, dtype=runs[0][1])).dtype if runs else ch.dtype
    else:
        blocks = (c[:] if factor is None else c[:] * factor for c in ch.data_chunks())
        dtype = (np.zeros(1, dtype=ch.dtype) * (factor or 1)).dtype if factor else ch.dtype
    return assemble(blocks, n=n, dtype=dtype, source=path)


def read_tdms(
    filename: str | os.PathLike[str],
    headonly: bool = False,
    *,
    groups: list[str] | None = None,
    channels: list[str] | None = None,
    sampling_rate_Hz: float | None = None,
    allow_truncated: bool = False,
    lazy: bool = True,
    **kwargs: Any,
) -> Stream:
    """Read a TDMS file into a Stream (ObsPy ``readFormat`` for ``TDMS``).

    Parameters
    ----------
    filename : path-like
        The ``.tdms`` file (its ``.tdms_index`` is used if present).
    headonly : bool
        Read properties only (``npts`` from the channel length).
    groups, channels : list of str, optional
        Read only these group / channel names.
    sampling_rate_Hz : float, optional
        Rate for channels without ``wf_increment`` (a TDMS channel need not be a waveform);
        a channel that has neither is an error naming it.
    allow_truncated : bool
        A file whose last segment is incomplete (a recording cut short) is an error by
        default; with ``True`` the complete part is read and a warning is issued.
    lazy : bool
        Read each channel in blocks (default; bounded memory, module docstring "Memory"):
        large channels come back as read-only :class:`numpy.memmap` samples (writing
        into them raises ``ValueError``; copy first). ``False`` reads the file whole.
    **kwargs
        Ignored (ObsPy passes its own options through).

    Returns
    -------
    obspy.Stream
        One Trace per channel with samples, in file order.

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> from nptdms import TdmsWriter, ChannelObject
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "x.tdms"
    >>> with TdmsWriter(p) as w:
    ...     w.write_segment([ChannelObject("ae", "piezo", np.zeros(8),
    ...                      properties={"wf_increment": 2e-7})])
    >>> read_tdms(p)[0].stats.sampling_rate
    5000000.0
    """
    from nptdms import TdmsFile
    from obspy import Stream

    path = existing_file(filename, what="TDMS file")
    if not is_tdms(path):
        raise FormatError(f"{path}: not a TDMS file (no 'TDSm' lead-in)")
    if path.stat().st_size < _LEAD_IN_BYTES:
        raise FormatError(f"{path}: the TDMS file is truncated ({path.stat().st_size} bytes, "
                          f"shorter than the {_LEAD_IN_BYTES}-byte segment lead-in)")
    cut = _cut_report(path)
    if cut is not None:
        msg = f"{path}: the TDMS file is truncated ({cut})"
        if not allow_truncated:
            raise FormatError(msg + "; pass allow_truncated=True to read what is there")
        warnings.warn(msg, stacklevel=2)
    with _NptdmsWarnings() as problems:
        try:
            if headonly:
                tdms = TdmsFile.read_metadata(path, raw_timestamps=True)
            else:  # open: metadata now, samples in blocks below (lazy=False: all now)
                tdms = (TdmsFile.open if lazy else TdmsFile.read)(path, raw_timestamps=True)
        except Exception as exc:  # npTDMS raises ValueError/EOFError/struct.error on bad files
            raise FormatError(f"{path}: cannot read TDMS file, it is truncated or damaged "
                              f"({type(exc).__name__}: {exc})") from None
    _check_problems(problems, path, allow_truncated)
    traces = []
    try:
        with _NptdmsWarnings() as problems:
            for group in tdms.groups():
                if groups is not None and group.name not in groups:
                    continue
                for ch in group.channels():
                    if channels is None or ch.name in channels:
                        tr = _channel_trace(tdms, group, ch, path, headonly=headonly,
                                            lazy=lazy, sampling_rate_Hz=sampling_rate_Hz)
                        if tr is not None:
                            traces.append(tr)
    except (AeprocError, FormatError):
        raise
    except Exception as exc:  # a damaged data segment met while streaming the samples
        raise FormatError(f"{path}: cannot read TDMS samples, the file is truncated or "
                          f"damaged ({type(exc).__name__}: {exc})") from None
    finally:
        tdms.close()
    _check_problems(problems, path, allow_truncated)
    st = Stream(traces)
    if not traces:
        raise FormatError(f"{path}: no TDMS channel with samples"
                          + ("" if groups is None and channels is None else
                             f" matching groups={groups!r}, channels={channels!r}"))
    return st if headonly else finalize(st, source=path)


def _check_problems(problems: list[str], path: Any, allow_truncated: bool) -> None:
    """Raise (or warn, with ``allow_truncated``) on what npTDMS logged about the file."""
    if problems:
        msg = f"{path}: the TDMS file is truncated or damaged (npTDMS: {'; '.join(problems)})"
        if not allow_truncated:
            raise FormatError(msg + "; pass allow_truncated=True to read what is there")
        warnings.warn(msg, stacklevel=3)
        problems.clear()


def _channel_trace(tdms: Any, group: Any, ch: Any, path: Any, *, headonly: bool, lazy: bool,
                   sampling_rate_Hz: float | None) -> Any:
    """One channel as a Trace (None for a property-only channel)."""
    from obspy import Trace, UTCDateTime
    from obspy.core.util import AttribDict

    props = ch.properties
    n = len(ch)
    if n == 0 and "wf_increment" not in props:
        return None  # a property-only channel holds no waveform
    where = f"{path}: group {group.name!r}, channel {ch.name!r}"
    if "wf_increment" in props:
        inc = float(props["wf_increment"])
        if not (np.isfinite(inc) and inc > 0):
            raise FormatError(f"{where}: wf_increment must be > 0 s, got {inc!r}")
        fs = snap_rate(1.0 / inc)
    elif sampling_rate_Hz is not None:
        fs = float(sampling_rate_Hz)
    else:
        raise AeprocError(f"{where}: no wf_increment property, so the sampling rate "
                          "is unknown; pass sampling_rate_Hz=...")
    start_ns = 0
    if "wf_start_time" in props:
        start_ns = _timestamp_ns(props["wf_start_time"])
    else:
        log.warning("%s: no wf_start_time, start set to 1970-01-01", where)
    start_ns += round(float(props.get("wf_start_offset", 0.0)) * 1e9)
    unit = str(props.get("unit_string", "") or "")
    hdr: dict[str, Any] = {
        "network": "", "station": group.name, "location": "", "channel": ch.name,
        "sampling_rate": fs, "starttime": UTCDateTime(ns=start_ns),
        "tdms": AttribDict({k: _plain(v) for k, v in props.items()}),
    }
    scale = _VOLT_PREFIX.get(unit)
    data = None
    if headonly:
        hdr["npts"] = n
    elif lazy:
        data = _samples(tdms, ch, path, scale)
    else:
        data = ch[:]
        if scale is not None and scale != 1.0:
            data = data * scale
    if scale is not None:
        out_unit = "V"
    elif unit:
        out_unit = unit
    else:
        out_unit = "V" if data is None or data.dtype.kind == "f" else "counts"
    hdr["aeproc"] = aeproc_meta(unit=out_unit, source=str(path))
    return Trace(data=data, header=hdr) if data is not None else Trace(header=hdr)
