"""aeproc: acoustic emission in sheared granular materials, built on ObsPy.

Public faces (imported lazily, so ``import aeproc`` stays cheap):

- :func:`aeproc.read` — any supported recording → :class:`obspy.Stream`
- :func:`aeproc.detect` — Stream → hit catalog (:class:`pandas.DataFrame`)
- :func:`aeproc.synth` — scene → synthetic Stream + truth catalog
- :func:`aeproc.report` — experiment → self-contained HTML report
"""

from __future__ import annotations

import importlib
from typing import Any

from aeproc._version import __version__

_LAZY = {
    "read": ("aeproc.io", "read"),
    "detect": ("aeproc.detect", "detect"),
    "synth": ("aeproc.synth", "synth"),
    "report": ("aeproc.report", "report"),
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'aeproc' has no attribute {name!r}") from None
    return getattr(importlib.import_module(module), attr)
