# ruff: noqa: N815  (field names carry their SI unit: normal_stress_Pa, preamp_gain_dB)
"""The experiment description: a TOML file mapping recordings to channel roles and calibrations.

Example (``glass-1mm.toml``; paths are relative to the TOML file's folder)::

    [experiment]
    name = "glass-1mm-45kPa"
    normal_stress_Pa = 45e3           # the shear-test fields are optional (a plain
    displacement_rate_m_per_s = 3.3e-5  # recording has none); the steps that need one are
    shear_area_m2 = 0.0225            # skipped with the reason (jumps need the area, ...)
    description = "optional free text"

    [[channels]]
    file = "force.mseed"
    role = "force"
    calibration_N_per_V = 200.0

    [[channels]]
    file = "accelerometer.tdms"
    trace = "*accel*"             # which trace of the file: SEED-id pattern or index
    role = "lf"
    sensitivity_V_per_m_per_s2 = 0.92e-3

    [[channels]]
    file = "piezo.csv"
    role = "hf"
    sampling_rate_Hz = 5e6        # required for CSV/.npy, checked against other formats
    preamp_gain_dB = 34
    sensor = "VS150-M"

    [metadata]                    # optional, free-form, kept as is
    operator = "A. N. Other"

    [processing.detection.hf.hits]  # optional: the processing settings of this experiment
    threshold_V = 6e-3              # (the tables of aeproc.settings.Processing.to_dict())
    [processing.jumps]
    min_drop_Pa = 42.0

The ``[processing]`` table is kept as read (:attr:`Experiment.processing`); this room does
not import the settings room, so its keys and values are validated where it becomes an
:class:`aeproc.settings.Processing` (:func:`aeproc.pipeline.resolve_settings`, before any
data are read), with the settings' messages prefixed by the file name. ``detect``,
``report``, ``stack``, ``demo`` and :func:`aeproc.pipeline.process` use it; the precedence
is defaults < experiment file < ``--settings`` file < command-line options (keywords).

:meth:`Experiment.load` validates every key (unknown keys, wrong types, non-positive
values, roles, missing files: each message names the key, the value and what is
allowed). :meth:`Experiment.read_stream` reads every channel and applies its role and
calibration: a force channel with ``calibration_N_per_V`` is converted V → N; sensor
channels stay in volts with the sensitivity and gain recorded in ``stats.aeproc``.
"""

from __future__ import annotations

import contextlib
import fnmatch
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._toml import read_toml
from aeproc.core._util import atomic_path, get_logger
from aeproc.core.errors import AeprocError
from aeproc.io._common import ROLES, add_processing, aeproc_meta
from models import _checks

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Stream, Trace

__all__ = ["Channel", "Experiment"]

log = get_logger(__name__)

_EXPERIMENT_KEYS = {"name": str, "normal_stress_Pa": float, "displacement_rate_m_per_s": float,
                    "shear_area_m2": float, "description": str}
_REQUIRED = ("name",)
#: Shear-test fields: optional (a plain recording has none).
SHEAR_TEST_KEYS = ("normal_stress_Pa", "displacement_rate_m_per_s", "shear_area_m2")
_ROLE_KEYS = {"calibration_N_per_V": ("force",), "sensitivity_V_per_m_per_s2": ("lf", "hf"),
              "sensitivity_V_per_m_per_s": ("lf", "hf"), "preamp_gain_dB": ("lf", "hf")}


