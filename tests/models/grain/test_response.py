"""FRFs and time responses against direct solves, closed forms and an ODE integrator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from models.grain.excitation import HalfSinePulse, friction_force, half_sine_peak
from models.grain.response import (
    FFTOptions,
    ResonanceAliasWarning,
    force_response_spectrum,
    frf,
    half_sine_response,
    half_sine_response_spectrum,
    impulse_response,
    respond,
)
from models.grain.structures import ModalDamping, RayleighDamping, force_chain, tetrahedron
from tests.models.grain._zigzag import COL, IN, OUT, PULSE, ZIG


def _ode(s, force_fn, t_eval, i, o, quantity="displacement", max_step=np.inf):
    """Reference: integrate M ẍ + C ẋ + K x = f with DOP853 at tight tolerance."""
    K, C, m = s.K, s.C, s.mass_vector
    n = s.n_dof

    def rhs(t, y):
        f = np.zeros(n)
        f[i] = force_fn(t)
        return np.concatenate([y[n:], (f - K @ y[:n] - C @ y[n:]) / m])

    sol = solve_ivp(rhs, (0, t_eval[-1]), np.zeros(2 * n), t_eval=t_eval, method="DOP853",
                    rtol=1e-11, atol=1e-22, max_step=max_step)
    return sol.y[o] if quantity == "displacement" else sol.y[n + o]


@pytest.mark.parametrize("kind", ["receptance", "mobility", "accelerance"])
@pytest.mark.parametrize(
    "damping", [ModalDamping(0.01), RayleighDamping(alpha_per_s=300.0, beta_s=3e-8)]
)
def test_modal_equals_direct(kind, damping):
    s = ZIG.with_damping(damping)
    f = np.linspace(0, 3e5, 3001)
    Hm = frf(s, f, input_dof=IN, output_dof=OUT, kind=kind)
    Hd = frf(s, f, input_dof=IN, output_dof=OUT, kind=kind, method="direct")
    # 1e-9: the bound; both are exact, they differ by solve round-off (cond ≲ 1e4)
    assert np.max(np.abs(Hm - Hd)) <= 1e-9 * np.max(np.abs(Hd))


def test_sdof_closed_form_corrected_eq5():
    s = tetrahedron(contact_force_N=0.1, damping=ModalDamping(0.02))
    k, m = s.K[2, 2], s.mass_vector[2]
    wr = math.sqrt(k / m)
    f = np.linspace(0, 2 * wr / (2 * np.pi), 501)
    r = 2 * np.pi * f / wr
    eq5 = 1 / (k * (1 - r**2 + 2j * 0.02 * r))  # corrected Eq. 5 (docs/errata.md)
    H = frf(s, f, input_dof=(3, "z"), output_dof=(3, "z"))
    np.testing.assert_allclose(H, eq5, rtol=1e-12)  # 1e-12: same closed form, round-off


def test_truncation_and_residual_flexibility():
    # the dropped modes (7..18) start at 48 kHz: below ~0.2 of that the residual is
    # accurate to (f/f_7)² while plain truncation misses their whole static part
    f = np.linspace(0, 1e4, 201)
    full = frf(ZIG, f, input_dof=IN, output_dof=OUT)
    trunc = frf(ZIG, f, input_dof=IN, output_dof=OUT, n_modes=6)
    resid = frf(ZIG, f, input_dof=IN, output_dof=OUT, n_modes=6, residual=True)
    e_t = np.max(np.abs(trunc - full))
    e_r = np.max(np.abs(resid - full))
    assert e_r < 0.1 * e_t  # the static correction removes most of the truncation error
    # at f = 0 the residual makes the truncated sum exact: H(0) = (K⁻¹)_oi
    static = np.linalg.solve(ZIG.K, np.eye(ZIG.n_dof)[ZIG.dof(*IN)])[ZIG.dof(*OUT)]
    assert resid[0].real == pytest.approx(static, rel=1e-9)  # 1e-9: two solves' round-off
    with pytest.raises(ValueError, match="zero modes"):
        frf(force_chain(6, contact_force_N=0.1, tangential="none"), f, input_dof=(2, "z"),
            output_dof=(2, "z"), n_modes=3, residual=True)


def test_tiny_damping_peaks_resolved():
    s = ZIG.with_damping(ModalDamping(1e-6))
    m = s.modes()
    i, o = s.dof(*IN), s.dof(*OUT)
    H = frf(s, m.frequencies_Hz, input_dof=IN, output_dof=OUT)
    Hd = frf(s, m.frequencies_Hz, input_dof=IN, output_dof=OUT, method="direct")
    # direct solve at cond ~1/ζ = 1e6: 1e-8 relative agreement (independent truth)
    np.testing.assert_allclose(Hd, H, rtol=1e-8)
    # at ω_r the mode's own term φφ/(i c_r ω_r) = φφ/(2iζω_r²) dominates where the mode is
    # strong and isolated; the others add ~2ζ ω²/|ω_s² − ω²| ≲ 1e-4 each
    own = m.shapes[o] * m.shapes[i] / (1j * m.damping_per_s * m.omega_rad_s)
    f = m.frequencies_Hz
    gap = np.minimum(np.abs(f - np.roll(f, 1)), np.abs(f - np.roll(f, -1))) / f
    ok = (np.abs(own) > 0.1 * np.abs(own).max()) & (gap > 0.01)
    assert ok.sum() >= 2
    np.testing.assert_allclose(H[ok], own[ok], rtol=1e-3)
    # and a refined grid around the first peak finds the same height
    f1 = m.frequencies_Hz[0]
    fine = f1 * (1 + np.linspace(-5e-6, 5e-6, 2001))
    peak = np.max(np.abs(frf(s, fine, input_dof=IN, output_dof=OUT)))
    assert peak == pytest.approx(abs(H[0]), rel=1e-3)  # grid step 5e-9 vs half width 1e-6


@pytest.mark.parametrize("method", ["modal", "direct"])
def test_zero_damping_at_resonance_raises(method):
    s = ZIG.with_damping(ModalDamping(0.0))
    f1 = s.modes().frequencies_Hz[2]
    with pytest.raises(ValueError, match=r"undamped \(ζ = 0\) and a requested frequency"):
        frf(s, [1e3, f1], input_dof=IN, output_dof=OUT, method=method)
    f = np.array([1e3, 1.01 * f1])
    H = frf(s, f, input_dof=IN, output_dof=OUT, method=method)
    # off resonance it is fine: the undamped receptance (K − ω²M)⁻¹, by a plain dense solve;
    # 1e-11: 1 % from a resonance the modal sum cancels terms ~50x its value (measured 4e-13)
    i, o = s.dof(*IN), s.dof(*OUT)
    ref = [np.linalg.solve(s.K - (2 * np.pi * fk) ** 2 * s.M, np.eye(s.n_dof)[i])[o] for fk in f]
    np.testing.assert_allclose(H, ref, rtol=1e-11)


def test_long_chain_direct_sparse_path():
    s = force_chain(120, contact_force_N=0.1, geometry="zigzag")
    f = np.array([1e3, 1e4, 3e4])
    a = frf(s, f, input_dof=(10, "z"), output_dof=(50, "x"))
    b = frf(s, f, input_dof=(10, "z"), output_dof=(50, "x"), method="direct")
    np.testing.assert_allclose(a, b, rtol=1e-8)  # 1e-8: 354-DOF sparse LU vs modal sum


@pytest.mark.parametrize("method", ["modal", "direct"])
@pytest.mark.parametrize("kind", ["receptance", "accelerance"])
def test_frf_force_direction_and_all_outputs_equal_the_loop(method, kind):
    # One call with a force vector on particle 3 and every output = the superposition of
    # single-DOF calls (3 inputs × 18 outputs), the loop the new form replaces.
    f = np.linspace(0, 2e5, 41)
    p, d = 3, np.array([0.3, -0.5, 0.8])
    kw = dict(kind=kind, method=method)
    H = frf(ZIG, f, input_dof=(p, d), output_dof=None, **kw)
    loop = np.stack([sum(d[a] * frf(ZIG, f, input_dof=(p, ax), output_dof=o, **kw)
                         for a, ax in enumerate("xyz")) for o in range(ZIG.n_dof)], axis=1)
    assert H.shape == (f.size, ZIG.n_dof)
    # 1e-11 of the peak: the same sums in another order (modal) or one solve per frequency
    # instead of three (direct), cond ≲ 1e4
    assert np.max(np.abs(H - loop)) <= 1e-11 * np.max(np.abs(loop))
    one = frf(ZIG, f, input_dof=(p, d), output_dof=OUT, **kw)
    assert np.max(np.abs(one - loop[:, ZIG.dof(*OUT)])) <= 1e-11 * np.max(np.abs(loop))
    every = frf(ZIG, f, input_dof=IN, output_dof=None, **kw)
    single = np.stack([frf(ZIG, f, input_dof=IN, output_dof=o, **kw)
                       for o in range(ZIG.n_dof)], axis=1)
    assert np.max(np.abs(every - single)) <= 1e-11 * np.max(np.abs(single))


def test_frf_vector_input_truncated_with_residual_and_guards():
    f = np.array([0.0, 5e3, 2e4])
    d = np.array([0.0, 0.6, 0.8])
    H = frf(ZIG, f, input_dof=(3, d), output_dof=None, n_modes=6, residual=True)
    loop = np.stack([0.6 * frf(ZIG, f, input_dof=(3, "y"), output_dof=o, n_modes=6,
                               residual=True)
                     + 0.8 * frf(ZIG, f, input_dof=(3, "z"), output_dof=o, n_modes=6,
                                 residual=True) for o in range(ZIG.n_dof)], axis=1)
    # 1e-12 of the peak: round-off (the same static solve with another right-hand side)
    assert np.max(np.abs(H - loop)) <= 1e-12 * np.max(np.abs(loop))
    # at 0 Hz the residual makes the static answer exact: K⁻¹ f (dense solve, independent)
    force = np.zeros(ZIG.n_dof)
    force[[ZIG.dof(3, "y"), ZIG.dof(3, "z")]] = 0.6, 0.8
    np.testing.assert_allclose(H[0].real, np.linalg.solve(ZIG.K, force), rtol=1e-9)
    with pytest.raises(ValueError, match=r"input_dof direction must be a non-zero 3-vector"):
        frf(ZIG, f, input_dof=(3, [1.0, 0.0]), output_dof=None)
    with pytest.raises(ValueError, match=r"input_dof direction must be a non-zero 3-vector"):
        frf(ZIG, f, input_dof=(3, [0.0, 0.0, 0.0]), output_dof=None)
    with pytest.raises(ValueError, match=r"particle 0 is fixed"):
        frf(ZIG, f, input_dof=(0, d), output_dof=None)


@pytest.mark.slow
def test_1000_particle_chain_direct_with_modal_damping():
    # The direct FRF of a 2994-DOF chain with the default modal damping used to hand the
    # dense C to a sparse LU (~5 s per frequency); it now iterates on the sparse
    # Rayleigh-damped LU. Checked against the modal sum at every DOF at once, and at
    # ζ = 0.3 (slow contraction, ≤ 0.6 per step) against the modal sum too.
    chain = force_chain(1000, contact_force_N=0.1)
    f = np.array([0.0, 3e3, 2.9e4, 6e4])
    for zeta in (0.01, 0.3):
        s = chain.with_damping(ModalDamping(zeta))
        Hd = frf(s, f, input_dof=(400, [0.6, 0.0, 0.8]), output_dof=None, method="direct")
        Hm = frf(s, f, input_dof=(400, [0.6, 0.0, 0.8]), output_dof=None)
        # 1e-8 of each frequency's peak: both exact; round-off of a 2994-DOF solve
        # (cond(K) ~ 1e6) and of the modal sum (measured ≤ 1e-12)
        err = np.max(np.abs(Hd - Hm), axis=1) / np.max(np.abs(Hm), axis=1)
        assert np.all(err <= 1e-8), (zeta, err)


def test_iterative_modal_damped_solve_equals_the_dense_system():
    # 354 DOFs (> 300: the iterative path) against numpy's dense solve of the very system
    # K − ω²M + iωC with Structure.C, at a small and a large damping ratio.
    base = force_chain(120, contact_force_N=0.1, geometry="zigzag")
    f = np.array([1e3, 2.5e4, 7e4])
    for zeta in (1e-4, 0.3):
        s = base.with_damping(ModalDamping(zeta))
        Hd = frf(s, f, input_dof=(10, "z"), output_dof=None, method="direct")
        e = np.zeros(s.n_dof)
        e[s.dof(10, "z")] = 1.0
        for k, fk in enumerate(f):
            wk = 2 * np.pi * fk
            ref = np.linalg.solve(s.K - wk**2 * s.M + 1j * wk * s.C, e)
            # 1e-9 of the peak: two solves of one system, cond ≲ 1/ζ · cond(K)
            assert np.max(np.abs(Hd[k] - ref)) <= 1e-9 * np.max(np.abs(ref)), (zeta, fk)


@pytest.mark.parametrize("quantity", ["displacement", "velocity"])
def test_half_sine_fft_equals_closed_form_modal(quantity):
    kw = dict(pulse=PULSE, fs=2e6, n_samples=2000, input_dof=IN, output_dof=OUT,
              quantity=quantity)
    modal = half_sine_response(ZIG, **kw)
    fft = half_sine_response(ZIG, **kw, method="fft")
    # 1e-4: the bound (measured ~1e-10: the spectrum above fs/2 is tiny)
    assert np.max(np.abs(fft - modal)) <= 1e-4 * np.max(np.abs(modal))


def test_half_sine_closed_form_against_ode():
    T = COL.duration_s
    F0 = half_sine_peak(duration_s=T, impulse_Ns=COL.impulse_Ns)
    t = np.arange(600) / 2e6
    ref = _ode(ZIG, lambda x: F0 * math.sin(math.pi * x / T) if x <= T else 0.0, t,
               ZIG.dof(*IN), ZIG.dof(*OUT), max_step=T / 8)
    x = half_sine_response(ZIG, pulse=HalfSinePulse(T, peak_force_N=F0), fs=2e6,
                           n_samples=600, input_dof=IN, output_dof=OUT)
    # 1e-7: the integrator's tolerance (rtol 1e-11 accumulated over ~60 periods)
    assert np.max(np.abs(x - ref)) <= 1e-7 * np.max(np.abs(ref))


def test_piecewise_linear_exact_against_ode(rng):
    fs = 1e6
    force = friction_force(fs=fs, rms_force_N=1e-3, band_Hz=(1e4, 4e5), rng=rng)
    force = np.concatenate([force, np.zeros(200)])
    t = np.arange(force.size) / fs
    for q in ("displacement", "velocity"):
        ref = _ode(ZIG, lambda x: np.interp(x, t, force), t, ZIG.dof(*IN), ZIG.dof(*OUT), q,
                   max_step=1 / fs)
        x = respond(ZIG, force, fs=fs, input_dof=IN, output_dof=OUT, quantity=q)
        # 1e-7: integrator tolerance; the recursion itself is exact for linear segments
        assert np.max(np.abs(x - ref)) <= 1e-7 * np.max(np.abs(ref))


def test_acceleration_is_equation_of_motion():
    # single free sphere: a = (f − c v − k x)/m exactly, checked on the tetrahedron z axis
    s = tetrahedron(contact_force_N=0.1, damping=ModalDamping(0.03))
    force = np.sin(np.linspace(0, 3, 300)) ** 2 * 1e-3
    kw = dict(fs=5e6, input_dof=(3, "z"), output_dof=(3, "z"))
    x, v, a = (respond(s, force, quantity=q, **kw) for q in
               ("displacement", "velocity", "acceleration"))
    k, m = s.K[2, 2], s.mass_vector[2]
    c = 2 * 0.03 * math.sqrt(k * m)
    # 1e-11: round-off of the recursion and of the cancellation in f − c v − k x
    # (measured 3.6e-13)
    np.testing.assert_allclose(a, (force - c * v - k * x) / m, atol=1e-11 * np.abs(a).max())


def test_impulse_response_closed_form():
    s = tetrahedron(contact_force_N=0.1, damping=ModalDamping(0.05))
    k, m = s.K[2, 2], s.mass_vector[2]
    wn = math.sqrt(k / m)
    wd = wn * math.sqrt(1 - 0.05**2)
    t = np.arange(500) / 2e6
    h = np.exp(-0.05 * wn * t) * np.sin(wd * t) / (m * wd)
    x = impulse_response(s, fs=2e6, n_samples=500, input_dof=(3, "z"), output_dof=(3, "z"))
    np.testing.assert_allclose(x, h, atol=1e-12 * np.abs(h).max())  # exact recursion


def test_fft_wraparound_guard():
    force = np.zeros(400)
    force[1] = 1e-3
    kw = dict(fs=2e6, input_dof=IN, output_dof=OUT)
    with pytest.raises(ValueError, match=r"give at least \d+ samples"):
        respond(ZIG, force, method="fft", fft=FFTOptions(wraparound="raise"), **kw)
    padded = respond(ZIG, force, method="fft", **kw)
    # the padded FFT agrees with the exact recursion up to the band-limited reading of the
    # sampled input: compare at a well-sampled (fs ≫ f_max) level of 1e-2 (measured 1.2e-3)
    exact = respond(ZIG, force, **kw)
    assert np.max(np.abs(padded - exact)) < 1e-2 * np.max(np.abs(exact))
    with pytest.raises(ValueError, match="undamped mode never rings down"):
        respond(ZIG.with_damping(ModalDamping(0.0)), force, method="fft", **kw)
    with pytest.raises(ValueError, match="Unknown wraparound 'wrap'"):
        FFTOptions(wraparound="wrap")
    with pytest.raises(ValueError, match="ringdown_tol must be finite and > 0"):
        FFTOptions(ringdown_tol=0.0)
    with pytest.raises(ValueError, match="pulse must be of type HalfSinePulse"):
        half_sine_response(ZIG, pulse=COL, fs=2e6, n_samples=10, input_dof=IN, output_dof=OUT)


def test_alias_warning_names_lost_modes():
    fs = 1.2e5  # Nyquist 60 kHz, below the upper modes of the chain
    lost = ZIG.modes().frequencies_Hz > fs / 2
    with pytest.warns(ResonanceAliasWarning, match=r"mode \d+ \(\d") as rec:
        half_sine_response(ZIG, pulse=PULSE, fs=fs, n_samples=100, input_dof=IN,
                           output_dof=OUT)
    assert str(rec[0].message).count("mode ") == lost.sum()


@pytest.mark.parametrize("zeta", [1e-6, 1e-7])
def test_fft_padding_refused_before_allocating(zeta):
    # ζ = 1e-6 used to pad silently to GBs, ζ = 1e-7 died with ArrayMemoryError; now the
    # padded length is checked against FFTOptions.max_samples before anything is allocated.
    import tracemalloc

    from models.grain.response import FFT_MAX_SAMPLES, ringdown_samples

    s = ZIG.with_damping(ModalDamping(zeta))
    s.modes()  # cached first: only the response call is measured
    kw = dict(pulse=PULSE, fs=2e6, n_samples=400, input_dof=IN, output_dof=OUT, method="fft")
    need = 400 + ringdown_samples(s, fs=2e6, input_dof=IN, output_dof=OUT)
    assert need > FFT_MAX_SAMPLES  # the case is one that must be refused
    tracemalloc.start()
    with pytest.raises(ValueError, match=r"would pad the record of 400 samples to (\d+) "
                                         r"samples .* above max_samples=16777216; use "
                                         r"method='modal'") as err:
        half_sine_response(s, **kw)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 2**20  # 1 MiB: nothing of the size of the padded record (> 100 MiB)
    # the length it names is the ring-down length, rounded up to a fast FFT size (≤ 2x)
    named = int(str(err.value).split(" samples to ")[1].split()[0])
    assert need <= named < 2 * need
    # the modal method answers the same question without padding
    assert np.all(np.isfinite(half_sine_response(s, **{**kw, "method": "modal"})))
    with pytest.raises(ValueError, match=r"max_samples must be an integer ≥ 1, got 0"):
        FFTOptions(max_samples=0)


def test_fft_padding_limit_is_the_option():
    # Just below and at the padded length of a default-damped case (ζ = 1 %), so the limit
    # is exactly the option: the run at the limit equals the default run bit for bit.
    from scipy.fft import next_fast_len

    from models.grain.response import ringdown_samples

    kw = dict(pulse=PULSE, fs=2e6, n_samples=400, input_dof=IN, output_dof=OUT, method="fft")
    padded = next_fast_len(400 + ringdown_samples(ZIG, fs=2e6, input_dof=IN, output_dof=OUT),
                           real=True)
    with pytest.raises(ValueError, match=rf"to {padded} samples"):
        half_sine_response(ZIG, **kw, fft=FFTOptions(max_samples=padded - 1))
    at = half_sine_response(ZIG, **kw, fft=FFTOptions(max_samples=padded))
    assert np.array_equal(at, half_sine_response(ZIG, **kw))


@pytest.mark.parametrize("quantity", ["displacement", "velocity", "acceleration"])
def test_alias_warning_says_fft_drops_the_modes_and_by_how_much(quantity):
    # fs/2 = 60 kHz is below 8 of the chain's 18 modes. The exact (modal) samples are the
    # truth; the FFT output misses those modes' ringing. The warning must say so and give the
    # size of the damage, which must match the real error of the FFT output.
    fs = 1.2e5
    kw = dict(pulse=PULSE, fs=fs, n_samples=400, input_dof=IN, output_dof=OUT,
              quantity=quantity)
    with pytest.warns(ResonanceAliasWarning, match=r"the samples are exact.*appear aliased"):
        exact = half_sine_response(ZIG, **kw)
    with pytest.warns(ResonanceAliasWarning, match=r"method='fft' .* drops their ringing: "
                                                   r"their own response peaks at ([\d.]+) % "
                                                   r"of this output's peak") as rec:
        fft = half_sine_response(ZIG, **kw, method="fft")
    msg = str(rec[0].message)
    stated = float(msg.split("peaks at ")[1].split(" %")[0]) / 100
    err = np.max(np.abs(fft - exact)) / np.max(np.abs(fft))
    assert err > 0.05  # the FFT output really is wrong here (measured 8–66 %)
    # factor 2: the stated share is the lost modes' own response, the error is that minus
    # the part of it the FFT keeps below fs/2 (measured ratios 0.9–1.4)
    assert stated / 2 <= err <= 2 * stated
    assert "use method='modal'" in msg
    assert msg.count("mode ") == np.count_nonzero(ZIG.modes().frequencies_Hz > fs / 2)


def test_static_contact_force_change_closed_form():
    # Tetrahedron, vertical force F on the apex: each contact's normal stretches by
    # u cos θ (cos θ = √(2/3)) with u = F / (2 k_n + k_t), so Δf_n = k_n √(2/3) F/(2k_n + k_t);
    # with k_t = 0 that is the statics of three struts, F/√6. Upward force: separation (> 0).
    from models.grain.response import static_contact_force_change

    for tangential in ("mindlin", "none"):
        t = tetrahedron(contact_force_N=0.1, tangential=tangential)
        kn, kt = t.k_n_N_per_m[0], t.k_t_N_per_m[0]
        dF = static_contact_force_change(t, input_dof=(3, "z"), force_N=2.0)
        # 1e-12: closed form vs modal sum of a 3-DOF system, round-off
        np.testing.assert_allclose(dF, kn * math.sqrt(2 / 3) * 2.0 / (2 * kn + kt), rtol=1e-12)
    np.testing.assert_allclose(dF, 2.0 / math.sqrt(6), rtol=1e-12)  # k_t = 0: statics
    # the zig-zag chain against a dense solve of K u = f (independent of the modes)
    i = ZIG.dof(*IN)
    u = np.zeros(3 * ZIG.n_particles)
    u[ZIG.free_dofs] = np.linalg.solve(ZIG.K, np.eye(ZIG.n_dof)[i] * 0.3)
    ref = ZIG.k_n_N_per_m * (ZIG.H @ u)[0::3]
    # 1e-9 of the largest change: modal sum vs solve, cond(K) ~ 1e2
    got = static_contact_force_change(ZIG, input_dof=IN, force_N=0.3)
    assert np.max(np.abs(got - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_pulse_above_contact_preload_warns():
    # A vertical pulse on the apex changes each contact by k_n √(2/3) F0/(2k_n + k_t)
    # (closed form above); it warns exactly when that exceeds the 1 mN preload.
    import warnings

    from models.grain.contact import ContactPreloadWarning

    t = tetrahedron(contact_force_N=1e-3)
    kn, kt = t.k_n_N_per_m[0], t.k_t_N_per_m[0]
    limit = 1e-3 * (2 * kn + kt) / (kn * math.sqrt(2 / 3))  # peak force of ratio 1
    kw = dict(fs=2e6, n_samples=50, input_dof=(3, "z"), output_dof=(3, "z"))
    with pytest.warns(ContactPreloadWarning, match=r"changes the normal force of contact 0 "
                                                   r"\(particles 3–0\) by .* its static "
                                                   r"preload 0.001 N: the contact opens"):
        half_sine_response(t, pulse=HalfSinePulse(1e-5, peak_force_N=1.01 * limit), **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContactPreloadWarning)  # 1 % below: silent
        half_sine_response(t, pulse=HalfSinePulse(1e-5, peak_force_N=0.99 * limit), **kw)


def test_half_sine_spectrum_matches_dft_of_time_response():
    fs, n = 1e6, 2**16  # 65 ms: the slowest mode (ζω ≈ 800/s) rings down to e^-50
    x = half_sine_response(ZIG, pulse=PULSE, fs=fs, n_samples=n, input_dof=IN, output_dof=OUT)
    f = np.fft.rfftfreq(n, 1 / fs)
    dft = np.fft.rfft(x) / fs
    Y = half_sine_response_spectrum(ZIG, f, pulse=PULSE, input_dof=IN, output_dof=OUT)
    band = f < 2e5
    # 1e-6 of the peak: aliasing of the f^-4 tail folded from above fs/2
    assert np.max(np.abs(dft[band] - Y[band])) <= 1e-6 * np.max(np.abs(Y))
    f2, Y2 = force_response_spectrum(ZIG, np.eye(1, 64)[0], fs=fs, input_dof=IN,
                                     output_dof=OUT)
    np.testing.assert_allclose(Y2, frf(ZIG, f2, input_dof=IN, output_dof=OUT) / fs,
                               rtol=1e-14)  # a unit sample's DFT is 1


def test_zero_modes_in_time_and_frequency():
    # straight chain, k_t = 0: a transverse force moves only its sphere, as a free mass
    s = force_chain(6, contact_force_N=0.1, tangential="none")
    m = s.masses_kg[2]
    fs, n, F = 1e6, 200, 1e-3
    x = respond(s, np.full(n, F), fs=fs, input_dof=(2, "x"), output_dof=(2, "x"))
    t = np.arange(n) / fs
    # exact for a constant force: x = F t² / (2 m); 1e-9 round-off of the recursion
    np.testing.assert_allclose(x, F * t**2 / (2 * m), rtol=1e-9, atol=1e-22)
    other = respond(s, np.full(n, F), fs=fs, input_dof=(2, "x"), output_dof=(3, "x"))
    assert np.max(np.abs(other)) <= 1e-12 * np.max(np.abs(x))  # decoupled neighbours
    H = frf(s, [1e3, 1e4], input_dof=(2, "x"), output_dof=(2, "x"))
    # free mass: H = −1/(m ω²); 1e-12: round-off of the modal sum (measured 2e-16)
    np.testing.assert_allclose(H, -1 / (m * (2 * np.pi * np.array([1e3, 1e4])) ** 2),
                               rtol=1e-12)
    with pytest.raises(ValueError, match=r"zero \(rigid or mechanism\) mode and 0 Hz"):
        frf(s, [0.0], input_dof=(2, "x"), output_dof=(2, "x"))  # static: infinite
    sr = s.with_damping(RayleighDamping(alpha_per_s=100.0))  # damped, still infinite at 0 Hz
    with pytest.raises(ValueError, match=r"zero \(rigid or mechanism\) mode and 0 Hz"):
        frf(sr, [0.0, 1e3], input_dof=(2, "x"), output_dof=(2, "x"), method="direct")
    with pytest.raises(ValueError, match="never rings down"):
        respond(sr, np.ones(50), fs=fs, input_dof=(2, "x"), output_dof=(2, "x"), method="fft")



def _van_loan(om, c, h):
    """Reference (Φ, u, v) from scipy's expm of the 4×4 augmented generator (y, f, ḟ)."""
    from scipy.linalg import expm

    G = np.zeros((4, 4))
    G[0, 1], G[1, 0], G[1, 1], G[1, 2], G[2, 3] = 1.0, -(om**2), -c, 1.0, 1.0
    E = expm(G * h)
    return np.column_stack([E[:2, :2], E[:2, 2] - E[:2, 3] / h, E[:2, 3] / h])


