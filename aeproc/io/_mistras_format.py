"""The AEwin ``.DTA`` message stream, decoded into plain Python objects (no ObsPy, no pandas).

A ``.DTA`` file is a sequence of messages ``LEN (uint16 LE) | ID (1 byte) | body`` with
``LEN`` counting the ID and the body; messages 40–49 carry a second ID byte (0) and a
2-byte version. The setup is message 42 (hardware setup), made of sub-messages
``LSUB (uint16) | SUBID | body``. A continuation file starts with message 8, whose body
is the 8-byte DOS time of the continuation followed by a complete copy of the test's
setup messages (decoded here exactly like the messages of a first file). The message and
sub-message layouts used here are those of Appendix II of the MISTRAS (PAC) user manual
("Data File Definition for AEwin"), its feature supplement (sizes and scales of the hit
characteristics, message 109 partial-power segments), and what the three real files of
the test data show where the appendix is silent (see :mod:`aeproc.io.mistras`).

All times are kept as integer counts of the hardware clock (0.25 µs ticks since the test
start); nothing here goes through float seconds.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aeproc.core.errors import FormatError

TICK_NS = 250  # RTOT: 6-byte count of 0.25 µs
PARAMETRIC_V_PER_COUNT = 10.0 / 32768  # ±10 V inputs, signed 16-bit

# AE characteristic ID → (name, struct format, scale to the unit in the name)
CHARACTERISTICS: dict[int, tuple[str, str, float]] = {
    1: ("rise_time_us", "<H", 1.0),
    2: ("counts_to_peak", "<H", 1.0),
    3: ("counts", "<H", 1.0),
    4: ("energy_counts", "<H", 1.0),
    5: ("duration_us", "<I", 1.0),
    6: ("amplitude_dB", "<B", 1.0),
    7: ("rms8_V", "<B", 1 / 20),
    8: ("asl_dB", "<B", 1.0),
    9: ("gain_dB", "<B", 1.0),
    10: ("threshold_dB", "<B", 1.0),
    11: ("preamp_current", "<B", 1.0),
    12: ("lost_hits", "<I", 1.0),
    13: ("average_frequency_kHz", "<H", 1.0),
    17: ("rms_V", "<H", 1 / 5000),
    18: ("reverberation_frequency_kHz", "<H", 1.0),
    19: ("initiation_frequency_kHz", "<H", 1.0),
    20: ("signal_strength_pVs", "<I", 3.05),
    21: ("abs_energy_aJ", "<f", 9.31e-4),
    22: ("partial_power_percent", "", 1.0),  # one byte per segment of message 109
    23: ("centroid_frequency_kHz", "<H", 1.0),
    24: ("peak_frequency_kHz", "<H", 1.0),
    # not in the appendix; Micro-SHM files store 4 bytes (a float32) here
    31: ("chid31", "<f", 1.0),
}


@dataclass
class ChannelSetup:
    """Settings of one AE channel, in the file's units (see the ``*_us`` / ``*_dB`` names)."""

    cid: int
    values: dict[str, Any] = field(default_factory=dict)


@dataclass
class Setup:
    """The hardware setup (message 42) and the test header messages."""

    channels: dict[int, ChannelSetup] = field(default_factory=dict)
    hit_chids: tuple[int, ...] = ()
    hit_pids: int = 0
    td_chids: tuple[int, ...] = ()
    td_pids: tuple[int, ...] = ()
    partial_power_bins: tuple[tuple[int, int], ...] = ()
    total_power_bins: tuple[int, int] | None = None
    demand_interval_ms: int | None = None
    product: str = ""
    title: str = ""
    test_start: str = ""
    continued_dos_time: tuple[int, ...] | None = None
    other: dict[str, Any] = field(default_factory=dict)

    def channel(self, cid: int) -> ChannelSetup:
        return self.channels.setdefault(cid, ChannelSetup(cid))


@dataclass
class Record:
    """One hit (message 1, or 10 for an auto-sensor-test pulse hit)."""

    ticks: int
    cid: int
    features: dict[str, Any]
    parametric: dict[int, int]
    message: int


@dataclass
class Waveform:
    """One transient waveform (message 173, sub-ID 1; sub-ID 10 for auto-sensor tests);
    ``counts`` is a read-only view of the file's map when :func:`parse` decoded it."""

    ticks: int
    cid: int
    counts: np.ndarray
    sub_id: int


