"""Settings objects: one to one with TOML, validated in one place, used by every face."""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing

import numpy as np
import pytest
import tomli_w
from obspy import Trace, UTCDateTime

import aeproc
from aeproc.core.errors import AeprocError
from aeproc.settings import (
    Detection,
    Features,
    HitDefinition,
    Jumps,
    OnsetPicking,
    Processing,
    Spectra,
    Stacks,
    StaLta,
    Statistics,
)

LEAVES = (HitDefinition, StaLta, OnsetPicking, Features, Spectra, Jumps, Stacks, Statistics)
ALL = (*LEAVES, Detection)

# a non-default value for every leaf field (valid together), so round trips are not trivial
CHANGED = {
    "threshold_dBAE": 45.0, "hdt_s": 3e-4, "pdt_s": 5e-5, "hlt_s": 1e-3,
    "max_duration_s": 0.05, "pretrigger_s": 1e-4, "sta_s": 5e-5, "lta_s": 1e-3, "thr_on": 4.0,
    "thr_off": 1.5, "max_len_s": 0.01, "warmup_lta": 20.0, "onset": "aic",
    "aic_pretrigger_s": 1e-4, "aic_post_s": 1e-5, "bands_kHz": ((10.0, 60.0), (60.0, 250.0)),
    "spectrum_window": "hann", "nfft": 2048, "event_window_s": 1e-4,
    "spectrum_window_s": 1e-3, "spectrum_pretrigger_s": 1e-4, "spectrum_max_events": 29,
    "peak_prominence_dB": 3.0, "min_drop_Pa": 42.0, "min_separation_s": 0.1,
    "align": "displacement", "before": 4e-6, "after": 2e-6, "bins": 20,
    "precursor_window": (-1e-6, 0.0), "rms_window_s": 1e-4, "n_boot": 200, "n_null": 100,
    "null_exclusion": 1e-7, "coincidence_tolerance_m": 1e-5, "gof_boot": 50,
    "xmin_candidates": 300,
}


def _changed(cls):
    return cls().with_options(**{k: v for k, v in CHANGED.items() if k in cls.option_names()})


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
def test_toml_round_trip_is_exact(cls):
    obj = _changed(cls)
    assert obj != cls()  # every class got at least one non-default value
    text = tomli_w.dumps(obj.to_dict())
    assert cls.from_dict(tomllib.loads(text)) == obj
    assert cls.from_dict(cls().to_dict()) == cls()


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
def test_fields_that_may_be_none_default_to_none(cls):
    # TOML has no null: to_dict leaves None out, so from_dict must give None back by default
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if type(None) in typing.get_args(hints[f.name]):
            assert f.default is None, f"{cls.__name__}.{f.name}: None allowed, default {f.default}"


def test_flat_names_are_unique_and_cover_every_leaf():
    names = Detection.option_names()
    leaves = [f.name for c in (HitDefinition, StaLta, OnsetPicking, Features) for f in
              dataclasses.fields(c)] + ["method", "event_window_s"]
    assert sorted(names) == sorted(leaves)
    shared = Processing.option_names()
    role = Processing.role_option_names()
    assert not set(shared) & set(role)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(hdt_s=0.0), r"hdt_s must be finite and > 0 s, got 0\.0"),
        (dict(hdt_s=math.nan), r"hdt_s must be finite and > 0 s, got nan"),
        (dict(hlt_s=-1), r"hlt_s must be finite and ≥ 0 s, got -1\.0"),
        (dict(pdt_s=0.0), r"pdt_s must be finite and > 0 s"),
        (dict(threshold_V=math.inf), r"threshold_V must be finite and > 0, got inf"),
        (dict(threshold_dBAE=1e6),
         r"threshold_dBAE must lie in \[-300, 300\] dB_AE, got 1000000\.0"),
        (dict(threshold_sigma=-2.0), r"threshold_sigma must be finite and > 0"),
        (dict(thr_on=1.0, thr_off=2.0), r"thr_off must be ≤ thr_on"),
        (dict(method="recursive_stalta", thr_on=1.0), r"thr_off must be ≤ thr_on"),  # 1.5 default
        (dict(method="stalta"), r"Unknown method 'stalta', must be one of: threshold"),
        (dict(onset="first"), r"Unknown onset 'first'"),
        (dict(nfft=2.5), r"nfft must be an integer ≥ 2, got 2\.5"),
        (dict(bands_kHz=((100, 100),)), r"band must satisfy 0 ≤ lo < hi, got \(100, 100\)"),
        (dict(spectrum_window="kaiser"), r"Unknown spectrum_window 'kaiser'"),
        (dict(hdt_s="2e-4"), r"hdt_s must be a number, got '2e-4'"),
        (dict(hdst_s=1.0), r"unknown option 'hdst_s' of Detection; allowed: .*hdt_s"),
    ],
)
def test_bad_detection_values_are_named(kw, match):
    with pytest.raises(AeprocError, match=match):
        Detection().with_options(**kw)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(n_boot=-1), r"n_boot must be an integer ≥ 0, got -1"),
        (dict(before=-1.0), r"before must be finite and > 0, got -1\.0"),
        (dict(min_drop_Pa=0), r"min_drop_Pa must be finite and > 0 Pa"),
        (dict(bins=0), r"bins must be an integer ≥ 1"),
        (dict(precursor_window=(0.0, -1.0)), r"precursor_window needs lo < hi"),
        (dict(gof_boot=True), r"gof_boot must be an integer ≥ 0, got True"),
        (dict(xmin_candidates=2), r"xmin_candidates must be an integer ≥ 3, got 2"),
        (dict(align="space"), r"Unknown align 'space'"),
        (dict(spectrum_window_s=0), r"spectrum_window_s must be finite and > 0 s"),
        (dict(foo=1), r"unknown processing option 'foo'; allowed: .*min_drop_Pa"),
    ],
)
def test_bad_processing_values_are_named(kw, match):
    with pytest.raises(AeprocError, match=match):
        Processing().with_options(**kw)


