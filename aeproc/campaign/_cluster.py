"""The Dask cluster a campaign, an ensemble or a split detection runs on.

One place for "which cluster": :func:`client_of` gives the client of an existing cluster
(an address, Dask's configuration or a ``distributed.Client``) or of an embedded local
cluster; :func:`check_cluster_options` checks the two options first. The engine, the
ensembles and :func:`aeproc.campaign.split.detect_split` use it, so none of them imports
another to reach it.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from typing import Any

from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError

__all__ = ["check_cluster_options", "client_of"]

log = get_logger(__name__)


@contextlib.contextmanager
def client_of(scheduler: Any, workers: int | None) -> Iterator[Any]:
    """The Dask client of ``scheduler``: a ``distributed.Client`` as is, an address (or
    ``"config"``: Dask's ``scheduler-address``) connected to, or ``None``: an embedded
    ``LocalCluster`` of ``workers`` (default: the cores) single-threaded worker processes,
    closed on exit."""
    from distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        yield scheduler
        return
    if scheduler is not None:
        if workers is not None:
            log.warning("workers = %d ignored: the cluster at %s has its own", workers, scheduler)
        if scheduler == "config":
            import dask.config

            scheduler = dask.config.get("scheduler-address", None)
            if not scheduler:
                raise AeprocError("scheduler = 'config' but Dask's configuration sets no "
                                  "scheduler-address (DASK_SCHEDULER_ADDRESS or a dask "
                                  "config file); give the address instead")
        with Client(scheduler) as client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        yield client


def check_cluster_options(scheduler: Any, workers: int | None) -> None:
    """One-line errors for a bad ``workers`` or ``scheduler``, before any work starts."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise AeprocError(f"workers = {workers!r}: must be an integer ≥ 1")
    if scheduler is None or (isinstance(scheduler, str) and scheduler):
        return
    if type(scheduler).__name__ != "Client":  # a distributed.Client (not imported for this)
        raise AeprocError(f"scheduler = {scheduler!r}: must be an address such as "
                          "'tcp://host:8786', 'config' or a distributed.Client")
