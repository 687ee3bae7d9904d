"""Detection: recording → hit windows → features → the hit catalog.

Holds
    :mod:`~aeproc.detection.blocks` (block reading and bounds for long records),
    :mod:`~aeproc.detection.hits` (constant-threshold AE hits: HDT, PDT, HLT, maximum
    duration; array layer), :mod:`~aeproc.detection.stalta` (ObsPy's STA/LTA, compiled, in blocks),
    :mod:`~aeproc.detection.aic` (AIC onset refinement),
    :mod:`~aeproc.detection.features` (per-hit features),
    :mod:`~aeproc.detection.catalog` (columns, persistence, event grouping) and
    :mod:`~aeproc.detection.detector` (the Stream layer: :func:`detect`, :func:`detect_files`).

May import: aeproc.settings, aeproc.io, aeproc.core, models
"""
