"""MISTRAS (PAC) AEwin ``.DTA`` files into ObsPy Streams and catalogs; the plugin ``MISTRAS``.

Why not ``mistrasdta``
----------------------
The ``mistrasdta`` package (PyPI, 0.1.7) reads the hit table and the waveforms of an
Express-8 file, but it assumes 10 V full scale, ignores the preamplifier, the threshold,
HDT/PDT/HLT, the time-driven and parametric records, partial powers and continuation
files, and it stops on the Micro-SHM files (characteristic IDs 22 and 31 and the
auto-sensor-test messages it does not know). This reader is therefore written from the
format's description (Appendix II of the MISTRAS user manual, "Data File Definition for
AEwin", and its feature supplement); the message layouts are in
:mod:`aeproc.io._mistras_format`. ``mistrasdta`` serves as an independent check of the
Express-8 decoding in the tests.

What maps where
---------------
- Each waveform (message 173, sub-ID 1; sub-ID 10: an auto-sensor-test pulse, kept with
  ``stats.mistras.record = "ast"``) becomes one Trace ``..CH<cid>``.
- Time: hit times (RTOT) are 6-byte counts of 0.25 µs since the test start; a waveform's
  time equals its hit's time, and its first sample lies ``pretrigger_samples`` (−TDLY of
  sub-message 173,42) before it: ``start_ns = origin + 250·RTOT − pretrigger·1e9/fs``, in
  integer ns. The origin is the test start of message 99, a local wall-clock time with no
  time zone: it is taken as UTC unless ``utc_offset_s`` says how far the local clock was
  ahead of UTC (``stats.mistras.time_origin`` says which).
- Samples: int16 counts × ``max_input_V``/32768 are volts at the instrument input (MXIN of
  sub-message 173,42, 10 V); divided by 10^((gain_dB + preamp_gain_dB)/20) they are volts at
  the sensor. ``gain_dB`` is the front-end gain (sub-message 23), ``preamp_gain_dB`` the
  preamplifier gain (sub-message 20) unless given: on the Express-8 file the stored 60 dB
  reproduces the stored amplitudes, on the Micro-SHM files the stored 26 dB does not (the
  amplitudes need 40 dB): pass ``preamp_gain_dB=40`` there.
  :func:`implied_preamp_gain_dB` finds the value from the hits themselves, and reading
  warns when the file's value disagrees with it.
- ``stats.mistras``: ``channel``, ``record``, ``hit_ns``, ``hit_ticks``,
  ``pretrigger_samples``, ``threshold_dBAE``, ``threshold_V`` (at the sensor), ``hdt_s``,
  ``pdt_s``, ``hlt_s``, ``gain_dB``, ``preamp_gain_dB`` (used), ``preamp_gain_dB_file``,
  ``max_input_V``, ``volts_per_count``, ``analog_filter_Hz`` (high-pass, low-pass),
  ``product``, ``test_start``, ``time_origin``, ``continued`` (a continuation file).
- ``stats.aeproc``: role ``"hf"``, ``gain_dB`` 0 (the values are at the sensor), the removed
  gain in ``calibration`` (``preamp_gain_dB``, ``gain_removed_by``).

Hardware hits: :func:`read_dta_hits`; time-driven and parametric records as Traces (usable
as the ``force`` role: ``format = "MISTRAS_PARAMETRIC"``): :func:`read_dta_parametric`; the
setup in SI: :func:`read_dta_setup`. A continuation file (it starts with message 8) is
decoded with the copy of the setup it carries, never with another file's.

Memory: the file is decoded message by message from a read-only map of it
(:func:`aeproc.io._mistras_format.parse`); the waveforms' counts stay in the map until
:func:`read_dta` converts them, one waveform at a time, into one
:class:`aeproc.io._scratch.Spool` (in memory when small, else a read-only scratch map of
which each Trace holds a slice). The readers of waveforms, hits and setup keep no
time-driven record. What remains in memory grows with the number of waveforms (one
ObsPy Trace header each, about 10 kB), not with their samples.
"""

from __future__ import annotations