def _number(where: str, key: str, value: Any, *, positive: bool = True,
            allow_zero: bool = False) -> float:
    try:
        v = _checks.number(key, value)
        if positive:
            return _checks.positive(key, value, allow_zero=allow_zero)
    except ValueError as exc:
        raise AeprocError(f"{where}: {exc}") from None
    if not np.isfinite(v):
        raise AeprocError(f"{where}: {key} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class Channel:
    """One recorded channel of an experiment.

    Attributes
    ----------
    file : pathlib.Path
        The recording (absolute after :meth:`Experiment.load`).
    role : {"force", "lf", "hf"}
        Force sensor, low-frequency accelerometer, high-frequency AE piezo.
    trace : str or int or None
        Which trace of the file: a SEED-id pattern (``fnmatch``, e.g. ``"*CH1"``) or an
        index; None means the file holds exactly one trace.
    format : str or None
        Reader format (see :func:`aeproc.io.known_formats`); None: from the extension.
    sensor : str or None
        Sensor name/type.
    calibration_N_per_V : float or None
        Force sensor: newtons per volt (force channels only).
    sensitivity_V_per_m_per_s2 : float or None
        Accelerometer/AE sensor sensitivity, V per m/s².
    sensitivity_V_per_m_per_s : float or None
        Velocity sensitivity, V per m/s (sensors specified in velocity).
    preamp_gain_dB : float or None
        Preamplifier gain between sensor and recorder (dB).
    sampling_rate_Hz : float or None
        Rate for formats that store none (CSV/.npy); for others, a check.
    band_Hz : (float, float) or None
        The sensor's band (lo, hi) in Hz, e.g. ``[30e3, 80e3]``; recorded as
        ``stats.aeproc.band_Hz``, and the default partial-power bands split it.
    """

    file: Path
    role: str
    trace: str | int | None = None
    format: str | None = None
    sensor: str | None = None
    calibration_N_per_V: float | None = None
    sensitivity_V_per_m_per_s2: float | None = None
    sensitivity_V_per_m_per_s: float | None = None
    preamp_gain_dB: float | None = None
    sampling_rate_Hz: float | None = None
    band_Hz: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        where = f"channel file={str(self.file)!r}"
        if self.band_Hz is not None:
            object.__setattr__(self, "band_Hz", _band(where, self.band_Hz))
        if self.role not in ROLES:
            raise AeprocError(f"{where}: role must be one of: {', '.join(ROLES)}; "
                              f"got {self.role!r}")
        for key, roles in _ROLE_KEYS.items():
            value = getattr(self, key)
            if value is None:
                continue
            if self.role not in roles:
                raise AeprocError(f"{where}: {key} = {value!r} applies to role(s) "
                                  f"{', '.join(roles)}, not {self.role!r}")
            number = _number(where, key, value, positive=key != "preamp_gain_dB")
            object.__setattr__(self, key, number)
        if self.sampling_rate_Hz is not None:
            object.__setattr__(self, "sampling_rate_Hz",
                               _number(where, "sampling_rate_Hz", self.sampling_rate_Hz))
        if self.trace is not None and (isinstance(self.trace, bool)
                                       or not isinstance(self.trace, (str, int))):
            raise AeprocError(f"{where}: trace must be a SEED-id pattern (str) or an index "
                              f"(int), got {self.trace!r}")
        object.__setattr__(self, "file", Path(self.file))


@dataclass(frozen=True)
class Experiment:
    """A validated, immutable experiment description (see the module docstring).

    Attributes
    ----------
    name : str
    normal_stress_Pa : float or None
        Normal (confining) stress on the shear plane, Pa (None: not a shear test).
    displacement_rate_m_per_s : float or None
        Shear displacement rate, m/s (None: no displacement axis, no coincidence).
    shear_area_m2 : float or None
        Area of the shear plane, m² (force → stress; None: no stress, no jumps).
    channels : tuple of Channel
        At least one.
    description : str
    metadata : dict
        Free-form ``[metadata]`` table, kept as read.
    processing : dict
        The ``[processing]`` table as read (TOML tables of
        :meth:`aeproc.settings.Processing.to_dict`; validated where it is used).
    path : pathlib.Path or None
        The TOML file it was loaded from (for messages; not part of the document).
    """

    name: str
    normal_stress_Pa: float | None = None
    displacement_rate_m_per_s: float | None = None
    shear_area_m2: float | None = None
    channels: tuple[Channel, ...] = ()
    description: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)
    processing: dict[str, Any] = field(default_factory=dict)
    path: Path | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        where = f"experiment {self.name!r}"
        if not isinstance(self.name, str) or not self.name.strip():
            raise AeprocError(f"experiment: name must be a non-empty string, got {self.name!r}")
        for key in SHEAR_TEST_KEYS:
            if getattr(self, key) is not None:
                object.__setattr__(self, key, _number(where, key, getattr(self, key),
                                                      allow_zero=key != "shear_area_m2"))
        if not isinstance(self.processing, dict):
            raise AeprocError(f"{where}: [processing] must be a table, got {self.processing!r}")
        chans = tuple(self.channels)
        if not chans:
            raise AeprocError(f"{where}: needs at least one [[channels]] entry")
        if not all(isinstance(c, Channel) for c in chans):
            raise AeprocError(f"{where}: channels must be Channel objects")
        object.__setattr__(self, "channels", chans)

    # ----------------------------------------------------------------- TOML in and out

    @classmethod
    def from_dict(cls, doc: dict[str, Any], *, base_dir: str | os.PathLike[str] | None = None,
                  source: str = "experiment", check_files: bool | None = None) -> Experiment:
        """Build from a parsed TOML document.

        Relative ``file`` paths are resolved in ``base_dir`` (and made absolute); with
        ``base_dir=None`` they stay relative (to the folder the TOML will be dumped to, or
        to the working directory when read), which is what a writer such as
        :func:`aeproc.synthesis.synth.synth` needs. ``check_files`` (default: when ``base_dir`` is
        given) requires every file to exist.
        """
        allowed_top = {"experiment", "channels", "metadata", "processing"}
        for key in doc:
            if key not in allowed_top:
                raise AeprocError(f"{source}: unknown table/key {key!r}, allowed: "
                                  f"{', '.join(sorted(allowed_top))}")
        exp = doc.get("experiment")
        if not isinstance(exp, dict):
            raise AeprocError(f"{source}: missing [experiment] table")
        for key in exp:
            if key not in _EXPERIMENT_KEYS:
                raise AeprocError(f"{source}: [experiment] unknown key {key!r} = {exp[key]!r}, "
                                  f"allowed: {', '.join(_EXPERIMENT_KEYS)}")
        for key in _REQUIRED:
            if key not in exp:
                raise AeprocError(f"{source}: [experiment] needs {key!r}")
        raw_channels = doc.get("channels")
        if not isinstance(raw_channels, list) or not raw_channels:
            raise AeprocError(f"{source}: needs at least one [[channels]] entry")
        allowed_ch = [f.name for f in fields(Channel)]
        base = None if base_dir is None else Path(base_dir)
        if check_files is None:
            check_files = base is not None
        channels = []
        for i, ch in enumerate(raw_channels):
            where = f"{source}: [[channels]] #{i + 1}"
            for key in ch:
                if key not in allowed_ch:
                    raise AeprocError(f"{where}: unknown key {key!r} = {ch[key]!r}, allowed: "
                                      f"{', '.join(allowed_ch)}")
            if "file" not in ch or "role" not in ch:
                raise AeprocError(f"{where}: needs 'file' and 'role' (one of: "
                                  f"{', '.join(ROLES)})")
            if not isinstance(ch["file"], str):
                raise AeprocError(f"{where}: file must be a path string, got {ch['file']!r}")
            path = Path(ch["file"]).expanduser()
            if base is not None and not path.is_absolute():
                path = (base / path).resolve()
            if check_files and not path.is_file():
                raise FileNotFoundError(f"{where}: file = {ch['file']!r}: no such file "
                                        f"({path})")
            try:
                channels.append(Channel(**{**ch, "file": path}))
            except AeprocError as exc:
                raise AeprocError(f"{where}: {exc}") from None
        metadata = doc.get("metadata", {})
        if not isinstance(metadata, dict):
            raise AeprocError(f"{source}: [metadata] must be a table, got {metadata!r}")
        processing = doc.get("processing", {})
        if not isinstance(processing, dict):
            raise AeprocError(f"{source}: [processing] must be a table, got {processing!r}")
        return cls(channels=tuple(channels), metadata=dict(metadata), processing=processing,
                   **{k: exp[k] for k in exp})

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, check_files: bool = True) -> Experiment:
        """Read and validate an experiment TOML file.

        Parameters
        ----------
        path : path-like
            The ``.toml`` file; channel ``file`` paths are relative to its folder.
        check_files : bool
            Require every channel file to exist (default).

        Examples
        --------
        >>> exp = Experiment.load("glass-1mm.toml")  # doctest: +SKIP
        >>> st = exp.read_stream()  # doctest: +SKIP
        """
        p = Path(path)
        doc = read_toml(p, what="experiment")
        exp = cls.from_dict(doc, base_dir=p.resolve().parent, source=str(p),
                            check_files=check_files)
        object.__setattr__(exp, "path", p)
        return exp

    def to_dict(self, *, relative_to: str | os.PathLike[str] | None = None) -> dict[str, Any]:
        """The TOML document (file paths relative to ``relative_to`` where possible)."""
        exp = {k: getattr(self, k) for k in _EXPERIMENT_KEYS
               if k != "description" and getattr(self, k) is not None}
        if self.description:
            exp["description"] = self.description
        chans = []
        for ch in self.channels:
            d: dict[str, Any] = {}
            for f in fields(Channel):
                v = getattr(ch, f.name)
                if v is None:
                    continue
                if f.name == "file":
                    v = Path(v)
                    if relative_to is not None and v.is_absolute():
                        with contextlib.suppress(ValueError):  # another drive on Windows
                            v = Path(os.path.relpath(v, Path(relative_to).resolve()))
                    v = v.as_posix()
                d[f.name] = list(v) if f.name == "band_Hz" else v
            chans.append(d)
        doc: dict[str, Any] = {"experiment": exp, "channels": chans}
        if self.metadata:
            doc["metadata"] = dict(self.metadata)
        if self.processing:
            doc["processing"] = dict(self.processing)
        return doc

    def dump(self, path: str | os.PathLike[str]) -> Path:
        """Write the experiment as TOML, atomically; file paths relative to its folder."""
        import tomli_w

        p = Path(path)
        text = tomli_w.dumps(self.to_dict(relative_to=p.resolve().parent))
        with atomic_path(p) as tmp:
            tmp.write_text(text, encoding="utf-8")
        return p

    # ----------------------------------------------------------------- reading data

    def read_stream(self, **kw: Any) -> Stream:
        """Read every channel, apply roles and calibrations, return one Stream.

        Each file is read once even if several channels use it. A force channel with
        ``calibration_N_per_V`` comes back in newtons (float64; ``stats.aeproc.unit`` =
        ``"N"``); sensor channels stay in volts with ``stats.aeproc.gain_dB`` = the
        preamplifier gain (0 for Vallen files, whose volts are already at the sensor) and
        the sensitivity in ``stats.aeproc.calibration``. ``stats.aeproc.role`` is the
        channel's role; traces come in the order of ``[[channels]]``.

        Parameters
        ----------
        **kw
            Passed to every reader (e.g. ``headonly=True``).
        """
        from obspy import Stream

        from aeproc.io import read

        cache: dict[tuple[Path, str | None, float | None], Stream] = {}
        out = []
        for i, ch in enumerate(self.channels):
            where = f"experiment {self.name!r}, channel #{i + 1} ({ch.file.name}, role {ch.role})"
            key = (ch.file, ch.format, ch.sampling_rate_Hz)
            if key not in cache:
                extra = dict(kw)
                # formats that may lack a rate take it from the TOML (TDMS only when absent)
                if ch.file.suffix.lower() in (".csv", ".txt", ".dat", ".npy", ".tdms") or (
                        ch.format or "").upper() in ("CSV", "NPY", "TDMS"):
                    extra["sampling_rate_Hz"] = ch.sampling_rate_Hz
                cache[key] = read(ch.file, format=ch.format, **extra)
            tr = _own(_select(cache[key], ch.trace, where=where))
            if ch.sampling_rate_Hz is not None and tr.stats.sampling_rate != ch.sampling_rate_Hz:
                raise AeprocError(f"{where}: sampling_rate_Hz = {ch.sampling_rate_Hz!r} in the "
                                  f"experiment file but the recording says "
                                  f"{tr.stats.sampling_rate!r} Hz")
            out.append(_apply(tr, ch, where=where))
        return Stream(out)