def _stacked(Phi, u, v):
    return np.concatenate([Phi, u[..., None], v[..., None]], axis=-1)  # [Φ | u | v]


def _colwise(got, ref):
    """Largest error of each column of [Φ | u | v] relative to that column's size."""
    return np.max(np.max(np.abs(got - ref), axis=0) / np.max(np.abs(ref), axis=0))


# ωh from zero modes to aliased ones; ζ from undamped through (near-)critical to heavy.
# This reaches all three closed forms: the series (ρh ≤ 2: ωh ≤ 1.9 unless ζ is large),
# the overdamped eigen-expansion (ζ ≥ 1.5 at ωh ≥ 2.1; ζ = 30 at ωh ≥ 0.22) and cos/sin
# with the equation-of-motion step response (ζ ≤ 1 + 1e-9 at ωh ≥ 2.1; ζ = 1 ± 1e-9
# only differ from ζ = 1 in the last digits of ω_d² = ω² − σ²).
@pytest.mark.parametrize("wh", [0.0, 1e-3, 0.22, 1.9, 2.1, 3.1, 6.0])
@pytest.mark.parametrize("zeta", [0.0, 1e-6, 0.02, 0.5, 1 - 1e-9, 1.0, 1 + 1e-9, 1.5, 30.0])
def test_propagator_equals_expm(wh, zeta):
    from models.grain._modal_time import propagator

    # dimensionless (h = 1): Φ, u, v depend on ωh and ch only
    got = _stacked(*propagator([wh], [2 * zeta * wh], 1.0))[0]
    ref = _van_loan(wh, 2 * zeta * wh, 1.0)
    # 1e-12 per column: expm's own error here is ≤ 1e-13 (measured against 40-digit
    # mpmath, which the closed forms match to 1e-14; expm drifts to 1e-12 by ωh ~ 12)
    assert _colwise(got, ref) <= 1e-12


