"""The campaign file: which experiments, with which settings, and what the report plots.

Layout (``campaign.toml``; paths and globs are relative to its folder)::

    [campaign]
    name = "glass-beads-2014"
    experiments = ["runs/*/experiment.toml", "extra/glass-4mm-60kPa.toml"]
    seed = 0                      # the rng of every experiment's process() (default 0)
    x_field = "normal_stress_Pa"  # what the campaign report plots against (default)
    experiment_reports = true     # an HTML report per experiment (default true)
    split = true                  # long AE records detected across the cluster (default)
    split_min_s = 600.0           # ... those at least this long (default 600 s)
    split_block_s = 10.0          # ... in blocks of about this length (default 10 s)

    [processing]                  # shared: the tables of an experiment's [processing]
    [processing.jumps]
    min_drop_Pa = 42.0

    [overrides."glass-4mm-60kPa"] # per experiment (by its [experiment] name)
    fields = {grain_size_m = 4e-3, material = "glass"}
    [overrides."glass-4mm-60kPa".processing.stacks]
    n_boot = 50

Settings of one experiment, each layer key by key over the one before:
:class:`aeproc.settings.Processing` defaults < the experiment file's ``[processing]`` <
the campaign's ``[processing]`` < ``[overrides.<name>.processing]``.

Splitting (:func:`aeproc.campaign.split.detect_split`): with ``split = true`` an
experiment's AE role recorded as one gap-free trace of at least ``split_min_s`` — or of at
least two blocks when the campaign has fewer experiments to run than the cluster has
workers — is detected in blocks of ``split_block_s`` across the cluster, and the catalog
(equal, bit for bit, to the one the experiment's own run detects) is handed to
:func:`aeproc.pipeline.process` (``catalogs=``); nothing else changes.

Fields of one experiment (the summary table's columns, the report's x axes): the
experiment's ``normal_stress_Pa``, ``displacement_rate_m_per_s``, ``shear_area_m2``, the
scalar entries of its ``[metadata]`` table, and ``[overrides.<name>].fields`` over them.

:meth:`Campaign.load` validates everything before any work: every message names the
campaign (or experiment) file, the key, the value and what is allowed.
"""

from __future__ import annotations

import glob
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aeproc.core._toml import read_toml
from aeproc.core.errors import AeprocError
from aeproc.settings import Processing

__all__ = ["DEFAULT_X_FIELD", "Campaign", "CampaignExperiment"]

DEFAULT_X_FIELD = "normal_stress_Pa"
_CAMPAIGN_KEYS = ("name", "experiments", "seed", "x_field", "experiment_reports", "split",
                  "split_min_s", "split_block_s")
#: Defaults of the splitting keys: records of 10 min or more, in blocks of 10 s.
DEFAULT_SPLIT_MIN_S = 600.0
_TOP = ("campaign", "processing", "overrides")
_OVERRIDE_KEYS = ("processing", "fields")
_SHEAR_FIELDS = ("normal_stress_Pa", "displacement_rate_m_per_s", "shear_area_m2")
#: An experiment name is a folder name and a Parquet partition value.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")


