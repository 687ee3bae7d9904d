"""One conformance test every reader passes (as MNE's test_raw): round trip, units, metadata.

Each case writes a file with an *independent* writer (npTDMS, ObsPy's MiniSEED writer,
numpy.save/savetxt, h5py via write_stream) or uses the real Vallen files, and knows the
samples, rate and start that must come back.
"""

from __future__ import annotations

import numpy as np
import pytest
from obspy import Stream, UTCDateTime

import aeproc
from aeproc.io._common import ROLES

from .conftest import START_NS, make_stream


def _case_hdf5(tmp_path, rng, vallen_dir):
    from aeproc.io.hdf5 import write_stream

    st = make_stream(rng)
    p = write_stream(st, tmp_path / "w.h5")
    return p, {}, [(tr.data, tr.stats.sampling_rate, tr.stats.starttime.ns) for tr in st], 0.0


def _case_tdms(tmp_path, rng, vallen_dir):
    from nptdms import ChannelObject, TdmsWriter
    from nptdms.timestamp import TdmsTimestamp

    x = rng.normal(size=3000)
    secs, ns = divmod(START_NS, 1_000_000_000)
    ts = TdmsTimestamp(secs + 2_082_844_800, (ns << 64) // 1_000_000_000 + 1)
    p = tmp_path / "x.tdms"
    with TdmsWriter(p) as w:
        w.write_segment([ChannelObject("ae", "piezo", x, properties={
            "wf_increment": 1 / 5e6, "wf_start_time": ts, "unit_string": "V"})])
    return p, {}, [(x, 5e6, START_NS)], 0.0


def _case_mseed(tmp_path, rng, vallen_dir):
    # 1 MHz, start on a whole µs: the one MHz case MiniSEED keeps exactly
    st = make_stream(rng, fs=1e6, n=20_000, n_traces=1, dtype=np.float32,
                     start_ns=START_NS - START_NS % 1000)
    p = tmp_path / "x.mseed"
    st.write(str(p), format="MSEED", encoding="FLOAT32")
    return p, {}, [(st[0].data, 1e6, st[0].stats.starttime.ns)], 0.0


def _case_csv(tmp_path, rng, vallen_dir):
    x = rng.normal(size=(500, 2))
    p = tmp_path / "x.csv"
    np.savetxt(p, x, delimiter=",", header="a,b", comments="", fmt="%.17g")
    return (p, {"sampling_rate_Hz": 2e6, "starttime": UTCDateTime(ns=START_NS)},
            [(x[:, 0], 2e6, START_NS), (x[:, 1], 2e6, START_NS)], 0.0)


def _case_npy(tmp_path, rng, vallen_dir):
    x = rng.normal(size=1000).astype(np.float32)
    p = tmp_path / "x.npy"
    np.save(p, x)
    return p, {"sampling_rate_Hz": 5e6}, [(x, 5e6, 0)], 0.0


def _case_vallen(tmp_path, rng, vallen_dir):
    import sqlite3

    from vallenae.io.compression import decode_data_blob

    p = vallen_dir / "signal-raw.tradb"
    con = sqlite3.connect(f"file:{p}?mode=ro", uri=True)
    blob, fmt, tr_mv, fs = con.execute(
        "SELECT d.Data, d.DataFormat, p.TR_mV, d.SampleRate FROM tr_data d "
        "JOIN tr_params p ON p.ID = d.ParamID").fetchone()
    con.close()
    counts = decode_data_blob(blob, fmt, tr_mv, raw=True)
    # volts = counts × TR_mV/1000 (float32 as vallenae): tolerance = float32 rounding
    return p, {}, [(counts * tr_mv * 1e-3, float(fs), 0)], 2.0**-23


CASES = {"hdf5": _case_hdf5, "tdms": _case_tdms, "mseed": _case_mseed, "csv": _case_csv,
         "npy": _case_npy, "vallen": _case_vallen}


@pytest.mark.parametrize("case", sorted(CASES))
def test_reader_conformance(case, tmp_path, rng, hashes, request):
    vallen_dir = request.getfixturevalue("vallen_dir") if case == "vallen" else None
    path, kw, expected, rtol = CASES[case](tmp_path, rng, vallen_dir)
    hashes.take(path)
    st = aeproc.read(path, **kw)
    hashes.check()  # reading never modifies the input
    assert isinstance(st, Stream)
    assert len(st) == len(expected)
    for tr, (data, fs, start_ns) in zip(st, expected, strict=True):
        # samples: bit-exact for lossless writers, float32 rounding for Vallen volts
        np.testing.assert_allclose(tr.data, data, rtol=rtol, atol=0)
        assert tr.data.dtype.kind == "f"  # volts as floating point
        assert tr.stats.sampling_rate == fs  # exact rate, not 1/(1/fs) ulp-off
        assert tr.stats.starttime.ns == start_ns  # exact to the nanosecond
        meta = tr.stats.aeproc
        assert set(meta) >= {"role", "sensor", "gain_dB", "calibration", "unit"}
        assert meta.role is None or meta.role in ROLES
        assert meta.unit == "V"
        assert isinstance(meta.gain_dB, float)
        assert np.isfinite(tr.data).all()
