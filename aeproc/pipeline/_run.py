"""The entry points: :func:`process`, :func:`stack_experiment`, :func:`detect_recordings`,
and the output checks done before any work."""

from __future__ import annotations

import os
import sys
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._util import atomic_path
from aeproc.core.errors import AeprocError
from aeproc.core.outputs import check_output
from aeproc.settings import Detection, Processing
from aeproc.settings.processing import ROLES
from models._checks import choice

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from obspy import Stream


from aeproc.pipeline._layers import (
    _experiment_info,
    _provenance,
    _seeded,
    detection_settings,
    resolve_settings,
    settings_path,
)
from aeproc.pipeline._results import Results
from aeproc.pipeline._steps import (
    _BAR,
    _detect,
    _jumps,
    _spectra,
    _stacks,
    _stats,
    _Ticks,
    _traces,
    check_catalogs,
    progress_bar,
    progress_units,
)

STEPS = ("detect", "spectra", "jumps", "stacks", "stats")


#: The seed of :func:`process` when none is given (a run is always reproducible).
DEFAULT_SEED = 0


def _open(source: Any) -> tuple[Any, Stream | None, list[Path]]:
    """(experiment or None, stream or None, inputs) from an Experiment, a TOML path or a Stream.

    The experiment is loaded and validated but its recording not yet read (settings are
    checked before any data are read).
    """
    from obspy import Stream

    if isinstance(source, Stream):
        return None, source.copy(), []
    toml = None
    if isinstance(source, (str, os.PathLike)):
        from aeproc.io.experiment import Experiment

        toml = Path(source)
        source = Experiment.load(toml)
    if not hasattr(source, "read_stream"):
        raise AeprocError(
            f"process() needs an Experiment, an experiment TOML path or a Stream, got "
            f"{type(source).__name__}"
        )
    files = ([toml] if toml else []) + [Path(ch.file) for ch in source.channels]
    return source, None, list(dict.fromkeys(f.resolve() for f in files))


def check_outputs(source: Any, *outputs: str | os.PathLike[str], what: str = "output") -> None:
    """Refuse outputs that are inputs of ``source`` and probe their folders, before any work.

    ``source`` as :func:`process` takes it (or a :class:`Results`, whose recorded inputs
    count): an output may be neither the experiment file nor a file it references
    (:func:`aeproc.core.outputs.check_output`).
    """
    from obspy import Stream

    if isinstance(source, Results):
        inputs = [Path(i["path"]) for i in source.provenance.get("inputs", [])]
    elif source is None or isinstance(source, Stream):
        inputs = []
    else:
        inputs = _open(source)[2]
    for out in outputs:
        check_output(out, inputs=inputs, what=what)