import calendar
import itertools
import os
import warnings
from datetime import datetime
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from aeproc.core.errors import AeprocError, FormatError
from aeproc.core.timing import samples_to_ns
from aeproc.io._common import aeproc_meta, existing_file, finalize, head_bytes
from aeproc.io._mistras_format import (
    PARAMETRIC_V_PER_COUNT,
    TICK_NS,
    ChannelSetup,
    Dta,
    looks_like_dta,
    parse,
)

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from obspy import Stream

__all__ = [
    "implied_preamp_gain_dB",
    "is_dta",
    "read_dta",
    "read_dta_hits",
    "read_dta_parametric",
    "read_dta_setup",
]

_NS = 1_000_000_000


def is_dta(filename: str | os.PathLike[str]) -> bool:
    """True if the file starts like an AEwin ``.DTA`` file (ObsPy ``isFormat``)."""
    return looks_like_dta(head_bytes(filename, 16))


def _load(filename: str | os.PathLike[str], *, time_driven: bool = True) -> Dta:
    p = existing_file(filename, what="MISTRAS .DTA file")
    if not is_dta(p):
        raise FormatError(f"{p}: not an AEwin .DTA file (it must start with a product "
                          "definition, message 41, or a continuation, message 8)")
    return parse(p, time_driven=time_driven)


def _origin_ns(dta: Dta, utc_offset_s: float) -> tuple[int, str]:
    s = dta.setup.test_start
    try:
        t = datetime.strptime(s, "%a %b %d %H:%M:%S %Y")
    except ValueError:
        raise FormatError(f"{dta.path}: test start {s!r} (message 99) is not a date such as "
                          "'Thu May 27 10:53:54 2021'") from None
    if not np.isfinite(utc_offset_s):
        raise AeprocError(f"utc_offset_s must be finite, got {utc_offset_s!r}")
    ns = calendar.timegm(t.timetuple()) * _NS - round(float(utc_offset_s) * _NS)
    zone = "as UTC" if utc_offset_s == 0 else f"at UTC{float(utc_offset_s) / 3600:+g} h"
    return ns, f"test start {s!r} (message 99, local time) taken {zone}"


def _product(dta: Dta) -> str:
    """Product name and version (message 41) on one line, without control characters."""
    return " ".join("".join(c if c.isprintable() else " " for c in dta.setup.product).split())


def _check_gain(value: Any, name: str) -> float | None:
    if value is None:
        return None
    v = float(value)
    if not np.isfinite(v):
        raise AeprocError(f"{name} must be a finite number of dB or None, got {value!r}")
    return v


def _scale(ch: ChannelSetup, preamp_gain_dB: float | None) -> tuple[float, float]:
    """(volts at the sensor per count, preamp gain used in dB)."""
    v = ch.values
    pre = float(v.get("preamp_gain_dB", 0)) if preamp_gain_dB is None else preamp_gain_dB
    total = float(v.get("gain_dB", 0)) + pre
    return float(v.get("max_input_V", 10)) / 32768 / 10 ** (total / 20), pre


def _channel_settings(dta: Dta, cid: int) -> dict[str, Any]:
    """The channel's setup in SI (what :func:`read_dta_setup` lists per channel)."""
    v = dta.setup.channels.get(cid, ChannelSetup(cid)).values
    filt = dta.setup.other.get("analog_filters_kHz", {})
    codes = v.get("analog_filter_codes")
    hp_lp = None
    if codes is not None and filt:
        hp, lp = filt.get("highpass", []), filt.get("lowpass", [])
        if codes[0] < len(hp) and codes[1] < len(lp):
            hp_lp = (hp[codes[0]] * 1e3, lp[codes[1]] * 1e3)
    thr = v.get("threshold_dB")
    fs = v.get("sampling_rate_Hz") or (v.get("sampling_rate_kHz") or 0) * 1000
    return {
        "channel": cid,
        "threshold_dBAE": thr,
        "threshold_V": None if thr is None else 1e-6 * 10 ** (thr / 20),
        "hdt_s": None if "hdt_us" not in v else v["hdt_us"] * 1e-6,
        "pdt_s": None if "pdt_us" not in v else v["pdt_us"] * 1e-6,
        "hlt_s": None if "hlt_us" not in v else v["hlt_us"] * 1e-6,
        "gain_dB": v.get("gain_dB"),
        "preamp_gain_dB_file": v.get("preamp_gain_dB"),
        "max_input_V": v.get("max_input_V"),
        "sampling_rate_Hz": float(fs) if fs else None,
        "waveform_samples": v.get("samples"),
        "pretrigger_samples": v.get("pretrigger_samples"),
        "analog_filter_Hz": hp_lp,
        "trigger_mode": v.get("trigger_mode"),
        "trigger_source": v.get("trigger_source"),
    }


