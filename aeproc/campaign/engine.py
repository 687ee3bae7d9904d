"""Running a campaign on dask.distributed: one task per experiment, resumable.

:func:`run_campaign` validates the campaign (:meth:`aeproc.campaign.config.Campaign.load`)
and its output folder before any work, skips the experiments that are done for the same
inputs and settings (:func:`aeproc.campaign.tasks.is_done`), submits one
:func:`aeproc.campaign.tasks.run_task` per other experiment to a Dask cluster, and writes
the summary table and the campaign report at the end (:mod:`aeproc.campaign.summary`).

The cluster: by default an embedded ``distributed.LocalCluster`` (worker processes, one
thread each, as many as cores or ``workers``; no dashboard; quiet logs), closed at the end;
``scheduler="tcp://host:8786"`` uses an existing cluster (or Dask's configuration, with
``scheduler="config"``: whatever ``distributed.Client()`` connects to); a
``distributed.Client`` is used as is (and left open).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aeproc.campaign._cluster import check_cluster_options, client_of
from aeproc.campaign.config import Campaign
from aeproc.campaign.tasks import TaskSpec, is_done, read_summary, run_task, task_key
from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError
from aeproc.core.outputs import check_output

__all__ = ["CampaignResult", "run_campaign"]

log = get_logger(__name__)


@dataclass
class CampaignResult:
    """What a campaign run did.

    Attributes
    ----------
    name : str
    out_dir : pathlib.Path
    ran, skipped : list of str
        Experiments processed now, and those already done for the same key.
    failed : dict name -> str
        Experiments that failed, with the one-line reason.
    summary : pandas.DataFrame
        One row per done experiment (``OUT/summary.csv``).
    files : dict
        ``summary_csv``, ``summary_parquet``, ``report``, ``catalog`` (the partitioned
        folder).
    """

    name: str
    out_dir: Path
    ran: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    summary: Any = None
    files: dict[str, Path] = field(default_factory=dict)

    def text(self) -> str:
        """The end summary: ran / skipped / failed (with the reasons)."""
        return summary_text("campaign", self)


def summary_text(kind: str, result: Any, *, key_chars: int | None = None) -> str:
    """The end summary of a campaign or an ensemble: ran / skipped / failed, with reasons.

    ``result`` has ``name``, ``out_dir``, ``ran``, ``skipped`` and ``failed`` (key -> one-line
    reason); ``key_chars`` shortens long keys (an ensemble's run hashes) in the list.
    """
    r = result
    lines = [f"{kind} {r.name}: {len(r.ran)} ran, {len(r.skipped)} skipped (done), "
             f"{len(r.failed)} failed -> {r.out_dir}"]
    lines += [f"  failed: {k[:key_chars]}: {v}" for k, v in sorted(r.failed.items())]
    return "\n".join(lines)


def _specs(c: Campaign, out: Path) -> list[TaskSpec]:
    specs = []
    for e in c.experiments:
        tables = e.processing.to_dict()
        key = task_key(list(e.inputs), tables, seed=c.seed, report=c.experiment_reports)
        specs.append(TaskSpec(name=e.name, toml=str(e.toml), processing=tables, seed=c.seed,
                              out_dir=str(out), report=c.experiment_reports, key=key,
                              fields=dict(e.fields)))
    return specs


def run_campaign(campaign: Campaign | str | os.PathLike[str], out_dir: str | os.PathLike[str],
                 *, scheduler: Any = None, workers: int | None = None,
                 progress: bool | None = None) -> CampaignResult:
    """Process every experiment of a campaign on Dask; skip the done ones.

    Parameters
    ----------
    campaign : Campaign or path
        A :class:`~aeproc.campaign.config.Campaign` or its ``campaign.toml``.
    out_dir : path
        ``OUT``: ``experiments/<name>/`` per experiment, ``catalog/experiment=<name>/
        part-0.parquet``, ``summary.csv``, ``summary.parquet``, ``campaign.html``.
    scheduler : None, str or distributed.Client
        None: an embedded local cluster; an address (or ``"config"``); a Client.
    workers : int, optional
        Worker processes of the embedded cluster (default: the number of cores).
    progress : bool or None
        A tqdm bar over the experiments; None (default): only when stderr is a terminal.

    Returns
    -------
    CampaignResult
        One experiment's failure is in ``failed`` with its reason; the others finish.
    """
    check_cluster_options(scheduler, workers)
    c = campaign if isinstance(campaign, Campaign) else Campaign.load(campaign)
    out = Path(out_dir)
    check_output(out, inputs=c.inputs(), what="campaign output folder", folder=True)
    inside = [p for p in c.inputs() if out.resolve() in p.resolve().parents]
    if inside:
        raise AeprocError(f"campaign output folder {str(out)!r} holds an input of the campaign "
                          f"({str(inside[0])!r}); choose another output folder")
    specs = _specs(c, out.resolve())  # absolute: the workers may run elsewhere
    result = CampaignResult(name=c.name, out_dir=out)
    todo = []
    for s in specs:
        (result.skipped if is_done(s) else todo).append(s)
    result.skipped = [s.name for s in result.skipped]
    if todo:
        _submit(todo, scheduler, workers, result, progress=progress, desc=c.name,
                split=(c.split_min_s, c.split_block_s) if c.split else None)
    _finish(c, specs, result)
    return result


def _split_specs(todo: list[TaskSpec], split: tuple[float, float] | None,
                 n_workers: int) -> list[TaskSpec]:
    """The tasks with their splitting threshold: records of ``split_min_s`` or more, or of
    two blocks or more when fewer experiments than workers run (the cores would idle)."""
    from dataclasses import replace

    if split is None:
        return todo
    min_s, block_s = split
    if len(todo) < n_workers:
        min_s = min(min_s, 2 * block_s)
    return [replace(s, split_min_s=min_s, split_block_s=block_s) for s in todo]


def _submit(todo: list[TaskSpec], scheduler: Any, workers: int | None, result: CampaignResult,
            *, progress: bool | None, desc: str,
            split: tuple[float, float] | None = None) -> None:
    from distributed import as_completed
    from tqdm.auto import tqdm

    show = sys.stderr.isatty() if progress is None else bool(progress)
    with client_of(scheduler, workers) as client, \
            tqdm(total=len(todo), desc=desc, unit="experiment", disable=not show) as bar:
        todo = _split_specs(todo, split, len(client.scheduler_info().get("workers", {})))
        futures = {client.submit(run_task, s, key=f"aeproc-campaign-{s.name}-{s.key[:16]}",
                                 pure=False): s for s in todo}
        for fut in as_completed(futures):
            name = futures[fut].name
            if fut.status == "error":  # the worker died (run_task itself never raises)
                exc = fut.exception()
                result.failed[name] = f"{type(exc).__name__}: {exc}".splitlines()[0]
            else:
                out = fut.result()
                if out["status"] == "ran":
                    result.ran.append(name)
                else:
                    result.failed[name] = out["reason"]
            bar.update(1)
            bar.set_postfix_str(name, refresh=False)


def _finish(c: Campaign, specs: list[TaskSpec], result: CampaignResult) -> None:
    from aeproc.campaign.summary import campaign_report, write_summary

    order = {s.name: i for i, s in enumerate(specs)}
    result.ran.sort(key=order.get)
    rows = [read_summary(s) for s in specs if s.name not in result.failed and is_done(s)]
    import pandas as pd

    result.summary = pd.DataFrame(rows)
    csv, parquet = write_summary(rows, result.out_dir)
    html = campaign_report(rows, result.out_dir / "campaign.html", name=c.name,
                           x_field=c.x_field, failed=result.failed)
    result.files = {"summary_csv": csv, "summary_parquet": parquet, "report": html,
                    "catalog": result.out_dir / "catalog"}
    log.info(result.text())