def process(
    source: Any,
    settings: Processing | str | os.PathLike[str] | None = None,
    *,
    steps: Collection[str] | None = None,
    rng: np.random.Generator | int | None = DEFAULT_SEED,
    progress: Any = False,
    calibration_N_per_V: float | None = None,
    shear_area_m2: float | None = None,
    displacement_rate_m_per_s: float | None = None,
    command_line: Sequence[str] | None = None,
    catalogs: Mapping[str, pd.DataFrame] | None = None,
    **options: Any,
) -> Results:
    """Process one experiment: detection, spectra, jumps, stacks, statistics, provenance.

    Parameters
    ----------
    source : Experiment, path or Stream
        An :class:`aeproc.io.experiment.Experiment`, the path of its TOML, or a
        Stream whose traces carry ``stats.aeproc.role``.
    settings : aeproc.settings.Processing or path, optional
        Detection and spectra per role, jumps, stacks and statistics
        (:mod:`aeproc.settings.processing`). Default: ``Processing()`` (both roles at 6
        robust noise sigmas, LF with a 1 ms hit definition time) under the experiment
        file's ``[processing]`` table. A settings file (TOML with a ``[processing]``
        table, e.g. one :meth:`Results.settings_toml` wrote) is merged over those key by
        key; a ``Processing`` object replaces them (:func:`resolve_settings`).
    steps : collection of str, optional
        Subset of ``("detect", "spectra", "jumps", "stacks", "stats")`` to run
        (default all; later steps need earlier ones).
    rng : numpy.random.Generator or int or None
        Randomness of the bootstrap, null stacks and coincidence simulation: a seed
        (default :data:`DEFAULT_SEED`), a Generator (its starting state is recorded), or
        None (a fresh seed, recorded). ``Results.seed`` and the report give it back.
    progress : bool or tqdm-like
        Show a progress bar over the sub-steps (:data:`SUBSTEPS`: detection, spectra and
        statistics per role, jumps, each stack and the coincidence) and the realisations
        inside them (bootstrap resamples, null stacks, goodness-of-fit bootstraps:
        :func:`progress_units`). An object with ``update(n)`` and a writable ``total``
        (a bar of an outer call, :func:`progress_bar`) is advanced instead of a new bar.
        The results do not depend on it.
    calibration_N_per_V, shear_area_m2, displacement_rate_m_per_s : float, optional
        Override (or supply, for a Stream) the experiment's values.
    command_line : sequence of str, optional
        The command that ran this, recorded in the provenance (default ``sys.argv``).
    catalogs : mapping of role to DataFrame, optional
        Catalogs computed elsewhere (e.g. detected in parallel blocks), per role (``"lf"``,
        ``"hf"``): a role given here is not detected; its catalog is used as is (not
        copied) by every later step and is ``Results.catalogs[role]``. It needs the
        columns of the steps run (:data:`aeproc.pipeline.CATALOG_COLUMNS`; ``onset_ns``
        always) and its ``trace_id`` values must be traces of that role in the recording.
        ``Results.settings["catalogs_supplied"]`` and ``Results.provenance
        ["catalogs_supplied"]`` record each one (rows, its ``attrs["inputs"]``), and the
        thresholds come from its ``attrs["traces"]``. Used even when ``"detect"`` is not in
        ``steps``. Checked (roles, columns, dtypes) before any data are read.
    **options
        Flat settings over ``settings`` (:meth:`aeproc.settings.Processing.with_options`):
        ``min_drop_Pa=42.0``, ``n_boot=200``, ``detect_options={"hf": {"threshold_V":
        0.01}}`` (``None`` as the role: every role), ``threshold_sigma=5``, ``hdt_s=…``
        (every role) and so on.

    Returns
    -------
    Results
        ``Results.settings["processing"]`` holds the effective settings as TOML tables
        (``Processing.from_dict`` gives the same object back), ``["seed"]`` the seed and
        ``["thresholds_V"]`` the threshold each trace used.
    """
    steps = set(STEPS if steps is None else steps)
    for s in steps:
        choice("step", s, STEPS)
    Processing().with_options(**options)  # bad options fail before any file is read
    supplied = check_catalogs(catalogs, steps)
    rng, seed, rng_info = _seeded(rng)
    exp, stream, inputs = _open(source)
    cfg = resolve_settings(exp, settings, **options)
    # the flat view (as the keywords read) and the TOML tables that rebuild the object
    run_settings: dict[str, Any] = {**cfg.options(), "processing": cfg.to_dict(),
                                    "steps": sorted(steps), "seed": seed}
    if stream is None:
        stream = exp.read_stream()
    info = _experiment_info(exp, displacement_rate_m_per_s=displacement_rate_m_per_s,
                            shear_area_m2=shear_area_m2)
    res = Results(name=str(info.get("name", "experiment")), experiment=info,
                  settings=run_settings)
    res.provenance = _provenance(inputs, run_settings)
    res.provenance.update(seed=seed, **rng_info, command_line=list(
        sys.argv if command_line is None else command_line))
    rate = info.get("displacement_rate_m_per_s")
    by_role = {r: _traces(stream, r) for r in ("force", *ROLES)}
    for role, trs in by_role.items():
        if trs:
            res.spans_ns[role] = (min(int(t.stats.starttime.ns) for t in trs),
                                  max(int(t.stats.endtime.ns) for t in trs))
    work = [
        ("detect", lambda: _detect(res, by_role, cfg.detection, supplied=supplied)),
        ("spectra", lambda: _spectra(res, by_role, cfg.spectra)),
        ("jumps", lambda: _jumps(res, by_role["force"], cfg.jumps,
                                 calibration_N_per_V=calibration_N_per_V,
                                 area=info.get("shear_area_m2"), rate=rate)),
        ("stacks", lambda: _stacks(res, by_role, cfg.stacks, rate=rate, rng=rng)),
        ("stats", lambda: _stats(res, cfg.statistics, rng=rng)),
    ]
    if supplied and "detect" not in steps:  # handed-in catalogs serve the later steps
        _detect(res, by_role, cfg.detection, supplied=supplied, detect=False)
    units = progress_units(cfg)
    with progress_bar(progress, desc=res.name, total=sum(units[n] for n in steps)) as bar:
        ticks = _Ticks(bar)
        token = _BAR.set(ticks if bar is not None else None)
        try:
            for name, step in work:
                if name in steps:
                    step()
                    ticks.up_to(ticks.planned(units[name]))  # skipped parts count too
        finally:
            _BAR.reset(token)
    return res