@dataclass
class TimeDriven:
    """One time-driven (2) or user-forced (3) record: parametric counts, per-channel values."""

    ticks: int
    parametric: dict[int, int]
    channels: dict[int, dict[str, Any]]
    message: int


@dataclass
class Dta:
    """Everything decoded from one ``.DTA`` file."""

    path: Path
    setup: Setup
    hits: list[Record] = field(default_factory=list)
    waveforms: list[Waveform] = field(default_factory=list)
    time_driven: list[TimeDriven] = field(default_factory=list)
    events: list[tuple[str, int]] = field(default_factory=list)
    skipped: dict[int, int] = field(default_factory=dict)
    #: Keep the time-driven records (:func:`parse` ``time_driven=``); else they are decoded
    #: (and checked) one by one and dropped: a reader of waveforms holds none of them.
    keep_time_driven: bool = True


def rtot(b: bytes, at: int) -> int:
    """The 6-byte little-endian tick count at ``at``."""
    lo, hi = struct.unpack_from("<IH", b, at)
    return lo + (hi << 32)


def _text(body: bytes) -> str:
    return body.decode("latin-1").replace("\x00", "").strip()


def _u16(body: bytes, at: int = 0) -> int:
    return struct.unpack_from("<H", body, at)[0]


def _sub_channel(setup: Setup, sid: int, body: bytes) -> bool:
    """Per-channel sub-messages (threshold, gain, timing, TRA setup). True if handled."""
    if sid in (22, 23) and len(body) >= 2:
        ch = setup.channel(body[0])
        key = "threshold_dB" if sid == 22 else "gain_dB"
        ch.values[key] = body[1]
        if len(body) > 2:
            ch.values[key.replace("_dB", "_flags")] = body[2]
    elif sid in (24, 25, 26) and len(body) >= 3:
        # HDT and HLT in steps of 2 µs, PDT in steps of 1 µs (the appendix's setup units)
        name, step = {24: ("hdt_us", 2), 25: ("hlt_us", 2), 26: ("pdt_us", 1)}[sid]
        setup.channel(body[0]).values[name] = _u16(body, 1) * step
    elif sid == 20 and len(body) >= 2:
        setup.channel(body[0]).values["preamp_gain_dB"] = body[1]
    elif sid == 137 and len(body) >= 4:
        setup.channel(body[0]).values["analog_filter_codes"] = (body[2], body[3])
    elif sid == 173 and len(body) >= 25 and body[0] == 42:
        (_, _, adt, sets, _, slen, cid, hlk, _, srate, tmode, tsrc, tdly, mxin,
         thrd) = struct.unpack_from("<BBBBBHBHHHHHhHH", body, 1)
        setup.channel(cid).values.update(
            tra_ad_type=adt, tra_sets=sets, tra_setup_bytes=slen, samples=hlk * 1024,
            sampling_rate_kHz=srate, trigger_mode=tmode, trigger_source=tsrc,
            pretrigger_samples=-tdly, max_input_V=mxin, tra_threshold_dB=thrd)
    elif sid == 176 and len(body) >= 16 and body[0] == 42:
        cid = body[3]
        setup.channel(cid).values["sampling_rate_Hz"] = struct.unpack_from("<I", body, 12)[0]
    else:
        return False
    return True


def _sub_global(setup: Setup, sid: int, body: bytes) -> None:
    """Data-set definitions, partial-power bins, demand rate, analog filter table."""
    if sid == 5:
        n = body[0]
        setup.hit_chids = tuple(body[1:1 + n])
        setup.hit_pids = body[1 + n] if len(body) > 1 + n else 0
    elif sid == 6:
        n = body[0]
        setup.td_chids = tuple(body[1:1 + n])
        m = body[1 + n] if len(body) > 1 + n else 0
        setup.td_pids = tuple(body[2 + n:2 + n + m])
    elif sid == 102 and len(body) >= 2:
        setup.demand_interval_ms = _u16(body)
    elif sid == 109 and len(body) >= 3:
        n = _u16(body, 1)
        segs = [struct.unpack_from("<HHH", body, 3 + 6 * k) for k in range(n)]
        setup.partial_power_bins = tuple((s, e) for _, s, e in segs)
        rest = 3 + 6 * n
        if len(body) >= rest + 8:
            _, _, s, e = struct.unpack_from("<HHHH", body, rest)
            setup.total_power_bins = (s, e)
    elif sid == 136 and len(body) >= 2:
        n_hp = body[1]
        hp = [_u16(body, 2 + 2 * k) for k in range(n_hp)]
        at = 2 + 2 * n_hp
        lp = [_u16(body, at + 1 + 2 * k) for k in range(body[at])] if len(body) > at else []
        setup.other["analog_filters_kHz"] = {"highpass": hp, "lowpass": lp}
    else:
        setup.other.setdefault("sub_messages_skipped", set()).add(sid)