def read_dta_setup(filename: str | os.PathLike[str]) -> dict[str, Any]:
    """The acquisition setup of a ``.DTA`` file in SI units.

    Returns
    -------
    dict
        ``product``, ``title``, ``test_start``, ``continued`` (bool), ``hit_characteristics``
        and ``time_driven_characteristics`` (CHIDs), ``parametric_ids``,
        ``time_driven_interval_s``, ``partial_power_bins`` (the FFT bin ranges of the
        segments, message 109), ``total_power_bins``, ``channels``: {cid: settings} with
        ``threshold_dBAE``, ``threshold_V`` (at the sensor), ``hdt_s``, ``pdt_s``, ``hlt_s``,
        ``gain_dB``, ``preamp_gain_dB_file``, ``max_input_V``, ``sampling_rate_Hz``,
        ``waveform_samples``, ``pretrigger_samples``, ``analog_filter_Hz``, …
    """
    dta = _load(filename, time_driven=False)
    s = dta.setup
    return {
        "product": _product(dta), "title": s.title, "test_start": s.test_start,
        "continued": s.continued_dos_time is not None,
        "hit_characteristics": s.hit_chids, "time_driven_characteristics": s.td_chids,
        "parametric_ids": s.td_pids,
        "time_driven_interval_s": (None if s.demand_interval_ms is None
                                   else s.demand_interval_ms * 1e-3),
        "partial_power_bins": s.partial_power_bins, "total_power_bins": s.total_power_bins,
        "channels": {cid: _channel_settings(dta, cid) for cid in sorted(s.channels)},
    }


def implied_preamp_gain_dB(filename: str | os.PathLike[str]) -> dict[int, int]:  # noqa: N802
    """Per channel, the whole-dB preamplifier gain that reproduces the stored amplitudes.

    AEwin stores the amplitude as whole dB_AE, ``floor(20·log10(A / 1 µV))``. For every hit
    with a waveform and an amplitude below the 99 dB ceiling, the waveform's largest
    |count| gives ``20·log10(V_input / 1 µV) - AMP`` ∈ [G, G + 1) when the hardware's peak
    lies inside the waveform window (G = gain + preamp). The result is the G (minus the
    front-end gain) that holds for the most hits of the channel.
    """
    return _implied_preamp(_load(filename, time_driven=False))


def _implied_preamp(dta: Dta) -> dict[int, int]:
    """:func:`implied_preamp_gain_dB` of a decoded file."""
    hits = {(h.ticks, h.cid): h for h in dta.hits}
    votes: dict[int, dict[int, int]] = {}
    for w in dta.waveforms:
        h = hits.get((w.ticks, w.cid))
        amp = None if h is None else h.features.get("amplitude_dB")
        if amp is None or amp >= 99 or not len(w.counts):
            continue
        v = dta.setup.channels.get(w.cid, ChannelSetup(w.cid)).values
        peak = float(np.max(np.abs(w.counts.astype(np.float64))))
        if peak <= 0:
            continue
        excess = 20 * np.log10(peak * float(v.get("max_input_V", 10)) / 32768 / 1e-6) - amp
        g = int(np.floor(excess)) - int(v.get("gain_dB", 0))
        votes.setdefault(w.cid, {}).setdefault(g, 0)
        votes[w.cid][g] += 1
    return {cid: max(c, key=lambda g: (c[g], g)) for cid, c in sorted(votes.items())}