def _band(where: str, value: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise AeprocError(f"{where}: band_Hz must be [lo, hi] in Hz, got {value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
        raise AeprocError(f"{where}: band_Hz must satisfy 0 ≤ lo < hi (Hz), got {value!r}")
    return lo, hi


def _own(tr: Trace) -> Trace:
    """A trace the caller may change: a copy, sharing only read-only (mapped) samples.

    Lazily mapped samples (read-only, see :func:`aeproc.io.hdf5.read_stream`) cannot be
    changed through any trace, so sharing them is safe and keeps a long record out of
    memory; writable samples are copied as before.
    """
    from obspy import Trace as _Trace

    if isinstance(tr.data, np.ndarray) and not tr.data.flags.writeable:
        return _Trace(data=tr.data, header=tr.stats.copy())
    return tr.copy()


def _select(stream: Stream, selector: str | int | None, *, where: str) -> Trace:
    ids = [tr.id for tr in stream]
    if selector is None:
        if len(stream) != 1:
            raise AeprocError(f"{where}: the file holds {len(stream)} traces ({', '.join(ids)});"
                              " set trace = <id pattern or index> to pick one")
        return stream[0]
    if isinstance(selector, int):
        if not -len(stream) <= selector < len(stream):
            raise AeprocError(f"{where}: trace = {selector} out of range; the file holds "
                              f"{len(stream)} traces ({', '.join(ids)})")
        return stream[selector]
    hits = [tr for tr in stream if fnmatch.fnmatchcase(tr.id, selector)]
    if len(hits) != 1:
        raise AeprocError(f"{where}: trace = {selector!r} matches {len(hits)} traces; it must "
                          f"match exactly one of: {', '.join(ids)}")
    return hits[0]


def _apply(tr: Trace, ch: Channel, *, where: str) -> Trace:
    """Set role/sensor/gain/calibration on a copy, converting a calibrated force to N."""
    old = tr.stats.get("aeproc") or aeproc_meta()
    calibration = dict(old.get("calibration") or {})
    file_gain = calibration.get("preamp_gain_dB")
    gain_removed = calibration.get("gain_removed_by") is not None
    for key in _ROLE_KEYS:
        if getattr(ch, key) is not None:
            calibration[key] = getattr(ch, key)
    gain = float(old.get("gain_dB") or 0.0)
    if ch.preamp_gain_dB is not None:
        if gain_removed:
            if file_gain is not None and file_gain != ch.preamp_gain_dB:
                log.warning("%s: preamp_gain_dB = %s but the recording removed %s dB",
                            where, ch.preamp_gain_dB, file_gain)
        else:
            gain = ch.preamp_gain_dB
    unit = old.get("unit") or "V"
    if ch.role == "force" and ch.calibration_N_per_V is not None:
        if unit != "V":
            raise AeprocError(f"{where}: calibration_N_per_V needs a trace in V, this one is "
                              f"in {unit!r}")
        tr.data = np.asarray(tr.data, dtype=np.float64) * ch.calibration_N_per_V
        unit = "N"
        add_processing(tr, f"force calibration {ch.calibration_N_per_V!r} N/V (V -> N)")
    tr.stats.aeproc = aeproc_meta(
        role=ch.role, sensor=ch.sensor if ch.sensor is not None else old.get("sensor"),
        gain_dB=gain, calibration=calibration, unit=unit,
        source=old.get("source") or str(ch.file))
    if ch.band_Hz is not None:
        tr.stats.aeproc["band_Hz"] = ch.band_Hz
    return tr
