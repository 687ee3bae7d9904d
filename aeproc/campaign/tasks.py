"""One campaign task: one experiment processed into its folder, keyed by its inputs.

The key of a task (:func:`task_key`) is the SHA-256 of: the experiment file's content
(SHA-256), each recording's size and modification time (``st_mtime_ns``), the effective
settings (:meth:`aeproc.settings.Processing.to_dict`), the seed, whether a report is
written, and the aeproc version. Recordings are keyed by size and time, not by content,
because a campaign's recordings are terabytes: hashing them all on every re-run would cost
as much I/O as processing them, while a changed recording changes its size or time
(as ``make`` and ``rsync`` assume). The experiment file is small, so its content counts:
touching it without a change redoes nothing. The full SHA-256 of every input is still
recorded in each experiment's provenance by :func:`aeproc.pipeline.process`.

:func:`run_task` (what a Dask worker runs) writes, into ``OUT/experiments/<name>/``, each
file atomically: ``catalog_lf.parquet``, ``catalog_hf.parquet``, ``stacks.h5``,
``settings.toml``, ``report.html``, ``summary.json``; and the experiment's partition of
the campaign catalog ``OUT/catalog/experiment=<name>/part-0.parquet``; and LAST, atomically,
``manifest.json`` holding the key and the files. An experiment is done when its manifest
holds the current key and every file it lists exists (:func:`is_done`); a task starts by
removing its old manifest and partition, so a killed task is never mistaken for done.

**Long records across the cluster.** With :attr:`TaskSpec.split_min_s` set (the engine sets
it from the campaign's ``split`` keys), each AE role recorded as one gap-free trace at
least that long is detected first with :func:`aeproc.campaign.split.detect_split` on the
task's own cluster (``distributed.worker_client``: the task leaves its worker thread while
the blocks run on every worker), with the experiment's effective detection settings, and
the catalog is handed to :func:`aeproc.pipeline.process` (``catalogs=``), which then does
not detect that role. The catalog is the one ``process`` would detect, bit for bit, so the
outputs are the same, and the run records that role's detection as ``process`` records its
own (:func:`record_split`: the settings used and the thresholds, not "supplied by the
caller"), plus one comment line of ``settings.toml`` saying it was split. Not
split (detected by ``process`` as usual): several traces of one role, gaps, a noise track
(``noise_window_s``), a task run outside a Dask worker. The split is not part of the key:
it changes how, not what.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aeproc.core._util import atomic_path, sha256_file
from aeproc.core._version import __version__

__all__ = ["MANIFEST", "TaskSpec", "is_done", "partition_path", "record_split", "run_task",
           "split_catalogs", "task_key"]

MANIFEST = "manifest.json"
SUMMARY = "summary.json"


@dataclass(frozen=True)
class TaskSpec:
    """What a worker needs for one experiment (plain data: it travels to the worker).

    Attributes
    ----------
    name : str
    toml : str
        The experiment file.
    processing : dict
        The effective settings as TOML tables (``Processing.to_dict()``).
    seed : int
    out_dir : str
        The campaign's output folder ``OUT``.
    report : bool
        Write the experiment's HTML report.
    key : str
        :func:`task_key` of the inputs and settings.
    fields : dict
        The experiment's fields (for its summary row).
    split_min_s : float or None
        AE records at least this long are detected across the cluster (module docstring);
        None: never.
    split_block_s : float
        Their nominal block length (s).
    """

    name: str
    toml: str
    processing: dict[str, Any]
    seed: int
    out_dir: str
    report: bool
    key: str
    fields: dict[str, Any]
    split_min_s: float | None = None
    split_block_s: float = 10.0

    @property
    def folder(self) -> Path:
        """``OUT/experiments/<name>``."""
        return Path(self.out_dir) / "experiments" / self.name


def task_key(inputs: list[Path], processing: dict[str, Any], *, seed: int,
             report: bool) -> str:
    """The hex SHA-256 keying a task's outputs (see the module docstring).

    ``inputs[0]`` is the experiment file (hashed by content), the rest its recordings
    (by size and ``st_mtime_ns``).
    """
    toml, *recordings = inputs
    doc = {
        "experiment_sha256": sha256_file(toml),
        "recordings": [[str(p), p.stat().st_size, p.stat().st_mtime_ns] for p in recordings],
        "processing": processing,
        "seed": seed,
        "report": report,
        "aeproc_version": __version__,
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def partition_path(out_dir: str | Path, name: str) -> Path:
    """``OUT/catalog/experiment=<name>/part-0.parquet``."""
    return Path(out_dir) / "catalog" / f"experiment={name}" / "part-0.parquet"


def is_done(spec: TaskSpec) -> bool:
    """Whether the experiment's manifest holds ``spec.key`` and all its files exist."""
    try:
        man = json.loads((spec.folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    files = man.get("files", [])
    return man.get("key") == spec.key and all((Path(spec.out_dir) / f).is_file() for f in files)


def read_summary(spec: TaskSpec) -> dict[str, Any]:
    """The summary row a done task wrote."""
    return json.loads((spec.folder / SUMMARY).read_text(encoding="utf-8"))


def run_task(spec: TaskSpec) -> dict[str, Any]:
    """Process one experiment into its folder (what a worker runs); never raises.

    Returns
    -------
    dict
        ``name``, ``status`` (``"ran"`` or ``"failed"``) and ``reason`` (the one-line
        error of a failed experiment, else ``""``).
    """
    try:
        _run(spec)
    except Exception as exc:  # one experiment's failure is its own, reported, not raised
        line = (str(exc).strip().splitlines() or [""])[0]
        return {"name": spec.name, "status": "failed", "reason": f"{type(exc).__name__}: {line}"}
    return {"name": spec.name, "status": "ran", "reason": ""}


def _run(spec: TaskSpec) -> None:
    from aeproc.campaign.summary import summary_row, write_partition
    from aeproc.detection import catalog
    from aeproc.pipeline import process
    from aeproc.settings import Processing

    folder, out = spec.folder, Path(spec.out_dir)
    for stale in (folder / MANIFEST, partition_path(out, spec.name)):
        with contextlib.suppress(FileNotFoundError):
            stale.unlink()
    cfg = Processing.from_dict(spec.processing, where=f"{spec.name}: [processing]")
    cats, detection = _split(spec, cfg)
    res = process(spec.toml, settings=cfg, rng=spec.seed,
                  command_line=["aeproc campaign", spec.toml], catalogs=cats or None)
    for role in cats:
        record_split(res, role, detection[role], block_s=spec.split_block_s)
    written: list[Path] = []
    for role, cat in sorted(res.catalogs.items()):
        written.append(catalog.save(cat, folder / f"catalog_{role}.parquet"))
    if res.stacks:
        from aeproc.analysis.stacking import save_stacks

        written.append(save_stacks(res.stacks, folder / "stacks.h5"))
    with atomic_path(folder / "settings.toml") as tmp:
        tmp.write_text(res.settings_toml(), encoding="utf-8")
    written.append(folder / "settings.toml")
    if spec.report:
        from aeproc.reporting.report import report

        written.append(report(res, folder / "report.html"))
    row = summary_row(res, spec.fields)
    with atomic_path(folder / SUMMARY) as tmp:
        tmp.write_text(json.dumps(row, indent=1, allow_nan=True), encoding="utf-8")
    written.append(folder / SUMMARY)
    part = write_partition(res.catalogs, partition_path(out, spec.name), key=spec.key)
    if part is not None:
        written.append(part)
    man = {"key": spec.key, "name": spec.name, "experiment": spec.toml,
           "files": [p.relative_to(out).as_posix() for p in written],
           "aeproc_version": __version__}
    with atomic_path(folder / MANIFEST) as tmp:  # last: marks the experiment done
        tmp.write_text(json.dumps(man, indent=1), encoding="utf-8")


def split_catalogs(spec: TaskSpec, cfg: Any) -> dict[str, Any]:
    """The catalogs of the experiment's long AE records, detected across the cluster.

    ``cfg`` is the experiment's :class:`~aeproc.settings.Processing`. Returns role ->
    catalog for every role split (module docstring); empty when none is (``split_min_s``
    None, short records, not on a Dask worker).
    """
    return _split(spec, cfg)[0]


def _split(spec: TaskSpec, cfg: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """:func:`split_catalogs`, and the effective detection settings of every role."""
    if spec.split_min_s is None:
        return {}, {}
    try:
        from distributed import get_worker, worker_client

        get_worker()
    except (ImportError, ValueError):  # not on a Dask worker: process detects as usual
        return {}, {}
    import numpy as np

    from aeproc.campaign.split import detect_split
    from aeproc.io.experiment import Experiment
    from aeproc.pipeline import resolve_settings
    from aeproc.settings.processing import ROLES

    exp = Experiment.load(spec.toml)
    stream = exp.read_stream()
    detection = resolve_settings(exp, settings=cfg).detection
    out: dict[str, Any] = {}
    for role in ROLES:
        trs = [t for t in stream if (t.stats.get("aeproc") or {}).get("role") == role]
        if (len(trs) != 1 or isinstance(trs[0].data, np.ma.MaskedArray)
                or detection[role].hits.noise_window_s is not None):
            continue
        tr = trs[0]
        if tr.stats.npts / tr.stats.sampling_rate < max(spec.split_min_s,
                                                        2 * spec.split_block_s):
            continue
        with worker_client() as client:  # the task leaves its thread: blocks on every worker
            out[role] = detect_split(tr, detection[role], scheduler=client,
                                     block_s=spec.split_block_s, roles=(role,),
                                     displacement_rate_m_per_s=exp.displacement_rate_m_per_s)
    return out, detection


def record_split(res: Any, role: str, settings: Any, *, block_s: float) -> None:
    """Record the detection of ``role``, split across the cluster, as
    :func:`aeproc.pipeline.process` records a detection of its own.

    ``process`` took the catalog as handed in (``catalogs=``) and recorded it as supplied
    by the caller. It is the catalog ``process`` would have detected with ``settings``
    (the role's effective :class:`~aeproc.settings.Detection`), bit for bit, so the
    supplied record goes and the settings used take its place
    (``res.settings["detect_used"][role]``: the options and the threshold, as a detection
    of ``process`` gives them); ``res.settings`` and ``res.provenance`` say where it ran
    (``"detected_split"``: the engine and the nominal block length), which
    :meth:`~aeproc.pipeline.Results.settings_toml` writes as one comment line.
    """
    for where in (res.settings, res.provenance):
        supplied = where.get("catalogs_supplied")
        if isinstance(supplied, dict):
            supplied.pop(role, None)
            if not supplied:
                del where["catalogs_supplied"]
        where.setdefault("detected_split", {})[role] = {
            "engine": "aeproc.campaign.split.detect_split", "block_s": float(block_s)}
    used = res.settings.get("detect_used", {}).get(role) or {}
    res.settings.setdefault("detect_used", {})[role] = {
        **settings.options(), "threshold_V": used.get("threshold_V")}