def read_dta(
    filename: str | os.PathLike[str],
    headonly: bool = False,
    *,
    preamp_gain_dB: float | None = None,
    records: Literal["all", "hits", "ast"] = "all",
    utc_offset_s: float = 0.0,
    dtype: Literal["float64", "float32", "int16"] = "float64",
    **kwargs: Any,
) -> Stream:
    """Read the waveforms of an AEwin ``.DTA`` file (ObsPy ``readFormat`` for ``MISTRAS``).

    Parameters
    ----------
    filename : path-like
        The ``.DTA`` file (a first file or a continuation). It is never modified.
    headonly : bool
        Stats only, no samples.
    preamp_gain_dB : float, optional
        Preamplifier gain in dB used to refer the samples to the sensor; default the value
        stored in the setup (see the module docstring: wrong on Micro-SHM files).
    records : {"all", "hits", "ast"}
        Waveforms of ordinary hits, of auto-sensor-test pulses, or both (default).
    utc_offset_s : float
        How far the test's local clock was ahead of UTC, in s (default 0: taken as UTC).
    dtype : {"float64", "float32", "int16"}
        Volts at the sensor in float64 (default) or float32, or raw counts (``stats.calib``
        = volts at the sensor per count).
    **kwargs
        Ignored (ObsPy passes its own options through).

    Returns
    -------
    obspy.Stream
        One Trace per waveform, in file order (hits are written when they end, so file
        order is not time order).
    """
    from obspy import Stream, Trace, UTCDateTime
    from obspy.core.util import AttribDict

    if dtype not in ("float64", "float32", "int16"):
        raise AeprocError(f"Unknown dtype {dtype!r}, must be one of: float64, float32, int16")
    if records not in ("all", "hits", "ast"):
        raise AeprocError(f"Unknown records {records!r}, must be one of: all, hits, ast")
    pre_user = _check_gain(preamp_gain_dB, "preamp_gain_dB")
    dta = _load(filename, time_driven=False)
    origin, origin_text = _origin_ns(dta, utc_offset_s)
    _warn_preamp(dta, pre_user)
    from aeproc.io._scratch import Spool

    traces, spans = [], []
    spool = None if headonly else Spool(np.int16 if dtype == "int16" else dtype)
    try:
        for w in dta.waveforms:
            kind = "ast" if w.sub_id == 10 else "hit"
            if records != "all" and kind != records.rstrip("s"):
                continue
            ch = dta.setup.channels.get(w.cid)
            if ch is None or not (ch.values.get("sampling_rate_Hz")
                                  or ch.values.get("sampling_rate_kHz")):
                raise FormatError(f"{dta.path}: waveform of channel {w.cid} at RTOT {w.ticks} but "
                                  "the setup has no waveform settings (sub-message 173,42) for it")
            info = _channel_settings(dta, w.cid)
            fs = int(info["sampling_rate_Hz"])
            pre = int(info["pretrigger_samples"] or 0)
            step, pre_dB = _scale(ch, pre_user)
            hit_ns = origin + w.ticks * TICK_NS
            meta = {**info, "record": kind, "hit_ns": hit_ns, "hit_ticks": w.ticks,
                    "preamp_gain_dB": pre_dB, "volts_per_count": step,
                    "product": _product(dta),
                    "test_start": dta.setup.test_start, "time_origin": origin_text,
                    "continued": dta.setup.continued_dos_time is not None}
            hdr = {"network": "", "station": "", "location": "", "channel": f"CH{w.cid}",
                   "sampling_rate": float(fs),
                   "starttime": UTCDateTime(ns=int(hit_ns - samples_to_ns(pre, fs))),
                   "calib": step if dtype == "int16" else 1.0,
                   "mistras": AttribDict(meta),
                   "aeproc": aeproc_meta(role="hf", gain_dB=0.0, unit="counts" if dtype == "int16"
                                         else "V", source=str(dta.path),
                                         calibration={"preamp_gain_dB": pre_dB,
                                                      "gain_removed_by": "aeproc.io.mistras"})}
            if spool is None:
                traces.append(Trace(header={**hdr, "npts": len(w.counts)}))
                continue
            a = spool.n  # the samples go to one spool, waveform by waveform (bounded memory)
            spool.append(w.counts if dtype == "int16" else (w.counts * step).astype(dtype))
            spans.append((a, spool.n))
            traces.append(Trace(header=hdr))
        if spool is not None:
            data = spool.finish()  # in memory when small, else a read-only scratch map
            for tr, (a, b) in zip(traces, spans, strict=True):
                tr.data = data[a:b]
    finally:
        if spool is not None:
            spool.discard()
    if not traces:
        raise FormatError(f"{dta.path}: no waveforms (message 173) of kind {records!r}; the "
                          "hit features are read by read_dta_hits")
    st = Stream(traces)
    return st if headonly else finalize(st, source=dta.path)


