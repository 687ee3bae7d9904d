"""One call from a recorded (or synthetic) experiment to everything the report shows.

:func:`process` reads the recording, detects hits per channel role (``lf``,
``hf``), measures them, computes average spectra with peaks, finds stress jumps
in the force trace, stacks stress, LF/HF activity and the HF RMS envelope around
the jumps, tests the pre-jump HF activity against a null stack, computes the
Sect. 4.2.3 coincidence of LF events with jumps and the energy statistics, and
records provenance (input files with SHA-256, settings, seed, command line, aeproc
version).

Settings come in layers, each overriding the one before, key by key:
:class:`aeproc.settings.Processing` defaults < the experiment file's ``[processing]``
table < a settings file (``settings="run.toml"``, ``--settings``) < keyword arguments
(command-line options). :func:`resolve_settings` applies them; :meth:`Results.settings_toml`
writes the effective settings as a settings file that, given back with the same seed,
reproduces a run exactly.

A step that cannot be computed from these data (no force channel, no jumps,
an empty catalog, a force trace without calibration, a window longer than the
record) does not fail the run: its reason goes to :attr:`Results.skipped`, and
everything that does not depend on it is still computed.

The room is a package: :mod:`~aeproc.pipeline._run` (the entry points),
:mod:`~aeproc.pipeline._steps` (the steps and their progress units),
:mod:`~aeproc.pipeline._layers` (settings layers, seed and provenance),
:mod:`~aeproc.pipeline._catalogs` (:class:`Catalogs`, the catalogs of a run in temporary files,
a few columns in memory) and :mod:`~aeproc.pipeline._results` (:class:`Results`); everything
public is imported here.

May import: aeproc.analysis, aeproc.detection, aeproc.settings, aeproc.io, aeproc.core, models
"""

from aeproc.pipeline._catalogs import Catalogs
from aeproc.pipeline._layers import (
    detection_settings,
    read_settings_file,
    resolve_settings,
    settings_path,
)
from aeproc.pipeline._results import Results
from aeproc.pipeline._run import (
    DEFAULT_SEED,
    STEPS,
    check_outputs,
    detect_recordings,
    process,
    stack_experiment,
)
from aeproc.pipeline._steps import (
    CATALOG_COLUMNS,
    SUBSTEPS,
    energy_statistics,
    progress_bar,
    progress_units,
    rms_envelope,
)

__all__ = [
    "CATALOG_COLUMNS",
    "DEFAULT_SEED",
    "STEPS",
    "SUBSTEPS",
    "Catalogs",
    "Results",
    "check_outputs",
    "detect_recordings",
    "detection_settings",
    "energy_statistics",
    "process",
    "progress_bar",
    "progress_units",
    "read_settings_file",
    "resolve_settings",
    "rms_envelope",
    "settings_path",
    "stack_experiment",
]
