"""Experiment TOML: validation messages, round trip, roles and calibrations applied."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from obspy import UTCDateTime

from aeproc.core._util import sha256_file
from aeproc.core.errors import AeprocError
from aeproc.io.experiment import Channel, Experiment
from aeproc.io.hdf5 import write_stream

HEAD = """
[experiment]
name = "glass-1mm-45kPa"
normal_stress_Pa = 45e3
displacement_rate_m_per_s = 3.3e-5
shear_area_m2 = 0.0225
"""


@pytest.fixture
def recording(tmp_path, rng):
    """force.npy (1.6 kHz, volts), piezo.csv (5 MHz), both in tmp_path."""
    force_V = np.linspace(0.0, 2.0, 160)
    np.save(tmp_path / "force.npy", force_V)
    piezo = rng.normal(size=(1000, 2))
    np.savetxt(tmp_path / "piezo.csv", piezo, delimiter=",", header="p1,p2", comments="",
               fmt="%.17g")
    return force_V, piezo


def _toml(tmp_path, body, head=HEAD):
    p = tmp_path / "exp.toml"
    p.write_text(head + body)
    return p


CHANNELS = """
[[channels]]
file = "force.npy"
role = "force"
calibration_N_per_V = 200.0
sampling_rate_Hz = 1600

[[channels]]
file = "piezo.csv"
trace = "*p2"
role = "hf"
preamp_gain_dB = 34
sensitivity_V_per_m_per_s2 = 0.5
sampling_rate_Hz = 5e6
sensor = "VS150-M"

[metadata]
operator = "A. N. Other"
"""


def test_load_read_stream_applies_roles_and_calibrations(tmp_path, recording):
    force_V, piezo = recording
    p = _toml(tmp_path, CHANNELS)
    exp = Experiment.load(p)
    assert exp.normal_stress_Pa == 45e3
    assert exp.shear_area_m2 == 0.0225
    assert exp.channels[0].file == (tmp_path / "force.npy").resolve()  # relative to the TOML
    inputs = [tmp_path / "force.npy", tmp_path / "piezo.csv", p]
    before = [sha256_file(f) for f in inputs]
    st = exp.read_stream()
    assert [sha256_file(f) for f in inputs] == before  # inputs unchanged
    force, hf = st
    # force: V -> N with 200 N/V (one float64 multiply per sample)
    np.testing.assert_array_equal(force.data, force_V * 200.0)
    assert force.stats.aeproc.unit == "N"
    assert force.stats.aeproc.role == "force"
    assert force.stats.aeproc.calibration["calibration_N_per_V"] == 200.0
    assert force.stats.sampling_rate == 1600.0
    # hf: stays in volts, gain and sensitivity recorded; the second CSV column picked
    np.testing.assert_array_equal(hf.data, piezo[:, 1])
    meta = hf.stats.aeproc
    assert (meta.role, meta.unit, meta.gain_dB, meta.sensor) == ("hf", "V", 34.0, "VS150-M")
    assert meta.calibration["sensitivity_V_per_m_per_s2"] == 0.5
    assert exp.metadata == {"operator": "A. N. Other"}


def test_dump_load_round_trip_and_relative_paths(tmp_path, recording):
    exp = Experiment.load(_toml(tmp_path, CHANNELS))
    out = exp.dump(tmp_path / "sub" / "copy.toml")
    assert 'file = "../force.npy"' in out.read_text()  # relative to the new TOML's folder
    assert Experiment.load(out) == exp
    moved = tmp_path / "moved"
    moved.mkdir()
    for f in ("force.npy", "piezo.csv"):
        shutil.copy(tmp_path / f, moved / f)
    exp.dump(tmp_path / "rel.toml")
    shutil.copy(tmp_path / "rel.toml", moved / "rel.toml")
    assert Experiment.load(moved / "rel.toml").channels[0].file == (moved / "force.npy").resolve()


def test_from_dict_without_base_keeps_relative_paths(tmp_path):
    doc = {"experiment": {"name": "synthetic", "normal_stress_Pa": 3e4,
                          "displacement_rate_m_per_s": 1e-5, "shear_area_m2": 0.01},
           "channels": [{"file": "waveforms.h5", "trace": "XX.S..HF", "role": "hf"}]}
    exp = Experiment.from_dict(doc)  # the files need not exist yet (synth writes them next)
    exp.dump(tmp_path / "experiment.toml")
    assert 'file = "waveforms.h5"' in (tmp_path / "experiment.toml").read_text()


def test_vallen_channel_in_an_experiment(tmp_path, vallen_dir):
    p = _toml(tmp_path, f"""
[[channels]]
file = "{vallen_dir / 'sample.tradb'}"
trace = "*CH2"
role = "hf"
preamp_gain_dB = 34
""")
    tr = Experiment.load(p).read_stream()[0]
    assert tr.id == "...CH2"
    # Vallen volts are referred to the sensor already: the gain is recorded, not re-applied
    assert tr.stats.aeproc.gain_dB == 0.0
    assert tr.stats.aeproc.calibration["preamp_gain_dB"] == 34.0


def test_hdf5_file_with_several_traces(tmp_path, rng):
    from tests.aeproc.io.conftest import make_stream

    st = make_stream(rng, n=100)
    write_stream(st, tmp_path / "w.h5")
    p = _toml(tmp_path, """