def stack_experiment(source: Any, out: str | os.PathLike[str], **process_kw: Any) -> Results:
    """Run the steps the stacks need and write them (:func:`aeproc.analysis.stacking.save_stacks`).

    ``.h5``/``.hdf5`` or ``.csv`` by extension, written atomically, with the run's settings
    beside them (:func:`settings_path`, :meth:`Results.settings_toml`: given back as
    ``settings=`` with the same seed they reproduce the stacks). Raises
    :class:`~aeproc.core.errors.AeprocError` with the reasons when no stack could be computed
    (the other skipped steps are in the returned ``Results.skipped``).
    """
    from aeproc.analysis.stacking import save_stacks

    choice("stack file extension", Path(out).suffix.lower(), (".h5", ".hdf5", ".csv"))
    check_outputs(source, out, settings_path(out), what="stack file")
    res = process(source, steps=("detect", "jumps", "stacks"), **process_kw)
    if not res.stacks:
        why = "; ".join(f"{k}: {v}" for k, v in sorted(res.skipped.items()))
        raise AeprocError(f"no stack could be computed ({why})")
    save_stacks(res.stacks, out)
    with atomic_path(settings_path(out)) as tmp:
        tmp.write_text(res.settings_toml(), encoding="utf-8")
    return res


def detect_recordings(inputs: Sequence[str | os.PathLike[str]], output: str | os.PathLike[str],
                      *, settings: str | os.PathLike[str] | None = None,
                      roles: Sequence[str] | None = ("hf",),
                      sampling_rate_Hz: float | None = None, **detect_kw: Any) -> pd.DataFrame:
    """``aeproc detect``: the settings of :func:`detection_settings`, then
    :func:`aeproc.detection.detector.detect_files` (catalog written atomically).

    ``inputs`` is one experiment ``.toml`` (its ``[processing]`` table is used) or
    recording files; ``sampling_rate_Hz`` is the rate of files that store none (CSV,
    ``.npy``). ``detect_kw`` are flat Detection options and the other keywords of
    ``detect_files`` (``displacement_rate_m_per_s``, ``chunk_samples``, ``progress``).
    """
    from aeproc.detection.detector import detect_files

    flat = {k: detect_kw.pop(k) for k in list(detect_kw) if k in Detection.option_names()}
    Detection().with_options(**flat)  # bad options fail before any file is read
    paths = [Path(p) for p in inputs]
    exp = None
    if len(paths) == 1 and paths[0].suffix.lower() == ".toml":
        from aeproc.io.experiment import Experiment

        exp = Experiment.load(paths[0])
    det = detection_settings(exp, settings, roles=roles, **flat)
    if sampling_rate_Hz is not None:
        detect_kw["sampling_rate_Hz"] = sampling_rate_Hz
    return detect_files(paths, det, output=output, roles=roles, **detect_kw)

