"""Results.catalogs in bounded memory: detected catalogs in a temporary file, a few columns read.

The steps after detection and the report read only ``Catalogs.columns``; ``catalogs[role]``
loads the whole catalog. Checked against the whole-frame ``detect`` (exact), and by making a
whole-catalog load impossible during ``process`` and the report.
"""

from __future__ import annotations

import gc
import pickle

import numpy as np
import pandas as pd
import pytest
from obspy import Stream

import aeproc.detection.catalog as catalog_mod
from aeproc.io.experiment import Experiment
from aeproc.pipeline import Results, process
from aeproc.pipeline._catalogs import COLUMNS, Catalogs
from aeproc.reporting.report import render
from tests.aeproc._experiment_fixture import make_experiment
from tests.aeproc.pipeline._compare import detected_catalog

FAST = {"n_boot": 30, "n_null": 30, "gof_boot": 5, "rng": 2}  # coarse bands/nulls: speed


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    return make_experiment(tmp_path_factory.mktemp("exp"), np.random.default_rng(8),
                           duration_s=40.0)


@pytest.fixture(scope="module")
def results(truth):
    return process(truth.toml, **FAST)


def _detected(toml, role):
    return detected_catalog(toml, role, FAST)


@pytest.mark.parametrize("role", ["lf", "hf"])
def test_file_backed_catalog_equals_the_whole_frame_detect(truth, results, role):
    ref = _detected(truth.toml, role)
    cats = results.catalogs
    assert isinstance(cats, Catalogs)
    path = cats.path(role)
    assert path is not None
    assert path.is_file()
    assert cats.rows(role) == len(ref)
    # the few columns: the whole frame's values, bit for bit (int64 / float64 as stored)
    light = cats.columns(role)
    assert list(light.columns) == [c for c in COLUMNS if c in ref.columns]
    for c in light.columns:
        got = light[c].astype(object) if c == "trace_id" else light[c]
        want = ref[c].astype(object) if c == "trace_id" else ref[c]
        pd.testing.assert_series_equal(got, want, check_exact=True, check_dtype=c != "trace_id")
    assert isinstance(light["trace_id"].dtype, pd.CategoricalDtype)  # a byte per hit
    # the whole catalog, loaded on first access and kept (a dict of DataFrames, as before)
    whole = cats[role]
    pd.testing.assert_frame_equal(whole, ref, check_exact=True)
    assert whole.attrs == ref.attrs
    assert cats[role] is whole


def test_process_and_report_never_load_a_whole_catalog(truth, monkeypatch):
    def refuse(*a, **kw):
        raise AssertionError("a whole catalog was loaded")

    monkeypatch.setattr(catalog_mod, "load", refuse)
    res = process(truth.toml, **FAST)
    html = render(res, dpi=40)  # every table and figure of the report
    assert res.skipped == {}  # every step ran on the columns alone
    assert f"<td>HF</td><td class=\"num\">{res.catalogs.rows('hf'):,}</td>" in html
    assert len(res.stacks) == 6
    assert "Catalogs({'lf'" in repr(res.catalogs)  # repr counts rows, loads nothing


def test_report_of_columns_equals_report_of_whole_catalogs(results):
    whole = Results(**{**results.__dict__, "catalogs": {r: results.catalogs[r]
                                                        for r in results.catalogs}})
    assert whole.catalogs.path("hf") is None  # in memory: the columns are the whole frame
    # the same HTML, figures included (same numbers drawn): exact string equality
    assert render(whole, dpi=40) == render(results, dpi=40)


def test_catalogs_mapping_behaves_as_a_dict_of_frames(results, tmp_path):
    cats = results.catalogs
    assert list(cats) == ["lf", "hf"]  # role order, as the dict had it
    assert len(cats) == 2
    assert "hf" in cats
    assert "xx" not in cats
    with pytest.raises(KeyError):
        cats["xx"]
    # pickled: the frames travel whole (another process cannot see the temporary files)
    back = pickle.loads(pickle.dumps(cats))
    assert back.path("hf") is None
    pd.testing.assert_frame_equal(back["hf"], cats["hf"], check_exact=True)
    # a frame set in place of a file-backed one is that frame
    c2 = Catalogs()
    df = pd.DataFrame({"onset_ns": np.array([3, 4], dtype=np.int64)})
    c2.attach("hf", cats.path("hf"), cats.columns("hf"), cats._folders[0])
    c2["hf"] = df
    assert c2["hf"] is df
    assert c2.columns("hf") is df
    assert c2.path("hf") is None
    del c2["hf"]
    assert len(c2) == 0
    # a plain dict handed to Results is wrapped
    r = Results(catalogs={"lf": df})
    assert isinstance(r.catalogs, Catalogs)
    assert r.catalogs.rows("lf") == 2


def test_temporary_folder_goes_with_the_results(truth):
    res = process(truth.toml, steps=("detect",), **FAST)
    folder = res.catalogs.path("hf").parent
    assert folder.is_dir()
    del res
    gc.collect()
    assert not folder.exists()  # removed with the last object using it


@pytest.mark.parametrize(("batch_hits", "block_bytes"), [(7, 1000), (10_000, 1 << 26)])
def test_spectra_in_batches_equal_the_whole_matrix(results, batch_hits, block_bytes):
    import warnings

    from aeproc.analysis.spectra import average_spectrum, catalog_spectra
    from aeproc.pipeline._steps import _role_spectrum
    from aeproc.settings import Spectra
    from tests.aeproc.pipeline._compare import assert_same

    hf = results.catalogs["hf"]
    st = Experiment.load(results.provenance["inputs"][0]["path"]).read_stream()
    tr = next(t for t in st if t.stats.aeproc["role"] == "hf")
    tr2 = tr.copy()
    tr2.stats.station = "HF2"  # a second trace: rows of two ids, interleaved
    cols = results.catalogs.columns("hf")
    rows = cols.assign(trace_id=pd.Categorical(
        np.where(np.arange(len(cols)) % 3 == 0, tr2.id, tr.id)))
    s = Spectra(spectrum_window_s=5e-4, spectrum_max_events=None)
    got, unit = _role_spectrum([tr, tr2], rows, s, role="hf", batch_hits=batch_hits,
                               block_bytes=block_bytes)
    # reference: the whole matrix of the original step (one catalog_spectra call, the
    # traces' spectra concatenated in trace order, one average): equal bit for bit
    whole = rows.assign(trace_id=rows["trace_id"].astype(object))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        per = catalog_spectra(Stream([tr, tr2]), whole, window_s=5e-4, incomplete="drop")
    amps = np.concatenate([e.amplitudes for e in per.values()])
    assert amps.shape[0] == got.n_events
    assert got.n_events > batch_hits or batch_hits > len(hf)  # several batches when small
    assert_same(average_spectrum(next(iter(per.values())).freqs_Hz, amps), got, "spectrum")
    assert unit == next(iter(per.values())).unit


def test_report_draws_one_figure_at_a_time_with_the_same_html(results, tmp_path):
    import re

    from aeproc.reporting.report import figures, report

    out = report(results, tmp_path / "r.html", dpi=40)
    one_at_a_time = out.read_text(encoding="utf-8")
    all_at_once = render(results, dpi=40, figs=figures(results))
    # the same page but the run's time stamps (none differ here: same Results): exact
    assert one_at_a_time == all_at_once
    assert len(re.findall('src="data:image/png;base64,', one_at_a_time)) == 6