def parse_setup(setup: Setup, body: bytes, *, path: Path, at: int) -> None:
    """Decode the sub-messages of message 42 (``body`` after the 2-byte version)."""
    i = 0
    while i < len(body):
        if i + 3 > len(body):
            raise FormatError(f"{path}: hardware setup at byte {at} ends inside a sub-message "
                              "header; the file is truncated or damaged")
        lsub = _u16(body, i)
        if lsub < 1 or i + 2 + lsub > len(body):
            raise FormatError(f"{path}: hardware setup at byte {at}: sub-message length "
                              f"{lsub} at offset {i} runs past the message end "
                              f"({len(body)} bytes); the file is damaged")
        sid, sub = body[i + 2], body[i + 3:i + 2 + lsub]
        if not _sub_channel(setup, sid, sub):
            _sub_global(setup, sid, sub)
        i += 2 + lsub


def _features(setup: Setup, body: bytes, at: int, *, path: Path, where: int,
              chids: tuple[int, ...]) -> tuple[dict[str, Any], int]:
    """Values of ``chids`` from ``body[at:]``; returns them and the offset after them."""
    out: dict[str, Any] = {}
    for chid in chids:
        if chid not in CHARACTERISTICS:
            raise FormatError(f"{path}: message at byte {where} uses AE characteristic ID "
                              f"{chid}, whose size is unknown (known: "
                              f"{', '.join(map(str, sorted(CHARACTERISTICS)))})")
        name, fmt, scale = CHARACTERISTICS[chid]
        if chid == 22:
            n = len(setup.partial_power_bins)
            out[name] = tuple(body[at:at + n])
            at += n
            continue
        size = struct.calcsize(fmt)
        if at + size > len(body):
            raise FormatError(f"{path}: message at byte {where} is {len(body)} bytes, too short "
                              f"for its AE characteristics (CHID {chid} at offset {at})")
        v = struct.unpack_from(fmt, body, at)[0]
        out[name] = v * scale if scale != 1.0 else v
        at += size
    return out, at


def _parametrics(body: bytes, at: int, n: int) -> dict[int, int]:
    """``n`` parametric values (PID, int16 LE, optional cycle-counter byte) from ``at``."""
    if n <= 0:
        return {}
    width = (len(body) - at) // n if len(body) - at in (3 * n, 4 * n) else 3
    return {body[at + width * k]: struct.unpack_from("<h", body, at + width * k + 1)[0]
            for k in range(n) if at + width * k + 3 <= len(body)}


def _time_driven(setup: Setup, body: bytes, *, path: Path, where: int, mid: int) -> TimeDriven:
    ticks = rtot(body, 0)
    at = 6
    par = {}
    for pid in setup.td_pids:
        if body[at] != pid:
            raise FormatError(f"{path}: time-driven record at byte {where}: parametric ID "
                              f"{body[at]} where the setup (sub-message 6) says {pid}")
        par[pid] = struct.unpack_from("<h", body, at + 1)[0]
        at += 3
    chans: dict[int, dict[str, Any]] = {}
    while at < len(body):
        cid = body[at]
        chans[cid], at = _features(setup, body, at + 1, path=path, where=where,
                                   chids=setup.td_chids)
    return TimeDriven(ticks, par, chans, mid)


