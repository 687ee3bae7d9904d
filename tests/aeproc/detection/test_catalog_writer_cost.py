"""Issue 18: writing a catalog copies its attrs at most once, and an HDF5 catalog is the
size of its rows (the whole-frame ``save`` and the streamed ``CatalogWriter`` alike).

The files written before and after the change were compared byte for byte (CSV, sidecar,
Parquet, in-memory HDF5: identical; streamed HDF5 smaller); these tests keep what the
change relies on: the same loaded frame from every path, attrs also in the Parquet file's
``pandas`` metadata, no per-column copy of the attrs, no 65 536-row chunk per column.
"""

from __future__ import annotations

import copy
import itertools
import json

import h5py
import numpy as np
import pandas as pd
import pytest

from aeproc.detection import _catalog_writer
from aeproc.detection._catalog_writer import CatalogWriter
from aeproc.detection.catalog import load, save
from tests.aeproc.detection._catalog_fixture import quiet_catalog, sample_catalog

FORMATS = [".csv", ".parquet", ".h5"]


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(a, b, check_exact=True)  # exact: values, dtypes, order
    assert a.attrs == b.attrs


class _CountedCopies(dict):
    """A dict that counts its deep copies (in ``copies``, shared by its copies)."""

    copies = 0

    def __deepcopy__(self, memo: dict) -> _CountedCopies:
        type(self).copies += 1
        return _CountedCopies(copy.deepcopy(dict(self), memo))


def _parts(cat: pd.DataFrame, sizes: list[int]) -> list[pd.DataFrame]:
    """``cat`` cut into consecutive parts of ``sizes`` rows (the last one takes the rest)."""
    edges = [*np.minimum(np.cumsum([0, *sizes]), len(cat)).tolist(), len(cat)]
    return [cat.iloc[a:b] for a, b in itertools.pairwise(edges)]


def _write_parts(path, cat: pd.DataFrame, sizes: list[int], n_rows: int | None) -> None:
    with CatalogWriter(path, n_rows=n_rows, attrs=cat.attrs) as wr:
        for p in _parts(cat, sizes):
            wr.write(p)


@pytest.mark.parametrize("ext", FORMATS)
@pytest.mark.parametrize("declared", [True, False])
@pytest.mark.parametrize("chunk_rows", [None, 7])
def test_streamed_catalog_loads_as_the_saved_one(tmp_path, rng, monkeypatch, ext, declared,
                                                 chunk_rows):
    # chunk_rows=7: the parts pass a chunk's worth of rows, so the HDF5 file takes the
    # resizable datasets (a real catalog needs 65 536 rows for that)
    if chunk_rows is not None:
        monkeypatch.setattr(_catalog_writer, "_H5_CHUNK_ROWS", chunk_rows)
    cat = sample_catalog(rng)
    ref = load(save(cat, tmp_path / f"whole{ext}"))
    _same(ref, cat)  # the whole-frame save round-trips exactly
    # empty parts (an empty first part gave the CSV a second header before), and parts
    # smaller and larger than a chunk
    sizes = [0, 3, 1, 0, 5]
    out = tmp_path / f"parts{ext}"
    _write_parts(out, cat, sizes, len(cat) if declared else None)
    _same(load(out), ref)
    if ext == ".h5":
        with h5py.File(out, "r") as f:
            chunks = f["catalog/onset_ns"].chunks
        # fewer rows than a chunk: one contiguous dataset, as save() writes it
        assert chunks == ((chunk_rows,) if chunk_rows is not None else None)


@pytest.mark.parametrize("ext", FORMATS)
def test_one_part_streamed_is_the_saved_file_byte_for_byte(tmp_path, rng, ext):
    # the writer of a catalog in one part (and of one with no rows) writes what save() does
    for name, cat in (("hits", sample_catalog(rng)), ("quiet", quiet_catalog(rng))):
        whole = save(cat, tmp_path / f"{name}_whole{ext}")
        streamed = tmp_path / f"{name}_streamed{ext}"
        _write_parts(streamed, cat, [], None)
        if ext == ".csv":  # the sidecar names no file: it is the same too
            assert (streamed.with_name(streamed.name + ".json").read_bytes()
                    == whole.with_name(whole.name + ".json").read_bytes())
        assert streamed.read_bytes() == whole.read_bytes()


def test_small_hdf5_catalog_is_the_size_of_its_rows(tmp_path, rng):
    cat = sample_catalog(rng)
    streamed = tmp_path / "streamed.h5"
    _write_parts(streamed, cat, [4, 4], None)
    # the rows' bytes, the strings' heap and the metadata (attrs JSON ~ 10 kB, HDF5
    # headers ~ 1 kB per dataset): 200 kB bounds it; one 65 536-row chunk of a single
    # float64 column alone is 512 kB (the files were 19 MB before)
    bound = int(cat.select_dtypes("number").to_numpy().nbytes) + 200_000
    assert bound < 524_288
    for p in (save(cat, tmp_path / "whole.h5"), streamed):
        assert p.stat().st_size < bound


@pytest.mark.parametrize("ext", [".parquet"])
def test_parquet_pandas_metadata_keeps_the_attrs(tmp_path, rng, ext):
    pq = pytest.importorskip("pyarrow.parquet")
    cat = sample_catalog(rng)
    whole = save(cat, tmp_path / f"whole{ext}")
    streamed = tmp_path / f"streamed{ext}"
    _write_parts(streamed, cat, [5], None)
    for p in (whole, streamed):
        assert pd.read_parquet(p).attrs == cat.attrs  # what pandas alone gives back
        described = json.loads(pq.read_schema(p).metadata[b"pandas"])
        assert described["attributes"] == cat.attrs


@pytest.mark.parametrize("ext", FORMATS)
def test_attrs_are_not_copied_per_column(tmp_path, rng, ext):
    cat = sample_catalog(rng)
    # a large noise track, as noise_window_s gives: each copy of it is what costs
    big = _CountedCopies(edges=list(range(50_000)), sigma_V=[0.01] * 50_000)
    cat.attrs = {**cat.attrs, "track": big}
    want = json.loads(json.dumps(cat.attrs))
    part = cat.iloc[2:7]  # the slice copies the attrs: counted from here on
    _CountedCopies.copies = 0
    save(cat, tmp_path / f"whole{ext}")
    with CatalogWriter(tmp_path / f"parts{ext}", n_rows=None, attrs=cat.attrs) as wr:
        wr.write(part)
        wr.write(part)
    # none is needed; a copy per column access (the code before) made > 2 × 35 copies
    assert _CountedCopies.copies == 0
    assert load(tmp_path / f"whole{ext}").attrs == want
    back = load(tmp_path / f"parts{ext}")
    assert back.attrs == want
    _same(back, load(save(pd.concat([part, part], ignore_index=True), tmp_path / f"c{ext}")))