def _warn_preamp(dta: Dta, preamp_gain_dB: float | None) -> None:
    if preamp_gain_dB is not None:
        return
    implied = _implied_preamp(dta)
    bad = {cid: (dta.setup.channels[cid].values.get("preamp_gain_dB"), g)
           for cid, g in implied.items()
           if dta.setup.channels[cid].values.get("preamp_gain_dB") != g}
    if bad:
        listing = ", ".join(f"CH{c}: file {f} dB, amplitudes {g} dB" for c, (f, g) in bad.items())
        warnings.warn(f"{dta.path}: the preamplifier gain in the setup does not reproduce the "
                      f"stored amplitudes ({listing}); pass preamp_gain_dB= to refer the "
                      "samples to the sensor correctly", stacklevel=3)



# hardware column → (catalog column, factor to SI)
_HIT_COLUMNS = {
    "rise_time_us": ("rise_time_s", 1e-6),
    "duration_us": ("duration_s", 1e-6),
    "counts": ("counts", None),
    "counts_to_peak": ("counts_to_peak", None),
    "energy_counts": ("mistras_energy_counts", None),
    "signal_strength_pVs": ("signal_strength_Vs", 1e-12),
    "abs_energy_aJ": ("abs_energy_aJ", 1.0),
    "average_frequency_kHz": ("average_frequency_Hz", 1e3),
    "reverberation_frequency_kHz": ("reverberation_frequency_Hz", 1e3),
    "initiation_frequency_kHz": ("initiation_frequency_Hz", 1e3),
    "centroid_frequency_kHz": ("centroid_frequency_Hz", 1e3),
    "peak_frequency_kHz": ("peak_frequency_Hz", 1e3),
    "rms_V": ("rms_V", 1.0),
    "asl_dB": ("asl_dBAE", 1.0),
    "threshold_dB": ("mistras_threshold_dBAE", 1.0),
    "chid31": ("mistras_chid31", 1.0),
}


