"""Exact comparison of two :class:`aeproc.pipeline.Results` (every number, bit for bit)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
from obspy import Trace


def assert_same(a: Any, b: Any, where: str = "results") -> None:
    """``a`` and ``b`` hold the same values: arrays and frames exactly, floats bit for bit
    (NaN equal to NaN), dataclasses field by field, mappings key by key."""
    if isinstance(a, pd.DataFrame):
        assert isinstance(b, pd.DataFrame), where
        pd.testing.assert_frame_equal(a, b, check_exact=True, obj=where)
    elif isinstance(a, Trace):
        assert isinstance(b, Trace), where
        np.testing.assert_array_equal(a.data, b.data, err_msg=where)
        assert a.stats.starttime.ns == b.stats.starttime.ns, where
        assert a.stats.sampling_rate == b.stats.sampling_rate, where
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, np.asarray(b), err_msg=where)
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, Mapping):
        assert isinstance(b, Mapping), where
        assert sorted(a, key=str) == sorted(b, key=str), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float), f"{where}: {a!r} != {b!r}"
        assert math.isnan(b), f"{where}: {a!r} != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


#: The Results fields that hold what was computed (not the run's record: settings, provenance).
COMPUTED = ("catalogs", "spans_ns", "spectra", "peaks", "spectrum_units", "stress", "jumps",
            "stacks", "significance", "coincidence", "stats", "skipped")


def assert_same_results(a: Any, b: Any) -> None:
    """Every computed field of two Results equal exactly (:data:`COMPUTED`)."""
    for name in COMPUTED:
        x, y = getattr(a, name), getattr(b, name)
        if name == "catalogs":  # the frames themselves, whatever mapping holds them
            x, y = {k: x[k] for k in x}, {k: y[k] for k in y}
        assert_same(x, y, name)


def detected_catalog(toml: Any, role: str, options: Mapping[str, Any]) -> pd.DataFrame:
    """The role's catalog by the public ``detect()``, on the role's traces, with the
    effective detection settings of ``process(toml, **options)``: the independent reference
    of what ``process`` detects."""
    from obspy import Stream

    from aeproc.detection.detector import detect
    from aeproc.io.experiment import Experiment
    from aeproc.pipeline import resolve_settings

    exp = Experiment.load(toml)
    st = Stream([tr for tr in exp.read_stream() if tr.stats.aeproc["role"] == role])
    cfg = resolve_settings(exp, **{k: v for k, v in options.items() if k != "rng"})
    return detect(st, cfg.detection[role], roles=(role,),
                  displacement_rate_m_per_s=exp.displacement_rate_m_per_s)