@pytest.mark.parametrize("ch", [1e-3, 0.5, 2.5, 40.0])
def test_propagator_zero_mode_with_damping(ch):
    # ω = 0 with c > 0 (a zero mode under Rayleigh α): eigenvalues 0 and −c
    from models.grain._modal_time import propagator

    got = _stacked(*propagator([0.0], [ch], 1.0))[0]
    ref = _van_loan(0.0, ch, 1.0)
    assert _colwise(got, ref) <= 1e-12  # 1e-12: as above


def test_propagator_physical_units():
    # the chain's modes at 2 MHz and a ζ = 1 ± 1e-9 pair, compared in the scaled state
    # (q, h q̇) and force h² f where the reference is O(1) (expm of the raw G h is not:
    # its entries span h = 5e-7 to ω²h ~ 1e5)
    from models.grain._modal_time import propagator

    m = ZIG.modes()
    h = 5e-7
    om = np.concatenate([m.omega_rad_s, [3e6, 3e6]])
    c = np.concatenate([m.damping_per_s, 2 * 3e6 * np.array([1 - 1e-9, 1 + 1e-9])])
    Phi, u, v = propagator(om, c, h)
    D, Dinv = np.diag([1.0, h]), np.diag([1.0, 1 / h])
    for r in range(om.size):
        got = np.column_stack([D @ Phi[r] @ Dinv, D @ u[r] / h**2, D @ v[r] / h**2])
        ref = _van_loan(om[r] * h, c[r] * h, 1.0)
        assert _colwise(got, ref) <= 1e-12  # as above