def read_dta_hits(
    filename: str | os.PathLike[str],
    *,
    records: Literal["all", "hits", "ast"] = "hits",
    utc_offset_s: float = 0.0,
) -> pd.DataFrame:
    """The hardware hit table of a ``.DTA`` file as an aeproc catalog.

    Parameters
    ----------
    filename : path-like
        The ``.DTA`` file.
    records : {"hits", "ast", "all"}
        Ordinary hits (message 1, default), auto-sensor-test pulse hits (message 10), or both.
    utc_offset_s : float
        How far the test's local clock was ahead of UTC, in s (see :func:`read_dta`).

    Returns
    -------
    pandas.DataFrame
        One row per hit in time order. Standard columns where AEwin stores the quantity:
        ``trace_id`` (``..CH<cid>``, as :func:`read_dta` names traces), ``channel``,
        ``role`` (``"hf"``), ``hit_id``, ``event_id`` (−1), ``onset_ns`` (exact: the hit
        time), ``onset_s`` (since the test start), ``amplitude_dBAE`` (whole dB at the
        sensor as stored, 99 = saturated), ``amplitude_V`` (1 µV·10^(dB/20), hence
        quantised), ``rise_time_s``, ``duration_s``, ``counts``, ``counts_to_peak``,
        ``signal_strength_Vs`` (3.05 pV·s per stored unit), ``energy_V2s`` (absolute energy
        × 10 kΩ: ``abs_energy_aJ``·1e-14), ``average_frequency_Hz``, ``centroid_frequency_Hz``,
        ``peak_frequency_Hz``, ``threshold_V``; and the hardware's own:
        ``mistras_energy_counts``, ``abs_energy_aJ`` (0.000931 aJ per stored unit),
        ``reverberation_frequency_Hz``, ``initiation_frequency_Hz``,
        ``mistras_partial_power_<k>_percent`` (segment k of ``df.attrs
        ["partial_power_bins"]``), ``mistras_chid31`` (a float32 the Micro-SHM stores
        under characteristic 31, meaning unknown), ``parametric_<pid>_V``,
        ``mistras_record`` (``"hit"``/``"ast"``), ``waveform_index`` (position of the
        hit's waveform in ``read_dta(filename, records=records)``, −1 without one).
    """
    import pandas as pd

    from aeproc.core._util import sha256_file

    if records not in ("all", "hits", "ast"):
        raise AeprocError(f"Unknown records {records!r}, must be one of: all, hits, ast")
    dta = _load(filename, time_driven=False)
    origin, origin_text = _origin_ns(dta, utc_offset_s)
    want = {"all": (1, 10), "hits": (1,), "ast": (10,)}[records]
    wf_kind = {"all": (1, 10), "hits": (1,), "ast": (10,)}[records]
    wf_index = {(w.ticks, w.cid): k for k, w in
                enumerate(w for w in dta.waveforms if w.sub_id in wf_kind)}
    rows = []
    for h in dta.hits:
        if h.message not in want:
            continue
        info = _channel_settings(dta, h.cid)
        row: dict[str, Any] = {
            "trace_id": f"...CH{h.cid}", "channel": h.cid, "role": "hf",
            "onset_ns": origin + h.ticks * TICK_NS, "onset_s": h.ticks * TICK_NS / _NS,
            "threshold_V": info["threshold_V"],
            "mistras_record": "ast" if h.message == 10 else "hit",
            "waveform_index": wf_index.get((h.ticks, h.cid), -1),
        }
        f = h.features
        if "amplitude_dB" in f:
            row["amplitude_dBAE"] = float(f["amplitude_dB"])
            row["amplitude_V"] = 1e-6 * 10 ** (f["amplitude_dB"] / 20)
        for k, (col, factor) in _HIT_COLUMNS.items():
            if k in f:
                row[col] = f[k] if factor is None else f[k] * factor
        if "abs_energy_aJ" in f:
            row["energy_V2s"] = f["abs_energy_aJ"] * 1e-14
        for k, v in enumerate(f.get("partial_power_percent", ())):
            row[f"mistras_partial_power_{k}_percent"] = float(v)
        for pid, v in h.parametric.items():
            row[f"parametric_{pid}_V"] = v * PARAMETRIC_V_PER_COUNT
        rows.append(row)
    df = pd.DataFrame(rows, columns=None if rows else ["trace_id", "channel", "role",
                                                        "onset_ns", "onset_s"])
    if len(df):
        df = df.sort_values(["onset_ns", "channel"], kind="stable").reset_index(drop=True)
        for c in ("counts", "counts_to_peak", "mistras_energy_counts"):
            if c in df:
                df[c] = df[c].astype(np.int64)
    df.insert(2, "hit_id", np.arange(len(df), dtype=np.int64))
    df.insert(3, "event_id", np.full(len(df), -1, dtype=np.int64))
    df.attrs = {"source": str(dta.path), "source_sha256": sha256_file(dta.path),
                "time_origin": origin_text,
                "partial_power_bins": [list(b) for b in dta.setup.partial_power_bins],
                "total_power_bins": (None if dta.setup.total_power_bins is None
                                     else list(dta.setup.total_power_bins)),
                "amplitude_convention": "whole dB_AE re 1 uV at the sensor, as AEwin stores"}
    return df


_TD_QUANTITIES = {  # time-driven characteristic → (location code, unit, factor)
    "asl_dB": ("ASL", "dB_AE", 1.0),
    "rms_V": ("RMS", "V", 1.0),
    "abs_energy_aJ": ("ABE", "aJ", 1.0),
    "signal_strength_pVs": ("SST", "pVs", 1.0),
    "counts": ("CNT", "counts", 1.0),
    "energy_counts": ("ENE", "counts", 1.0),
    "threshold_dB": ("THR", "dB_AE", 1.0),
}


