"""One embedded Dask cluster for the campaign, ensemble and split tests (per test process).

Two worker processes, one thread each, as the engine's default cluster on this machine; no
dashboard. Started once per session: a cluster start costs seconds, and the tests do not
depend on one another's tasks (each writes to its own tmp_path).
"""

from __future__ import annotations

import logging

import pytest


@pytest.fixture(scope="session")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as c:
        yield c
