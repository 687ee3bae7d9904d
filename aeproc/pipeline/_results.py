"""The :class:`Results` of :func:`aeproc.pipeline.process`: what was computed and what was not."""

from __future__ import annotations

from collections.abc import MutableMapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from aeproc.core._version import __version__
from aeproc.pipeline._catalogs import Catalogs

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from obspy import Trace

    from aeproc.analysis.coincidence import Coincidence
    from aeproc.analysis.stacking import Significance, Stack


@dataclass
class Results:
    """Everything :func:`process` computed, and what it could not compute and why.

    Attributes
    ----------
    name : str
        Experiment name.
    experiment : dict
        Experiment parameters (normal stress, rate, area, ...) for the report.
    catalogs : Catalogs (mapping role -> DataFrame)
        Hit catalogs of the ``lf`` and ``hf`` channels (docs/design.md columns). A detected
        catalog lives in a temporary file until it is first asked for whole
        (``catalogs["hf"]``: loaded and kept); ``catalogs.columns(role)`` is the few columns
        the steps and the report use, ``catalogs.rows(role)`` the hit count and
        ``catalogs.path(role)`` the file, none of which loads the catalog
        (:class:`aeproc.pipeline.Catalogs`). A dict given here is wrapped.
    spans_ns : dict role -> (start_ns, end_ns)
        Record span of each role (``"force"`` included), int64 ns since the epoch.
    spectra : dict role -> AverageSpectrum
    peaks : dict role -> DataFrame
        Spectral peaks of the average spectrum.
    stress : Trace or None
        Shear stress in Pa.
    jumps : DataFrame or None
        Jump table of :func:`aeproc.analysis.jumps.find`.
    stacks : dict name -> Stack
        ``stress``, ``lf_counts``, ``lf_energy``, ``hf_counts``, ``hf_energy``, ``hf_rms``.
    significance : dict name -> Significance
        Pre-jump window of each activity stack against its null stack.
    coincidence : Coincidence or None
        LF events within the tolerance of a jump (Sect. 4.2.3).
    stats : dict role -> dict
        Energy statistics per role (whatever :mod:`aeproc.analysis.stats` returns, and a
        ``"summary"`` of the fits for the report).
    model : dict
        Optional model overlays for the report (Fig. 10 samples, Fig. 11 curves).
    settings : dict
        Every setting used.
    provenance : dict
        Inputs with SHA-256, aeproc and dependency versions, time of the run.
    skipped : dict step -> reason
        What could not be computed, and why.
    """

    name: str = "experiment"
    experiment: dict[str, Any] = field(default_factory=dict)
    catalogs: MutableMapping[str, pd.DataFrame] = field(default_factory=Catalogs)
    spans_ns: dict[str, tuple[int, int]] = field(default_factory=dict)
    spectra: dict[str, Any] = field(default_factory=dict)
    peaks: dict[str, pd.DataFrame] = field(default_factory=dict)
    spectrum_units: dict[str, str] = field(default_factory=dict)
    stress: Trace | None = None
    jumps: pd.DataFrame | None = None
    stacks: dict[str, Stack] = field(default_factory=dict)
    significance: dict[str, Significance] = field(default_factory=dict)
    coincidence: Coincidence | None = None
    stats: dict[str, Any] = field(default_factory=dict)
    model: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.catalogs, Catalogs):
            self.catalogs = Catalogs(self.catalogs)

    @property
    def displacement_rate_m_per_s(self) -> float | None:
        """Shear rate from the experiment (None when unknown)."""
        return self.experiment.get("displacement_rate_m_per_s")

    @property
    def origin_ns(self) -> int | None:
        """Common origin of the report's x axes: the earliest record start."""
        return min((s[0] for s in self.spans_ns.values()), default=None)

    @property
    def seed(self) -> int | None:
        """The seed of the run's randomness (None when a Generator was passed in)."""
        return self.settings.get("seed")

    def settings_toml(self) -> str:
        """The effective settings as a settings file (``--settings``), with how to reuse it.

        The ``[processing]`` table is :meth:`aeproc.settings.Processing.to_dict` of the run;
        comments above it give the seed, the command line and the thresholds in V each
        trace used. Given back (``settings=`` / ``--settings``) with the same seed, on the
        same recording, it reproduces every number of the run.
        """
        import tomli_w

        p = self.provenance or {}
        lines = [f"# aeproc {p.get('aeproc_version', __version__)} settings of "
                 f"{self.name!r}, run {p.get('created_utc', '')}",
                 f"# seed: {self.seed} (give it back with --seed {self.seed} / rng={self.seed})",
                 f"# command line: {' '.join(p.get('command_line') or [])}"]
        for role, rec in sorted(self.settings.get("detected_split", {}).items()):
            lines.append(f"# {role} catalog detected with these settings across the cluster in "
                         f"blocks of about {rec.get('block_s')!r} s ({rec.get('engine')}): "
                         "an unsplit run's catalog, bit for bit")
        for role, rec in sorted(self.settings.get("catalogs_supplied", {}).items()):
            lines.append(f"# {role} catalog supplied by the caller ({rec.get('rows')} rows), not "
                         "detected in this run: give it back (catalogs=) to reproduce")
        for role, per_trace in sorted(self.settings.get("thresholds_V", {}).items()):
            for tid, thr in sorted(per_trace.items()):
                lines.append(f"# threshold used: {role} {tid} {thr!r} V")
        body = tomli_w.dumps({"processing": self.settings.get("processing", {})})
        return "\n".join(lines) + "\n" + body