[[channels]]
file = "w.h5"
trace = 1
role = "lf"
""")
    tr = Experiment.load(p).read_stream()[0]
    np.testing.assert_array_equal(tr.data, st[1].data)
    assert tr.stats.starttime == UTCDateTime(ns=st[1].stats.starttime.ns)
    assert tr.stats.aeproc.role == "lf"  # the experiment's role overrides the file's


BAD = [
    ("[experiment]\ndescription = 'x'\n", "", r"\[experiment\] needs 'name'"),
    ("processing = 3\n" + HEAD, CHANNELS, r"\[processing\] must be a table, got 3"),
    (HEAD.replace("45e3", "-1.0"), CHANNELS,
     r"normal_stress_Pa must be finite and ≥ 0, got -1.0"),
    (HEAD.replace("shear_area_m2 = 0.0225", "shear_area_m2 = 0"), CHANNELS,
     r"shear_area_m2 must be finite and > 0, got 0"),
    (HEAD + "colour = 'red'\n", CHANNELS, r"unknown key 'colour' = 'red', allowed: name, "),
    (HEAD, CHANNELS.replace('role = "hf"', 'role = "piezo"'),
     r"#2: .*role must be one of: force, lf, hf; got 'piezo'"),
    (HEAD, CHANNELS.replace("calibration_N_per_V", "calibration_N_per_v"),
     r"#1: unknown key 'calibration_N_per_v' = 200.0, allowed: file, role, trace"),
    (HEAD, CHANNELS.replace('sensor = "VS150-M"', "calibration_N_per_V = 5.0"),
     r"calibration_N_per_V = 5.0 applies to role\(s\) force, not 'hf'"),
    (HEAD, CHANNELS.replace("calibration_N_per_V = 200.0", 'calibration_N_per_V = "200"'),
     r"calibration_N_per_V must be a number, got '200'"),
    (HEAD, CHANNELS.replace("preamp_gain_dB = 34", "preamp_gain_dB = inf"),
     r"#2: .*preamp_gain_dB must be finite, got inf"),
    (HEAD, "", r"needs at least one \[\[channels\]\] entry"),
    (HEAD, CHANNELS.replace('file = "force.npy"', 'file = "nope.npy"'),
     r"#1: file = 'nope.npy': no such file"),
    (HEAD + "x = [", "", r"not a valid TOML experiment file"),
]


@pytest.mark.parametrize(("head", "body", "message"), BAD)
def test_validation_messages(tmp_path, recording, head, body, message):
    with pytest.raises((AeprocError, FileNotFoundError), match=message):
        Experiment.load(_toml(tmp_path, body, head=head))


def test_read_time_mismatches(tmp_path, recording, vallen_dir):
    wrong_rate = CHANNELS + f"""
[[channels]]
file = "{vallen_dir / 'sample.tradb'}"
trace = "*CH1"
role = "hf"
sampling_rate_Hz = 1e6
"""
    exp = Experiment.load(_toml(tmp_path, wrong_rate))
    with pytest.raises(AeprocError, match=r"channel #3 .*sampling_rate_Hz = 1000000.0 in the "
                                          r"experiment file but the recording says 5000000.0"):
        exp.read_stream()
    ambiguous = Experiment.load(_toml(tmp_path, f"""
[[channels]]
file = "{vallen_dir / 'sample.tradb'}"
role = "hf"
"""))
    with pytest.raises(AeprocError, match=r"holds 4 traces \(...CH3, ...CH2, ...CH4, ...CH1\)"):
        ambiguous.read_stream()


def test_frozen_and_direct_construction(tmp_path):
    ch = Channel(file=tmp_path / "a.h5", role="force", calibration_N_per_V=100)
    exp = Experiment(name="n", normal_stress_Pa=1.0, displacement_rate_m_per_s=0.0,
                     shear_area_m2=1.0, channels=(ch,))
    with pytest.raises(AttributeError):
        exp.name = "other"
    assert isinstance(ch.calibration_N_per_V, float)


def test_dump_is_atomic(tmp_path, recording):
    exp = Experiment.load(_toml(tmp_path, CHANNELS))
    target = tmp_path / "exp.toml"
    before = target.read_text()
    bad = Experiment(name=exp.name, normal_stress_Pa=1.0, displacement_rate_m_per_s=1.0,
                     shear_area_m2=1.0, channels=exp.channels, metadata={"x": object()})
    with pytest.raises(TypeError):
        bad.dump(target)  # tomli_w cannot serialise an object
    assert target.read_text() == before


PLAIN = """
[experiment]
name = "plain piezo recording"

[[channels]]
file = "piezo.csv"
trace = "*p2"
role = "hf"
sampling_rate_Hz = 5e6

[processing.detection.hf.hits]
threshold_V = 0.01
hdt_s = 1e-4

[processing.jumps]
min_drop_Pa = 42.0
"""


def test_plain_recording_needs_no_shear_test_fields_and_keeps_its_processing_table(
        tmp_path, recording):
    p = tmp_path / "plain.toml"
    p.write_text(PLAIN)
    exp = Experiment.load(p)
    assert (exp.normal_stress_Pa, exp.displacement_rate_m_per_s, exp.shear_area_m2) == (
        None, None, None)
    assert exp.path == p
    # kept as read, and written back: the TOML round trip gives the same experiment
    assert exp.processing == {"detection": {"hf": {"hits": {"threshold_V": 0.01,
                                                             "hdt_s": 1e-4}}},
                              "jumps": {"min_drop_Pa": 42.0}}
    back = Experiment.load(exp.dump(tmp_path / "again.toml"))
    assert back == exp
    assert "normal_stress_Pa" not in back.to_dict()["experiment"]
    np.testing.assert_array_equal(exp.read_stream()[0].data, recording[1][:, 1])
