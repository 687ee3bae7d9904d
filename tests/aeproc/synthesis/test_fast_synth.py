"""The batched synthesis path against the event-by-event computation it replaces.

The references are independent of the batched code: the model's own
``friction_force`` called once per event, ``SensorChain.shared`` and ``trim`` called once
per event (the previous code path), and ``numpy.convolve`` for the direct sums
(``SensorChain.shared`` itself is checked against a fresh ``respond`` in ``test_synth.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeproc.core.errors import AeprocError
from aeproc.synthesis import synth as sm
from aeproc.synthesis import waveforms as sw
from aeproc.synthesis.scene import preset


def _scene(**synthesis):
    s = preset("glass-4mm-60kPa").updated({"synthesis": {"max_template_s": 5e-3, **synthesis}})
    return s


def _forces(scene, chain, kind, n, seed=3):
    """n forces of one length (friction) or one speed (collision), of varied size."""
    rng = np.random.default_rng(seed)
    if kind == "friction":
        return sw.friction_force_rows(scene, rms_force_N=0.1 * rng.uniform(0.1, 3.0, n),
                                      fs=chain.fs_model, rng=rng)
    f = sw.collision_force(scene, speed_m_s=0.05, fs=chain.fs_model)
    return f[None, :] * rng.uniform(0.1, 3.0, (n, 1))


def test_friction_rows_are_the_models_own_draws_bit_for_bit():
    from models.grain import excitation

    s = _scene()
    rms = np.array([0.1, 0.03, 0.5, 0.2])
    rows = sw.friction_force_rows(s, rms_force_N=rms, fs=2e6, rng=np.random.default_rng(11))
    rng = np.random.default_rng(11)
    ex = s.excitation
    for r, a in zip(rows, rms, strict=True):
        ref = excitation.friction_force(duration_s=ex.friction_duration_s, fs=2e6,
                                        rms_force_N=float(a), band_Hz=ex.friction_band_Hz,
                                        window="hamming", rng=rng)
        np.testing.assert_array_equal(r, ref)  # the same draws and operations: same bits


@pytest.mark.parametrize("sensor", ["ACC", "PZT"])
@pytest.mark.parametrize("structure", ["tetrahedron", "force_chain"])
@pytest.mark.parametrize("kind", ["collision", "friction"])
def test_fft_rows_equal_the_event_by_event_convolution_bit_for_bit(sensor, structure, kind):
    s = _scene()
    chain = sw.SensorChain(sw.build_structure(structure, s), s.sensor(sensor), s, kind)
    forces = _forces(s, chain, kind, 5)
    rows = chain.shared_rows(forces, convolution="fft", workers=2)
    for f, row in zip(forces, rows, strict=True):
        ref = chain.shared(f)
        np.testing.assert_array_equal(row, ref[: row.size])  # same transforms: same bits
        assert not ref[row.size:].any()  # beyond the returned columns the reference is 0
    assert np.abs(rows).max() > 0


@pytest.mark.parametrize("sensor", ["ACC", "PZT"])
@pytest.mark.parametrize("structure", ["tetrahedron", "force_chain"])
def test_direct_rows_are_the_naive_sums_and_match_the_fft(sensor, structure):
    s = _scene()
    chain = sw.SensorChain(sw.build_structure(structure, s), s.sensor(sensor), s, "friction")
    forces = _forces(s, chain, "friction", 3)
    direct = chain.shared_rows(forces, convolution="direct")
    fft = chain.shared_rows(forces, convolution="fft")
    auto = chain.shared_rows(forces, convolution="auto")
    g0, g1 = chain.band_kernels
    for f, d, q, a in zip(forces, direct, fft, auto, strict=True):
        naive = np.zeros(chain.n_model)
        naive[: g0.size] = f[0] * g0
        c = np.convolve(f[1:], g1)[: chain.n_model]
        naive[: c.size] += c
        naive = naive[:: chain.k][: d.size]
        peak = np.abs(naive).max()
        # 1e-13 of the peak: the same ≤ 260-term sums in another order (round-off ~n·eps)
        np.testing.assert_allclose(d, naive, rtol=0, atol=1e-13 * peak)
        # 1e-13 of the peak: the FFT's round-off, spread over all samples (~eps·log n)
        np.testing.assert_allclose(q, d, rtol=0, atol=1e-13 * peak)
        assert np.array_equal(a, d) or np.array_equal(a, q)  # auto is one of the two


def test_trim_rows_is_trim_of_each_row_with_its_taper():
    rng = np.random.default_rng(5)
    n_full = 50
    decaying = np.exp(-np.arange(40) / 3.0) * rng.standard_normal(40)
    flat = rng.standard_normal(40)  # never decays: cut at the end, tapered there
    rows = np.stack([decaying, flat, np.zeros(40)])
    out = sw.trim_rows(rows, tol=1e-3, n_full=40)
    for r, o in zip(rows, out, strict=True):
        np.testing.assert_array_equal(o, sw.trim(r, tol=1e-3)[0])
    assert out[1].size == 40  # cut at the end ...
    assert abs(out[1][-1]) < 1e-12  # ... where the taper ends at zero
    # a row shorter than the length it stands for: zeros beyond it, so never tapered
    short = sw.trim_rows(flat[None, :], tol=1e-3, n_full=n_full)[0]
    padded = np.r_[flat, np.zeros(n_full - 40)]
    np.testing.assert_array_equal(short, sw.trim(padded, tol=1e-3)[0])


def _event_by_event(scene, src, sensor, cache, gain, rng, workers=1):
    """The previous ``_per_event_waves``: one force, convolution and trim per event."""
    ex = scene.excitation
    waves = []
    e_ratio = src["source_energy"].to_numpy(float) / scene.reference_energy
    for st, kind, er, gn in zip(src["structure"], src["excitation"], e_ratio, gain,
                                strict=True):
        chain = sw.SensorChain(sw.build_structure(st, scene), sensor, scene, kind, cache=cache)
        if gn <= 0:
            waves.append(np.zeros(0))
            continue
        if kind == "collision":
            f = sw.collision_force(scene, speed_m_s=ex.impact_speed_m_s * math.sqrt(er),
                                   fs=chain.fs_model)
        else:
            f = sw.friction_forces(scene, rms_force_N=ex.friction_rms_force_N * math.sqrt(er),
                                   fs=chain.fs_model, n=1, rng=rng)[0]
        waves.append(sw.trim(chain.shared(f) * math.sqrt(gn), tol=scene.synthesis.template_tol)[0])
    return waves


def test_fft_rows_in_many_batches_equal_the_event_by_event_convolution(monkeypatch):
    s = _scene()
    chain = sw.SensorChain(sw.build_structure("tetrahedron", s), s.sensor("PZT"), s, "friction")
    forces = _forces(s, chain, "friction", 5)
    monkeypatch.setattr(sw, "_BATCH_ROWS", 2)  # batches of 2, 2 and 1 rows
    rows = chain.shared_rows(forces, convolution="fft")
    for f, row in zip(forces, rows, strict=True):
        np.testing.assert_array_equal(row, chain.shared(f)[: row.size])  # same transforms


@pytest.mark.slow
def test_batched_waves_and_records_equal_the_event_by_event_path(monkeypatch):
    # convolution = "fft": the event-by-event path's transforms (the default "auto" differs
    # from it by round-off, tested below)
    s = _scene(convolution="fft").updated({"scene": {"duration_s": 0.4}})
    fast = sm.synth(s, workers=2)
    monkeypatch.setattr(sm, "_per_event_waves", _event_by_event)
    ref = sm.synth(s, workers=1)
    assert len(ref.sources) > 20  # a few dozen events of both kinds and structures
    assert set(ref.sources["excitation"]) == {"collision", "friction"}
    for a, b in zip(ref.stream, fast.stream, strict=True):
        np.testing.assert_array_equal(a.data, b.data)  # same sums, same noise: same bits
    for col in ref.truth.columns:
        assert ref.truth[col].equals(fast.truth[col]), col


@pytest.mark.slow
def test_direct_and_auto_records_stay_within_round_off_of_fft():
    base = _scene(dtype="float64", convolution="fft").updated({"scene": {"duration_s": 0.4}})
    ref = sm.synth(base)
    for method in ("direct", "auto"):
        r = sm.synth(base.updated({"synthesis": {"convolution": method}}))
        for a, b in zip(ref.stream, r.stream, strict=True):
            # 1e-12 of the trace's peak: per event ≤ 1e-13 (test above), a handful overlap;
            # the noise and the quantisation step are the same draws and the same rounding
            np.testing.assert_allclose(b.data, a.data, rtol=0,
                                       atol=1e-12 * np.abs(a.data).max())


def test_bad_convolution_and_workers_are_refused():
    with pytest.raises(AeprocError, match="convolution"):
        _scene(convolution="fast")
    with pytest.raises(AeprocError, match="workers"):
        sm.synth(_scene().updated({"scene": {"duration_s": 0.01, "channels": ["force"]}}),
                 workers=0)
