"""Settings layers and provenance of a run: defaults < experiment < settings file < options.

:func:`resolve_settings` (the processing settings of ``report``/``process``),
:func:`detection_settings` (the one Detection of ``detect``), the seed and provenance records.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._toml import read_toml
from aeproc.core._util import sha256_file
from aeproc.core._version import __version__
from aeproc.core.errors import AeprocError
from aeproc.settings import Detection, Processing
from aeproc.settings.processing import ROLES

if TYPE_CHECKING:  # pragma: no cover

    pass


def read_settings_file(path: str | os.PathLike[str], *,
                       allowed: Sequence[str] = ("processing",)) -> dict[str, Any]:
    """The tables of a settings file (TOML), checked to be only the ``allowed`` ones.

    A settings file holds a ``[processing]`` table (the layout of
    :meth:`aeproc.settings.Processing.to_dict`, as :meth:`Results.settings_toml` writes it);
    comments are free. Raises :class:`~aeproc.core.errors.AeprocError` naming the file.
    """
    p = Path(path)
    doc = read_toml(p, what="settings")
    unknown = sorted(set(doc) - set(allowed))
    if unknown:
        raise AeprocError(f"{p}: unknown table/key {unknown[0]!r} in a settings file; "
                          f"allowed: {', '.join(allowed)}")
    if tuple(allowed) == ("processing",) and "processing" not in doc:
        raise AeprocError(f"{p}: a settings file needs a [processing] table")
    return doc


def _where(exp: Any) -> str:
    return f"{exp.path if getattr(exp, 'path', None) else exp.name}: [processing]"


def resolve_settings(source: Any = None,
                     settings: Processing | str | os.PathLike[str] | None = None,
                     **options: Any) -> Processing:
    """The effective processing settings: defaults < experiment < settings file < options.

    Parameters
    ----------
    source : Experiment, path or None
        An :class:`aeproc.io.experiment.Experiment` (or its TOML path) whose
        ``[processing]`` table overrides the defaults; None or a Stream: no table.
    settings : Processing, path or None
        A :class:`~aeproc.settings.Processing` replaces the defaults and the experiment's
        table (it sets every field); a settings file's ``[processing]`` table
        (:func:`read_settings_file`) is merged key by key over them.
    **options
        Flat options over all of it (:meth:`aeproc.settings.Processing.with_options`).

    Returns
    -------
    Processing
        Every error names the file and the table it came from.
    """
    if isinstance(source, (str, os.PathLike)):
        from aeproc.io.experiment import Experiment

        source = Experiment.load(source, check_files=False)
    if isinstance(settings, Processing):
        cfg = settings
    else:
        cfg = Processing()
        table = getattr(source, "processing", None)
        if table:
            cfg = Processing.from_dict(table, where=_where(source))
        if settings is not None:
            doc = read_settings_file(settings)
            cfg = Processing.from_dict(doc["processing"], where=f"{settings}: [processing]",
                                       base=cfg)
    return cfg.with_options(**options)


#: Top-level keys of a detect settings file without a ``[processing]`` table: a Detection.
_DETECTION_KEYS = ("method", "hits", "stalta", "picking", "features", "event_window_s")


def detection_settings(source: Any = None, settings: str | os.PathLike[str] | None = None, *,
                       roles: Sequence[str] | None = ("hf",), **options: Any) -> Detection:
    """The one Detection ``detect`` uses: defaults < experiment < settings file < options.

    When the experiment file or the settings file holds a ``[processing]`` table, the
    detection of the processed role (``[processing.detection.<role>]`` over the
    :class:`~aeproc.settings.Processing` defaults, as ``report`` uses it) is the base;
    otherwise the ``Detection()`` defaults. A settings file without a
    ``[processing]`` table is one Detection at its top level (``method``, ``[hits]``, …:
    the layout of a catalog's ``detection_settings``), merged over that base. ``options``
    (flat Detection options) come last. Several roles must end with the same settings.

    Raises
    ------
    AeprocError
        Naming the file and table of a bad value, or the roles whose settings differ.
    """
    if isinstance(source, (str, os.PathLike)):
        from aeproc.io.experiment import Experiment

        source = Experiment.load(source, check_files=False)
    names = tuple(ROLES if roles is None else [r for r in roles if r in ROLES]) or ("hf",)
    doc = {} if settings is None else read_settings_file(
        settings, allowed=("processing", *_DETECTION_KEYS))
    table = getattr(source, "processing", None)
    if table or "processing" in doc:
        cfg = Processing.from_dict(table, where=_where(source)) if table else Processing()
    else:
        cfg = Processing(detection={r: Detection() for r in ROLES})
    if "processing" in doc:
        cfg = Processing.from_dict(doc["processing"], where=f"{settings}: [processing]",
                                   base=cfg)
    elif doc:
        cfg = Processing.from_dict({"detection": dict.fromkeys(names, doc)},
                                   where=f"{settings}", base=cfg)
    found = {r: cfg.detection[r].with_options(**options) for r in names}
    if any(d != found[names[0]] for d in found.values()):
        raise AeprocError(
            f"roles {', '.join(names)} have different detection settings in the [processing] "
            "table (e.g. the LF hit definition time); detect one role at a time (--roles "
            f"{names[0]}) or run `aeproc report`")
    return found[names[0]]


def _seeded(rng: Any) -> tuple[np.random.Generator, int | None, dict[str, Any]]:
    """(Generator, seed, what to record) for ``rng``: a seed is always set and recorded.

    An int is the seed; None draws a fresh seed from the OS (recorded, so the run can be
    repeated); a Generator is used as is and its starting state recorded.
    """
    if isinstance(rng, np.random.Generator):
        return rng, None, {"rng": "numpy Generator passed in", "rng_state":
                           rng.bit_generator.state}
    seed = int(np.random.SeedSequence().entropy) if rng is None else rng
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise AeprocError(f"rng (seed) must be an int ≥ 0, a numpy Generator or None, got "
                          f"{rng!r}")
    return np.random.default_rng(int(seed)), int(seed), {"rng": "numpy.random.default_rng(seed)"}


def _provenance(inputs: list[Path], settings: dict[str, Any]) -> dict[str, Any]:
    from importlib.metadata import PackageNotFoundError, version

    deps = {}
    for dist in ("obspy", "numpy", "scipy", "pandas", "matplotlib", "h5py"):
        try:
            deps[dist] = version(dist)
        except PackageNotFoundError:
            deps[dist] = "not installed"
    return {
        "aeproc_version": __version__,
        "python": platform.python_version(),
        "dependencies": deps,
        "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "inputs": [
            {"path": str(p), "sha256": sha256_file(p) if p.is_file() else "missing",
             "bytes": p.stat().st_size if p.is_file() else 0}
            for p in inputs
        ],
        "settings": settings,
    }


def _experiment_info(exp: Any, **override: Any) -> dict[str, Any]:
    info: dict[str, Any] = {}
    for key in ("name", "normal_stress_Pa", "displacement_rate_m_per_s", "shear_area_m2"):
        v = getattr(exp, key, None) if exp is not None else None
        if override.get(key) is not None:
            v = override[key]
        if v is not None:
            info[key] = v
    return info


def settings_path(out: str | os.PathLike[str]) -> Path:
    """Where the settings of an output file go: ``stacks.h5`` -> ``stacks.settings.toml``."""
    p = Path(out)
    return p.with_name(f"{p.stem}.settings.toml")