@pytest.mark.parametrize("damping", [ModalDamping(1e-6), ModalDamping(1.0), ModalDamping(3.0),
                                     RayleighDamping(alpha_per_s=3e5, beta_s=1e-6)])
@pytest.mark.parametrize("quantity", ["displacement", "velocity", "acceleration"])
def test_recursion_equals_state_stepping(damping, quantity, rng):
    # an independent evaluation: expm propagators and explicit state steps for every mode
    # y_{k+1} = Φ y_k + u f_k + v f_{k+1}, against the IIR filters of the output
    s = ZIG.with_damping(damping)
    fs, n = 2e6, 300
    x = rng.standard_normal(n)
    m = s.modes()
    g = m.shapes[s.dof(*OUT)] * m.shapes[s.dof(*IN)]
    y = np.zeros((m.omega_rad_s.size, 2))
    ref = np.zeros(n)
    E = [_van_loan(w, c, 1 / fs) for w, c in zip(m.omega_rad_s, m.damping_per_s, strict=True)]
    row = {"displacement": [1.0, 0.0], "velocity": [0.0, 1.0]}.get(quantity)
    row = -np.column_stack([m.omega_rad_s**2, m.damping_per_s]) if row is None else row
    feed = g.sum() if quantity == "acceleration" else 0.0  # q̈ = −ω²q − cq̇ + f
    for k in range(n):
        ref[k] = g @ np.sum(row * y, axis=1) + feed * x[k]
        if k + 1 < n:
            y = np.array([e[:, :2] @ yr + e[:, 2] * x[k] + e[:, 3] * x[k + 1]
                          for e, yr in zip(E, y, strict=True)])
    got = respond(s, x, fs=fs, input_dof=IN, output_dof=OUT, quantity=quantity)
    # 1e-10: round-off of the two recursions (the IIR form amplifies it by ~1/(ζωh))
    assert np.max(np.abs(got - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_impulse_response_equals_state_stepping():
    # the free recursion (also the half-sine's ring-down) for ζ = 1 and ζ = 3 modes
    for zeta in (1.0, 3.0):
        s = ZIG.with_damping(ModalDamping(zeta))
        m = s.modes()
        g = m.shapes[s.dof(*OUT)] * m.shapes[s.dof(*IN)]
        h, n = 5e-7, 200
        Phi = [_van_loan(w, c, h)[:, :2] for w, c in zip(m.omega_rad_s, m.damping_per_s,
                                                         strict=True)]
        y = np.array([[0.0, 1.0]] * len(Phi))
        ref = np.empty(n)
        for k in range(n):
            ref[k] = g @ y[:, 1]
            y = np.array([P @ yr for P, yr in zip(Phi, y, strict=True)])
        got = impulse_response(s, fs=1 / h, n_samples=n, input_dof=IN, output_dof=OUT,
                               quantity="velocity")
        assert np.max(np.abs(got - ref)) <= 1e-10 * np.max(np.abs(ref))  # round-off