def _data_message(dta: Dta, mid: int, body: bytes, where: int) -> bool:
    """Hits, waveforms, time-driven records and test events. True if handled."""
    path, setup = dta.path, dta.setup
    if mid in (1, 10):
        feats, at = _features(setup, body, 7, path=path, where=where, chids=setup.hit_chids)
        dta.hits.append(Record(rtot(body, 0), body[6], feats,
                               _parametrics(body, at, setup.hit_pids), mid))
    elif mid == 173 and body and body[0] in (1, 10):
        if (len(body) - 9) % 2:
            raise FormatError(f"{path}: waveform message at byte {where} holds an odd number "
                              f"of sample bytes ({len(body) - 9}); the file is damaged")
        dta.waveforms.append(Waveform(rtot(body, 1), body[7],
                                      np.frombuffer(body, dtype="<i2", offset=9), body[0]))
    elif mid in (2, 3):
        td = _time_driven(setup, body, path=path, where=where, mid=mid)
        if dta.keep_time_driven:
            dta.time_driven.append(td)
    elif mid in (128, 129, 130, 15) and len(body) >= 6:
        name = {128: "resume", 129: "stop", 130: "pause", 15: "abort"}[mid]
        dta.events.append((name, rtot(body, 0)))
    else:
        return False
    return True


def _header_message(dta: Dta, mid: int, body: bytes, where: int) -> bool:
    setup = dta.setup
    if mid == 41:
        setup.product = _text(body[3:])
    elif mid == 7:
        setup.title = setup.title or _text(body)
    elif mid == 99:
        setup.test_start = _text(body)
    elif mid == 42:
        parse_setup(setup, body[3:], path=dta.path, at=where)
    elif mid == 8 and len(body) >= 8:
        if where == 0:  # type B: the test's setup follows the continuation time
            setup.continued_dos_time = tuple(body[:8])
            _walk(dta, body[8:], base=where + 11)
        else:  # type A, at the end: more data in the next file
            dta.events.append(("continued_in_next_file", -1))
    else:
        return False
    return True


def _walk(dta: Dta, b: Any, *, base: int = 0) -> None:
    """Decode the messages of ``b`` (bytes, or the file's read-only map: then a waveform's
    body is a view of the map, not a copy, and its samples are read when used)."""
    view = None if isinstance(b, bytes) else memoryview(b)
    i = 0
    while i < len(b):
        if i + 3 > len(b):
            raise FormatError(f"{dta.path}: {len(b) - i} stray byte(s) at byte {base + i}, too "
                              "few for a message header; the file is truncated")
        n = _u16(b, i)
        if n < 1 or i + 2 + n > len(b):
            raise FormatError(f"{dta.path}: message at byte {base + i} says it is {n} bytes "
                              f"long, but only {len(b) - i - 2} remain; the file is truncated "
                              "or not an AEwin .DTA file")
        mid = b[i + 2]
        body = view[i + 3:i + 2 + n] if view is not None and mid == 173 else b[i + 3:i + 2 + n]
        if not (_header_message(dta, mid, body, base + i)
                or _data_message(dta, mid, body, base + i)):
            dta.skipped[mid] = dta.skipped.get(mid, 0) + 1
        i += 2 + n


def parse(path: Path, *, time_driven: bool = True) -> Dta:
    """Decode a whole ``.DTA`` file, message by message from a read-only map of it (never
    modified): the waveforms' samples (:attr:`Waveform.counts`) are read-only views of the
    map, so decoding holds the messages' headers and features, not the samples.
    ``time_driven=False``: the time-driven records are checked but not kept (a long test
    has one per demand interval, each a few hundred bytes of Python objects)."""
    dta = Dta(path=path, setup=Setup(), keep_time_driven=time_driven)
    _walk(dta, _mapped(path))
    if not dta.setup.hit_chids and not dta.setup.channels:
        raise FormatError(f"{path}: no hardware setup (message 42) found; an AEwin .DTA file "
                          "starts with its setup (or message 8 and a copy of it)")
    return dta


def _mapped(path: Path) -> Any:
    """The file's bytes as a read-only map (an empty file, which cannot be mapped: b"")."""
    import mmap

    with open(path, "rb") as fh:
        if not os.fstat(fh.fileno()).st_size:
            return b""
        return mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)  # outlives fh (a dup)


def looks_like_dta(head: bytes) -> bool:
    """True if ``head`` starts like a ``.DTA`` file: product definition (41) or continuation (8).
    """
    if len(head) < 6:
        return False
    n, mid = _u16(head), head[2]
    if mid == 41:
        return 5 <= n < 4096 and head[3] == 0
    if mid == 8:
        return n > 11 and len(head) > 13 and head[13] == 41
    return False