@dataclass(frozen=True)
class CampaignExperiment:
    """One experiment of a campaign, with its effective settings and fields.

    Attributes
    ----------
    name : str
        The experiment's ``[experiment] name`` (unique in the campaign).
    toml : pathlib.Path
        The experiment file (absolute).
    inputs : tuple of pathlib.Path
        The experiment file and every recording it references (absolute, unique).
    processing : Processing
        The effective settings (see the module docstring).
    fields : dict
        Name → number or text (see the module docstring).
    """

    name: str
    toml: Path
    inputs: tuple[Path, ...]
    processing: Processing
    fields: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Campaign:
    """A validated campaign (see the module docstring)."""

    name: str
    experiments: tuple[CampaignExperiment, ...]
    seed: int = 0
    x_field: str = DEFAULT_X_FIELD
    experiment_reports: bool = True
    path: Path | None = None
    split: bool = True
    split_min_s: float = DEFAULT_SPLIT_MIN_S
    split_block_s: float = 10.0

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Campaign:
        """Read and validate a campaign file and every experiment file it lists.

        Raises
        ------
        FileNotFoundError
            The campaign file, a listed path, or a recording of an experiment is missing.
        AeprocError
            Any bad key or value, naming the file, the key, the value and what is allowed.
        """
        p = Path(path)
        doc = read_toml(p, what="campaign")
        return cls.from_dict(doc, base_dir=p.resolve().parent, source=str(p), path=p)

    @classmethod
    def from_dict(cls, doc: dict[str, Any], *, base_dir: str | os.PathLike[str],
                  source: str = "campaign", path: Path | None = None) -> Campaign:
        """Build from a parsed campaign document; globs are expanded in ``base_dir``."""
        _keys(source, "", doc, _TOP)
        head = doc.get("campaign")
        if not isinstance(head, dict):
            raise AeprocError(f"{source}: missing [campaign] table (with name and experiments)")
        _keys(source, "[campaign] ", head, _CAMPAIGN_KEYS)
        name = head.get("name")
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise AeprocError(f"{source}: [campaign] name = {name!r}: must be a non-empty "
                              "name of letters, digits and . _ + - (it names folders)")
        seed = head.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise AeprocError(f"{source}: [campaign] seed = {seed!r}: must be an integer ≥ 0")
        reports = head.get("experiment_reports", True)
        if not isinstance(reports, bool):
            raise AeprocError(f"{source}: [campaign] experiment_reports = {reports!r}: must be "
                              "true or false")
        split = head.get("split", True)
        if not isinstance(split, bool):
            raise AeprocError(f"{source}: [campaign] split = {split!r}: must be true or false")
        split_min_s = _seconds(source, head, "split_min_s", DEFAULT_SPLIT_MIN_S, zero=True)
        split_block_s = _seconds(source, head, "split_block_s", 10.0, zero=False)
        tomls = _expand(source, head.get("experiments"), Path(base_dir))
        shared = doc.get("processing", {})
        if not isinstance(shared, dict):
            raise AeprocError(f"{source}: [processing] must be a table, got {shared!r}")
        Processing.from_dict(shared, where=f"{source}: [processing]")  # checked once, early
        overrides = doc.get("overrides", {})
        if not isinstance(overrides, dict):
            raise AeprocError(f"{source}: [overrides] must be a table of experiment names, got "
                              f"{overrides!r}")
        exps = [_experiment(source, t, shared, overrides) for t in tomls]
        _unique(source, exps, tomls)
        unknown = sorted(set(overrides) - {e.name for e in exps})
        if unknown:
            raise AeprocError(f"{source}: [overrides] {unknown[0]!r} is not an experiment of "
                              f"the campaign; allowed: {', '.join(e.name for e in exps)}")
        x_field = head.get("x_field", DEFAULT_X_FIELD)
        known = sorted({"name", *(k for e in exps for k in e.fields)})
        if not isinstance(x_field, str) or x_field not in known:
            raise AeprocError(f"{source}: [campaign] x_field = {x_field!r}: not a field of any "
                              f"experiment; allowed: {', '.join(known)}")
        return cls(name=name, experiments=tuple(exps), seed=seed, x_field=x_field,
                   experiment_reports=reports, path=path, split=split,
                   split_min_s=split_min_s, split_block_s=split_block_s)

    def inputs(self) -> list[Path]:
        """Every file the campaign reads (campaign file, experiment files, recordings)."""
        files = [self.path.resolve()] if self.path else []
        files += [p for e in self.experiments for p in e.inputs]
        return list(dict.fromkeys(files))


def _seconds(source: str, head: dict[str, Any], key: str, default: float, *,
             zero: bool) -> float:
    """A [campaign] duration in seconds: a number ≥ 0 (``zero``) or > 0; ``inf`` allowed."""
    import math

    v = head.get(key, default)
    if (isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v)
            or v < 0 or (v == 0 and not zero) or (math.isinf(v) and not zero)):
        allowed = "a number of seconds ≥ 0 (inf: never)" if zero else \
            "a finite number of seconds > 0"
        raise AeprocError(f"{source}: [campaign] {key} = {v!r}: must be {allowed}")
    return float(v)