def _regular_runs(ticks: np.ndarray, step: int) -> list[slice]:
    """Slices of ``ticks`` that follow each other exactly ``step`` apart."""
    cut = np.flatnonzero(np.diff(ticks) != step) + 1
    edges = [0, *cut.tolist(), len(ticks)]
    return [slice(a, b) for a, b in itertools.pairwise(edges) if b > a]


def read_dta_parametric(
    filename: str | os.PathLike[str],
    *,
    utc_offset_s: float = 0.0,
    **kwargs: Any,
) -> Stream:
    """Time-driven records of a ``.DTA`` file as Traces (parametric inputs and per-channel AE).

    Each parametric input PID k becomes ``..PAR.PID<k>`` in volts (signed 16-bit × 10 V /
    32768), usable as the ``force`` role of an experiment (``format =
    "MISTRAS_PARAMETRIC"``, ``trace = "*PID1"``, ``calibration_N_per_V``); each
    per-channel time-driven characteristic becomes ``..<Q>.CH<cid>`` with Q = ``ASL``
    (dB_AE), ``RMS`` (V), ``ABE`` (absolute energy, aJ), … (``stats.aeproc.unit`` says
    which). The rate is 1 / the time-driven interval (sub-message 102); records that do not
    follow each other exactly one interval apart (a pause) start a new Trace.
    ``stats.mistras``: ``quantity``, ``unit``, ``interval_s``, ``first_ticks``,
    ``time_origin``.

    Parameters
    ----------
    filename : path-like
        The ``.DTA`` file.
    utc_offset_s : float
        How far the test's local clock was ahead of UTC, in s.
    **kwargs
        Ignored (passed by :func:`aeproc.io.read`).
    """
    from obspy import Stream, Trace, UTCDateTime
    from obspy.core.util import AttribDict

    dta = _load(filename)
    origin, origin_text = _origin_ns(dta, utc_offset_s)
    recs = [r for r in dta.time_driven if r.message == 2]
    ms = dta.setup.demand_interval_ms
    if not recs or not ms:
        raise FormatError(f"{dta.path}: no time-driven records (message 2) with an interval "
                          "(sub-message 102); nothing parametric to read")
    step = ms * 1_000_000 // TICK_NS
    ticks = np.array([r.ticks for r in recs], dtype=np.int64)
    series: dict[tuple[str, str], tuple[np.ndarray, str]] = {}
    for pid in dta.setup.td_pids:
        vals = np.array([r.parametric.get(pid, 0) for r in recs], dtype=np.float64)
        series[("PAR", f"PID{pid}")] = (vals * PARAMETRIC_V_PER_COUNT, "V")
    cids = sorted({c for r in recs for c in r.channels})
    for cid in cids:
        for key, (loc, unit, factor) in _TD_QUANTITIES.items():
            if all(key in r.channels.get(cid, {}) for r in recs):
                vals = np.array([r.channels[cid][key] for r in recs], dtype=np.float64)
                series[(loc, f"CH{cid}")] = (vals * factor, unit)
    if not series:
        raise FormatError(f"{dta.path}: the time-driven records hold no parametric input and "
                          "no per-channel characteristic (sub-message 6 defines none)")
    traces = []
    for (loc, cha), (vals, unit) in series.items():
        for run in _regular_runs(ticks, step):
            hdr = {"network": "", "station": "", "location": loc, "channel": cha,
                   "sampling_rate": 1000.0 / ms,
                   "starttime": UTCDateTime(ns=int(origin + ticks[run.start] * TICK_NS)),
                   "mistras": AttribDict({"quantity": loc, "unit": unit, "interval_s": ms / 1e3,
                                          "first_ticks": int(ticks[run.start]),
                                          "time_origin": origin_text}),
                   "aeproc": aeproc_meta(unit=unit, source=str(dta.path))}
            traces.append(Trace(data=vals[run].copy(), header=hdr))
    return finalize(Stream(traces), source=dta.path)
