"""Campaigns: many experiments processed as one unit of work on Dask, resumable.

A campaign file (``campaign.toml``, :mod:`~aeproc.campaign.config`) lists experiment files
(paths or globs), shared ``[processing]`` settings and per-experiment overrides;
:func:`aeproc.campaign.engine.run_campaign` runs one :func:`aeproc.pipeline.process` task
per experiment on a ``dask.distributed`` cluster (an embedded local one by default),
skipping experiments whose outputs are done for the same inputs and settings
(:mod:`~aeproc.campaign.tasks`), and writes the campaign catalog, the summary table and the
campaign report (:mod:`~aeproc.campaign.summary`). See docs/campaigns.md.

May import: aeproc.reporting, aeproc.pipeline, aeproc.synthesis, aeproc.analysis, aeproc.detection,
aeproc.settings, aeproc.io, aeproc.core, models
"""
