"""Hit detection on Streams: constant threshold (AE hit definition) or STA/LTA.

Two layers, as in ObsPy:

- arrays (count in samples, take ``fs``): :func:`threshold_hits` and
  :class:`HitWindows` (:mod:`aeproc.detection.hits`), :func:`characteristic` and
  :func:`onsets` (:mod:`aeproc.detection.stalta`), :func:`aeproc.detection.features.hit_features`;
- Streams: :func:`detect` converts seconds to samples, splits traces at gaps,
  keeps exact times and builds the catalog (:mod:`aeproc.detection.catalog`);
  :func:`detect_files` reads files or an experiment, detects and saves.

Onsets: ``onset="threshold"`` (default) reports the trigger — the first threshold
crossing (or STA/LTA on), as acquisition hardware does; ``onset="aic"`` refines it
with the Akaike Information Criterion picker on the waveform (:mod:`aeproc.detection.aic`),
the sample where the wave leaves the noise. Either way ``trigger_sample`` keeps the
trigger and the features are measured on the hardware's hit window (trigger to last
crossing), so only the arrival time (``onset_sample``, ``onset_ns``, ``onset_s``,
``displacement_m``) depends on the choice.

Times are exact: ``onset_ns = starttime.ns + round(onset_sample · 10⁹ / fs)``
computed in integer arithmetic by :mod:`aeproc.core.timing` (never through float
seconds), so a hit keeps its sample at MHz rates and over days of recording.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from aeproc.core._util import get_logger, sha256_file
from aeproc.core.errors import AeprocError
from aeproc.core.outputs import check_output
from aeproc.detection._run import (
    _assemble,
    _attrs,
    _prepare,
    _Run,
    _select,
)
from aeproc.detection.blocks import DEFAULT_CHUNK_SAMPLES
from aeproc.detection.buffers import check_buffers
from aeproc.detection.catalog import group_events
from aeproc.detection.hits import (
    HitWindows,
    check_fs,
    threshold_from_dBAE,
    threshold_hits,
)
from aeproc.detection.stalta import characteristic, onsets
from aeproc.settings.detection import Detection

if TYPE_CHECKING:
    import pandas as pd
    from obspy import Stream, Trace

    from aeproc.detection._streaming import Written
    from aeproc.detection.noise import TraceThreshold

__all__ = [
    "HitWindows",
    "characteristic",
    "detect",
    "detect_files",
    "detect_to_file",
    "onsets",
    "threshold_from_dBAE",
    "threshold_hits",
]

log = get_logger(__name__)


def detect(
    data: Stream | Trace,
    settings: Detection | None = None,
    *,
    roles: Sequence[str] | None = ("hf",),
    displacement_rate_m_per_s: float | None = None,
    chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
    progress: bool = False,
    inputs: list[dict[str, Any]] | None = None,
    thresholds: Mapping[str, TraceThreshold] | None = None,
    **options: Any,
) -> pd.DataFrame:
    """Detect hits on every (AE) trace of a Stream and measure them: the catalog.

    Parameters
    ----------
    data : obspy.Stream or obspy.Trace
        Samples in volts. Traces carrying ``stats.aeproc.role`` are used if the
        role is in ``roles``; traces without a role are always used. Masked
        traces and several traces of one id are split at their gaps: detection
        restarts after each gap (no hit spans a gap) and the gaps are logged.
    settings : aeproc.settings.Detection, optional
        Method, hit definition, STA/LTA, onset picking, features and event grouping
        (:mod:`aeproc.settings.detection`; default ``Detection()``). The threshold
        method needs a threshold: ``threshold_V`` (volts as recorded),
        ``threshold_dBAE`` (at the sensor, with each trace's ``stats.aeproc.gain_dB``)
        or ``threshold_sigma`` (burst-free noise sigmas of each trace,
        :func:`aeproc.detection.noise.burst_free_sigma`; none given: 6). With
        ``noise_window_s`` a sigma-based threshold follows the noise window by window
        (piecewise constant; ``df.attrs["traces"][id]["noise_track"]``). For STA/LTA a
        threshold is optional (it sets the level of the counts).
    roles : sequence of str or None
        Roles to process (``None``: all traces).
    displacement_rate_m_per_s : float or None
        Shear rate for ``displacement_m`` (NaN when ``None``).
    chunk_samples : int or None
        Block length for long records (results do not depend on it; ``None``: one block).
    progress : bool
        tqdm progress bars.
    inputs : list of dict or None
        Input files (``{"path", "sha256"}``) recorded in ``df.attrs``.
    thresholds : mapping of trace id to TraceThreshold, optional
        Thresholds and noise σ measured elsewhere, used instead of measuring them on these
        samples (:func:`aeproc.detection.noise.trace_threshold` of the whole record, when one
        block of it is detected, as :func:`aeproc.campaign.split.detect_split` does).
    **options
        Flat settings over ``settings`` (``threshold_V=6e-3, hdt_s=2e-4, onset="aic"``;
        every name in ``Detection.option_names()``).

    Onsets: ``onset="threshold"`` (default) reports the trigger, the hardware's hit
    time, so that catalogs compare with Vallen/MISTRAS ones; ``onset="aic"`` the AIC
    pick, closer to the physical arrival (see :mod:`aeproc.detection.aic` and
    ``docs/features.md``). ``trigger_sample`` always holds the trigger; the features do
    not depend on the choice.

    Returns
    -------
    pandas.DataFrame
        The catalog (columns in :data:`aeproc.detection.catalog.COLUMNS`), one row per hit
        in time order; ``df.attrs`` holds the settings (``"detection_settings"``: the
        TOML tables of the :class:`~aeproc.settings.Detection`; ``"detector"``: the
        same as flat options), inputs and version, and ``df.attrs["onset_method"]``
        says what ``onset_sample`` is.

    Examples
    --------
    >>> import numpy as np
    >>> from obspy import Trace, UTCDateTime
    >>> x = np.zeros(5000, dtype=np.float32); x[1000:1100] = np.sin(np.arange(100))
    >>> tr = Trace(x, header={"sampling_rate": 1e6, "starttime": UTCDateTime(2024, 1, 1)})
    >>> cat = detect(tr, threshold_V=0.5, hdt_s=50e-6)
    >>> cat[["onset_sample", "onset_ns", "counts"]].values.tolist()
    [[1001, 1704067200001001000, 16]]

    The AIC picker finds where a slowly rising wave leaves the noise (here at 1000,
    where its first sample is 0 and its second a noise's size), before the trigger:

    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(0, 0.01, 5000).astype(np.float32)
    >>> t = np.arange(400); x[1000:1400] += np.sin(0.3 * t) * (1 - np.exp(-t / 20)) * 0.9**(t / 10)
    >>> tr = Trace(x, header={"sampling_rate": 1e6, "starttime": UTCDateTime(2024, 1, 1)})
    >>> cat = detect(tr, threshold_V=0.2, hdt_s=50e-6, onset="aic")
    >>> cat[["onset_sample", "trigger_sample"]].values.tolist(), cat.attrs["onset_method"]
    ([[1002, 1005]], 'aic')
    """
    s, by_id = _prepare(data, settings, roles, displacement_rate_m_per_s, options)
    run = _Run(s, chunk_samples=chunk_samples, progress=progress, thresholds=thresholds)
    parts = [p for tid, trs in by_id.items() for p in run.trace(tid, trs)]
    frames = [p.frame() for p in parts]
    record_start_ns = min(tr.stats.starttime.ns for trs in by_id.values() for tr in trs)
    cat = _assemble(frames, s, record_start_ns, displacement_rate_m_per_s)
    cat.attrs = _attrs(s, roles, record_start_ns, displacement_rate_m_per_s, run, inputs)
    if s.event_window_s is not None:
        cat = group_events(cat, window_s=s.event_window_s)
    return cat


def _read_any(path: Path, sampling_rate_Hz: float | None = None) -> Stream:
    from aeproc.core.errors import FormatError

    try:
        from aeproc.io import read
    except ImportError:  # readers not installed yet: ObsPy's formats only
        from obspy import read
    rateless = path.suffix.lower() in (".csv", ".txt", ".dat", ".npy")
    try:
        st = read(str(path), **({"sampling_rate_Hz": sampling_rate_Hz} if rateless else {}))
    except TypeError as exc:  # ObsPy's "Unknown format" and friends
        raise FormatError(f"cannot read {str(path)!r}: {exc}") from None
    for tr in st:
        if sampling_rate_Hz is not None and tr.stats.sampling_rate != sampling_rate_Hz:
            raise AeprocError(f"{path}: sampling_rate_Hz = {sampling_rate_Hz!r} given but the "
                              f"recording says {tr.stats.sampling_rate!r} Hz")
    return st


def detect_files(
    paths: Sequence[str | os.PathLike[str]],
    settings: Detection | None = None,
    *,
    output: str | os.PathLike[str] | None = None,
    sampling_rate_Hz: float | None = None,
    **options: Any,
) -> pd.DataFrame:
    """Read recordings (files, or one experiment ``.toml``), detect, optionally save.

    Parameters
    ----------
    paths : sequence of path
        Recording files (any format :func:`aeproc.io.read` opens), or a single
        experiment description (``.toml``, :class:`aeproc.io.experiment.Experiment`),
        whose displacement rate fills ``displacement_m``.
    settings : aeproc.settings.Detection, optional
        See :func:`detect`.
    output : path or None
        Catalog file (``.h5``, ``.parquet`` or ``.csv``), written atomically — nothing is
        written if anything fails.
    sampling_rate_Hz : float or None
        Rate of recording files that store none (CSV, ``.npy``); for other files a check.
    **options
        Keyword options of :func:`detect` (flat settings included).

    Returns
    -------
    pandas.DataFrame
        The catalog, with ``attrs["inputs"]`` listing each input file and its SHA-256.
        With ``output`` the catalog is written in parts as detection proceeds
        (:func:`detect_to_file`) and only its ``trace_id`` column is returned.
    """
    from obspy import Stream

    from aeproc.detection.catalog import _kind

    paths = [Path(p) for p in paths]
    if not paths:
        raise AeprocError("no input files given")
    # every option is checked before any data is read
    names = Detection.option_names()
    settings = (Detection() if settings is None else settings).with_options(
        **{k: v for k, v in options.items() if k in names})
    options = {k: v for k, v in options.items() if k not in names}
    if output is not None:
        _kind(Path(output), None)  # fail on a bad extension before any work
    for p in paths:
        if not p.is_file():
            raise FileNotFoundError(f"input file not found: {str(p)!r}")
    exp = None
    files = paths
    if len(paths) == 1 and paths[0].suffix.lower() == ".toml":
        from aeproc.io.experiment import Experiment

        exp = Experiment.load(paths[0])
        files = [paths[0], *_experiment_files(exp, paths[0])]
        if options.get("displacement_rate_m_per_s") is None:
            options["displacement_rate_m_per_s"] = getattr(exp, "displacement_rate_m_per_s", None)
    if output is not None:
        check_output(output, inputs=files, what="catalog")
    if exp is not None:
        stream = exp.read_stream()
    else:
        stream = Stream()
        for p in paths:
            stream += _read_any(p, sampling_rate_Hz)
    for trs in _select(stream, options.get("roles", ("hf",))).values():
        check_buffers(settings, fs=check_fs(trs[0].stats.sampling_rate))  # before hashing
    inputs = [{"path": str(p), "sha256": sha256_file(p)} for p in files]
    if output is not None:  # the catalog is written in parts as detection proceeds
        return detect_to_file(stream, settings, output=output, inputs=inputs, **options)
    return detect(stream, settings, inputs=inputs, **options)


#: Catalog rows measured and written at once by :func:`detect_to_file`.
PART_ROWS = 1 << 16


def detect_to_file(
    data: Stream | Trace,
    settings: Detection | None = None,
    *,
    output: str | os.PathLike[str],
    roles: Sequence[str] | None = ("hf",),
    displacement_rate_m_per_s: float | None = None,
    chunk_samples: int | None = DEFAULT_CHUNK_SAMPLES,
    progress: bool = False,
    inputs: list[dict[str, Any]] | None = None,
    part_rows: int = PART_ROWS,
    frame: bool = True,
    **options: Any,
) -> pd.DataFrame | Written:
    """:func:`detect` and :func:`aeproc.detection.catalog.save`, in memory that does not
    grow with the record: each trace is detected, measured and written a superblock
    (:data:`aeproc.detection._streaming.SUPERBLOCK_SAMPLES`) at a time
    (:class:`aeproc.detection._catalog_writer.CatalogWriter`, atomic).

    The file loads to the frame ``save(detect(data, ...), output)`` writes (same rows,
    order, columns, dtypes and attrs), bit for bit. Per hit only the current superblock's
    windows, onsets, tails and rows are held (:mod:`aeproc.detection._streaming`); an HDF5
    catalog also holds up to 65 536 rows (one chunk, ~18 MB) until they fill a chunk or the
    file is closed, so a small catalog is written unchunked, as ``save`` writes it.
    Parameters as :func:`detect`; ``output`` the catalog file (``.h5``, ``.parquet`` or
    ``.csv``); ``part_rows`` the most rows written at once; ``frame=False``: return a
    :class:`~aeproc.detection._streaming.Written` summary instead of a frame (an HDF5
    catalog is then written without importing pandas, as ``aeproc detect`` does).

    Returns
    -------
    pandas.DataFrame
        One row per hit of the file, in its order, with only the ``trace_id`` column (as a
        categorical: a byte per hit) and the file's ``attrs``; load the file for the rest.
    """
    from aeproc.detection._streaming import write_catalog

    return write_catalog(data, settings, output=output, roles=roles,
                         rate=displacement_rate_m_per_s, chunk_samples=chunk_samples,
                         progress=progress, inputs=inputs, part_rows=part_rows,
                         options=options, frame=frame)


def _experiment_files(exp: Any, toml_path: Path) -> list[Path]:
    out = []
    for ch in getattr(exp, "channels", []) or []:
        f = ch.get("file") if isinstance(ch, dict) else getattr(ch, "file", None)
        if f:
            p = Path(f)
            p = p if p.is_absolute() else toml_path.parent / p
            if p.is_file() and p not in out:
                out.append(p)
    return out