def test_from_dict_names_the_table_and_key():
    with pytest.raises(AeprocError, match=r"processing\.detection\.hf\.hits: hdt_s must be"):
        Processing.from_dict({"detection": {"hf": {"hits": {"hdt_s": -1.0}}}})
    with pytest.raises(AeprocError, match=r"processing\.detection\.hf: unknown key 'hitz'"):
        Processing.from_dict({"detection": {"hf": {"hitz": {}}}})
    with pytest.raises(AeprocError, match=r"unknown role 'mf'"):
        Processing.from_dict({"detection": {"mf": {}}})


def test_a_new_threshold_replaces_the_others():
    h = HitDefinition(threshold_sigma=6.0).with_options(threshold_V=0.01)
    assert (h.threshold_V, h.threshold_dBAE, h.threshold_sigma) == (0.01, None, None)
    with pytest.raises(AeprocError, match=r"exactly one of threshold_V"):
        HitDefinition(threshold_V=0.01, threshold_sigma=6.0)


def test_processing_tables_merge_over_each_roles_defaults():
    # the LF role's 1 ms hit definition time survives a table that sets only its threshold
    p = Processing.from_dict({"detection": {"lf": {"hits": {"threshold_V": 1e-3}}},
                              "jumps": {"min_drop_Pa": 42.0}})
    assert p.detection["lf"].hits.hdt_s == 1e-3
    assert p.detection["lf"].hits.threshold_sigma is None
    assert p.detection["hf"] == Processing().detection["hf"]
    assert p.jumps.min_drop_Pa == 42.0
    # the keyword names of process(): legacy ones included
    q = Processing().with_options(min_drop_Pa=42.0, detect_options={"lf": {"threshold_V": 1e-3}})
    assert q == p
    r = Processing().with_options(threshold_sigma=5.0, detect_options={"hf": {"threshold_V": 0.1}},
                                  stack_before=1.0, spectrum_window_s={"lf": 3e-3})
    assert r.detection["lf"].hits.threshold_sigma == 5.0  # no explicit LF threshold
    assert r.detection["hf"].hits.threshold_sigma is None  # explicit HF threshold wins
    assert (r.stacks.before, r.spectra["lf"].spectrum_window_s) == (1.0, 3e-3)
    assert r.spectra["hf"].spectrum_window_s == 5e-4


def test_settings_cannot_be_changed_in_place():
    p = Processing()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.jumps = Jumps(min_drop_Pa=1.0)
    with pytest.raises(TypeError):
        p.detection["hf"] = Detection()


def _trace():
    rng = np.random.default_rng(4)
    x = rng.normal(0, 1e-3, 20_000)
    for k in (3000, 9000, 15000):
        x[k:k + 200] += 0.05 * np.sin(0.3 * np.arange(200)) * np.exp(-np.arange(200) / 60)
    return Trace(x, header={"sampling_rate": 1e6, "starttime": UTCDateTime(2024, 1, 1)})


def test_a_catalog_records_the_settings_that_rebuild_it():
    tr = _trace()
    s = Detection().with_options(threshold_sigma=6.0, hdt_s=1e-4, pdt_s=2e-5)
    cat = aeproc.detect(tr, s)
    back = Detection.from_dict(cat.attrs["detection_settings"])
    assert back == s
    again = aeproc.detect(tr, back)
    assert again.drop(columns=[]).equals(cat)
    # the flat keywords build the same object
    assert aeproc.detect(tr, threshold_sigma=6.0, hdt_s=1e-4, pdt_s=2e-5).equals(cat)
    # the sigma threshold is per trace: 6 burst-free noise sigmas, recorded in volts
    from aeproc.detection.noise import burst_free_sigma

    sigma = burst_free_sigma(tr.data)
    assert cat.attrs["traces"][tr.id]["threshold_V"] == pytest.approx(6 * sigma, rel=1e-12)
    assert len(cat) == 3  # three bursts, ~8 sigma above the noise at their first peak


def test_public_faces_work_any_number_of_times_in_any_import_order():
    import aeproc.detection.detector
    import aeproc.reporting.report
    import aeproc.synthesis.synth

    tr = _trace()
    first = aeproc.detect(tr, threshold_V=0.01)
    second = aeproc.detect(tr, threshold_V=0.01)
    assert first.equals(second)
    assert callable(aeproc.report)
    assert callable(aeproc.synth)
    assert callable(aeproc.process)
    assert aeproc.report is aeproc.reporting.report.report
    assert aeproc.synth is aeproc.synthesis.synth.synth
    from aeproc import catalog

    assert catalog.save is aeproc.catalog.save