def _keys(source: str, where: str, table: dict[str, Any], allowed: tuple[str, ...]) -> None:
    for key in table:
        if key not in allowed:
            raise AeprocError(f"{source}: {where}unknown key {key!r} = {table[key]!r}; "
                              f"allowed: {', '.join(allowed)}")


def _expand(source: str, patterns: Any, base: Path) -> list[Path]:
    """The experiment files of ``experiments``: each path must exist, each glob match."""
    if (not isinstance(patterns, list) or not patterns
            or not all(isinstance(s, str) and s for s in patterns)):
        raise AeprocError(f"{source}: [campaign] experiments = {patterns!r}: must be a "
                          "non-empty list of experiment .toml paths or globs")
    found: list[Path] = []
    for pat in patterns:
        full = Path(pat).expanduser()
        full = full if full.is_absolute() else base / full
        if glob.has_magic(pat):
            hits = sorted(Path(h) for h in glob.glob(str(full), recursive=True))
            if not hits:
                raise AeprocError(f"{source}: [campaign] experiments: glob {pat!r} matches no "
                                  f"file (in {base})")
        else:
            if not full.is_file():
                raise FileNotFoundError(f"{source}: [campaign] experiments: {pat!r}: no such "
                                        f"experiment file ({full})")
            hits = [full]
        for h in hits:
            if h.suffix.lower() != ".toml":
                raise AeprocError(f"{source}: [campaign] experiments: {str(h)!r} is not an "
                                  "experiment .toml file")
        found += [h.resolve() for h in hits]
    return list(dict.fromkeys(found))


def _experiment(source: str, toml: Path, shared: dict[str, Any],
                overrides: dict[str, Any]) -> CampaignExperiment:
    from aeproc.io.experiment import Experiment
    from aeproc.pipeline import resolve_settings

    exp = Experiment.load(toml)  # names its own file, key and value
    if not _NAME.fullmatch(exp.name):
        raise AeprocError(f"{toml}: [experiment] name = {exp.name!r}: a campaign needs names of "
                          "letters, digits and . _ + - (it names the experiment's folder)")
    cfg = resolve_settings(exp)
    if shared:
        cfg = Processing.from_dict(shared, where=f"{source}: [processing]", base=cfg)
    over = overrides.get(exp.name, {})
    where = f"{source}: [overrides.{exp.name!r}]"
    if not isinstance(over, dict):
        raise AeprocError(f"{where} must be a table (processing, fields), got {over!r}")
    _keys(where, "", over, _OVERRIDE_KEYS)
    if "processing" in over:
        cfg = Processing.from_dict(over["processing"], where=f"{where}.processing", base=cfg)
    fields = {k: getattr(exp, k) for k in _SHEAR_FIELDS if getattr(exp, k) is not None}
    fields.update({k: v for k, v in exp.metadata.items() if _scalar(v)})
    extra = over.get("fields", {})
    if not isinstance(extra, dict):
        raise AeprocError(f"{where}.fields must be a table of name = value, got {extra!r}")
    for k, v in extra.items():
        if not _scalar(v) or k == "name":
            raise AeprocError(f"{where}.fields: {k} = {v!r}: a field is a number, text or "
                              "boolean, and not called 'name'")
    fields.update(extra)
    inputs = (toml, *(ch.file.resolve() for ch in exp.channels))
    return CampaignExperiment(name=exp.name, toml=toml, inputs=tuple(dict.fromkeys(inputs)),
                              processing=cfg, fields=fields)


def _scalar(v: Any) -> bool:
    return isinstance(v, (int, float, str, bool))


def _unique(source: str, exps: list[CampaignExperiment], tomls: list[Path]) -> None:
    seen: dict[str, Path] = {}
    for e, t in zip(exps, tomls, strict=True):
        if e.name in seen:
            raise AeprocError(f"{source}: [campaign] experiments: {str(t)!r} and "
                              f"{str(seen[e.name])!r} are both named {e.name!r}; names must be "
                              "unique in a campaign (they name the output folders)")
        seen[e.name] = t
