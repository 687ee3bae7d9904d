"""Gaps found by mutation testing of ``models.grain.response`` (docs/mutation.md).

References: linearity of the response in the input force and in the modes (a vector input
is the sum of its components; the lost modes' own response is the full modal response
minus the one truncated to the kept modes), explicit modal sums written here from the
structure's modes, and the exact text of every message.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest

from models.grain.excitation import HalfSinePulse
from models.grain.response import (
    FFTOptions,
    ResonanceAliasWarning,
    force_response_spectrum,
    frf,
    half_sine_response,
    half_sine_response_spectrum,
    impulse_response,
    respond,
    ringdown_samples,
)
from models.grain.structures import force_chain
from tests.models.grain._zigzag import IN, OUT, PULSE, ZIG

Q3 = "displacement, velocity, acceleration"


def _raises(msg, fn, *args, **kw):
    """``fn`` raises ValueError whose message *starts with* ``msg`` (taken literally)."""
    with pytest.raises(ValueError, match="^" + re.escape(msg)):
        fn(*args, **kw)


def test_every_bad_argument_is_named():
    x = np.ones(8)
    kw = dict(input_dof=IN, output_dof=OUT)
    _raises("force_N must be 1-D, got shape (2, 2)", respond, ZIG, np.ones((2, 2)), fs=1e6, **kw)
    _raises("force_N holds a non-finite value at flat index 1", respond, ZIG, [0.0, np.nan],
            fs=1e6, **kw)
    _raises("fs must be finite and > 0, got 0", respond, ZIG, x, fs=0.0, **kw)
    _raises(f"Unknown quantity 'jerk', must be one of: {Q3}", respond, ZIG, x, fs=1e6,
            quantity="jerk", **kw)
    _raises("Unknown method 'exact', must be one of: modal, fft", respond, ZIG, x, fs=1e6,
            method="exact", **kw)
    _raises("fft must be of type FFTOptions, got 'pad'", respond, ZIG, x, fs=1e6, fft="pad",
            **kw)
    hs = dict(pulse=PULSE, fs=1e6, n_samples=10, **kw)
    _raises("pulse must be of type HalfSinePulse, got 1.0", half_sine_response, ZIG,
            **{**hs, "pulse": 1.0})
    _raises("fs must be finite and > 0, got -1", half_sine_response, ZIG, **{**hs, "fs": -1.0})
    _raises("n_samples must be an integer ≥ 1, got 0", half_sine_response, ZIG,
            **{**hs, "n_samples": 0})
    _raises(f"Unknown quantity 'force', must be one of: {Q3}", half_sine_response, ZIG,
            **hs, quantity="force")
    _raises("Unknown method 'direct', must be one of: modal, fft", half_sine_response, ZIG,
            **hs, method="direct")
    _raises("fft must be of type FFTOptions, got None", half_sine_response, ZIG, **hs, fft=None)
    ir = dict(fs=1e6, n_samples=10, **kw)
    _raises("fs must be finite and > 0, got 0", impulse_response, ZIG, **{**ir, "fs": 0.0})
    _raises("n_samples must be an integer ≥ 1, got 2.5", impulse_response, ZIG,
            **{**ir, "n_samples": 2.5})
    _raises(f"Unknown quantity 'strain', must be one of: {Q3}", impulse_response, ZIG, **ir,
            quantity="strain")
    _raises("pulse must be of type HalfSinePulse, got 'x'", half_sine_response_spectrum, ZIG,
            [1e3], pulse="x", **kw)
    _raises("force_N must be 1-D, got shape ()", force_response_spectrum, ZIG, 1.0, fs=1e6, **kw)
    _raises("fs must be finite and > 0, got 0", force_response_spectrum, ZIG, x, fs=0, **kw)
    _raises("nfft must be an integer ≥ 1, got 0", force_response_spectrum, ZIG, x, fs=1e6,
            nfft=0, **kw)
    _raises("Unknown kind 'compliance', must be one of: receptance, mobility, accelerance",
            frf, ZIG, [1e3], kind="compliance", **kw)
    _raises("Unknown method 'fft', must be one of: modal, direct", frf, ZIG, [1e3],
            method="fft", **kw)
    _raises("freqs_Hz must be ≥ 0, got -1.0", frf, ZIG, [1.0, -1.0], **kw)
    _raises("freqs_Hz holds a non-finite value at flat index 0", frf, ZIG, [np.inf], **kw)
    _raises("n_modes and residual apply to method='modal' only", frf, ZIG, [1e3],
            method="direct", n_modes=3, **kw)
    _raises("n_modes and residual apply to method='modal' only", frf, ZIG, [1e3],
            method="direct", residual=True, **kw)
    _raises("n_modes must be ≤ 18 (the number of DOFs), got 19", frf, ZIG, [1e3], n_modes=19,
            **kw)
    _raises("n_modes must be ≤ 18 (the number of DOFs), got 19", frf, ZIG, [1e3], n_modes=19,
            input_dof=(3, [1.0, 0, 0]), output_dof=None)
    _raises("n_modes must be an integer ≥ 1, got 0", frf, ZIG, [1e3], n_modes=0, **kw)
    _raises("n_modes must be an integer ≥ 1, got 0", frf, ZIG, [1e3], n_modes=0,
            input_dof=(3, [1.0, 0, 0]), output_dof=None)
    _raises("DOF index must lie in 0..17, got 18", frf, ZIG, [1e3], input_dof=0, output_dof=18)
    _raises("DOF index must lie in 0..17, got -1", frf, ZIG, [1e3], input_dof=-1, output_dof=0)
    _raises("fs must be finite and > 0, got 0", ringdown_samples, ZIG, fs=0.0)


def test_fft_options_are_validated_and_stored_as_given_types():
    o = FFTOptions(wraparound="raise", ringdown_tol=1e-6, max_samples=1e3)
    assert o.wraparound == "raise"
    assert o.ringdown_tol == 1e-6
    assert o.max_samples == 1000
    assert type(FFTOptions(ringdown_tol=1).ringdown_tol) is float
    assert type(o.max_samples) is int
    assert FFTOptions().max_samples == 2**24
    assert FFTOptions().ringdown_tol == 1e-8
    assert FFTOptions().wraparound == "pad"
    _raises("Unknown wraparound 'wrap', must be one of: pad, raise", FFTOptions, "wrap")
    _raises("ringdown_tol must be finite and > 0, got 0", FFTOptions, ringdown_tol=0.0)
    _raises("max_samples must be an integer ≥ 1, got 1.5", FFTOptions, max_samples=1.5)


def test_vector_input_with_residual_at_one_output_is_the_sum_of_its_components():
    f = np.array([0.0, 5e3, 2e4])
    for o in (0, 7, 17):
        H = frf(ZIG, f, input_dof=(3, [0.0, 0.6, 0.8]), output_dof=o, n_modes=5,
                residual=True)
        ref = sum(w * frf(ZIG, f, input_dof=(3, a), output_dof=o, n_modes=5, residual=True)
                  for w, a in ((0.6, "y"), (0.8, "z")))
        assert H.shape == (3,)
        # 1e-12 of the peak: the same modal sums and static solve, in another order
        assert np.max(np.abs(H - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_truncated_frf_is_the_explicit_sum_of_the_kept_modes():
    m = ZIG.modes()
    i, o = ZIG.dof(*IN), ZIG.dof(*OUT)
    f = np.array([0.0, 1e4, 3e4])
    w = 2 * np.pi * f
    for k in (1, 4):
        ref = sum(m.shapes[o, r] * m.shapes[i, r]
                  / (m.omega_rad_s[r] ** 2 - w**2 + 1j * w * m.damping_per_s[r])
                  for r in range(k))
        H = frf(ZIG, f, input_dof=IN, output_dof=OUT, n_modes=k)
        Hv = frf(ZIG, f, input_dof=(IN[0], [1.0, 0.0, 0.0]), output_dof=OUT, n_modes=k)
        # 1e-12: the same sum, round-off only
        np.testing.assert_allclose(H, ref, rtol=1e-12)
        np.testing.assert_allclose(Hv, ref, rtol=1e-12)


def test_respond_keeps_n_modes_in_both_methods():
    from models.grain.structures import ModalDamping

    s = ZIG.with_damping(ModalDamping(0.2))  # rings down fast: a short FFT padding
    fs = 2e6
    t = np.arange(400) / fs
    T = 40 / fs  # a smooth, well-sampled pulse: the FFT and the exact recursion agree
    x = np.where(t < T, np.sin(np.pi * t / T) ** 2, 0.0)
    full = respond(s, x, fs=fs, input_dof=IN, output_dof=OUT)
    for k in (1, 3):
        modal = respond(s, x, fs=fs, input_dof=IN, output_dof=OUT, n_modes=k)
        fft = respond(s, x, fs=fs, input_dof=IN, output_dof=OUT, n_modes=k, method="fft")
        gap = np.max(np.abs(modal - full))
        assert gap > 0.05 * np.max(np.abs(full))  # truncation really changes the output
        # 1e-3 of the peak: the FFT reads the force as band-limited, the recursion as
        # piecewise linear; for this 40-sample pulse they differ by ~1e-5 (measured)
        assert np.max(np.abs(fft - modal)) <= 1e-3 * np.max(np.abs(modal))


@pytest.mark.parametrize("quantity", ["displacement", "velocity"])
def test_respond_fft_states_the_lost_modes_share_exactly(quantity):
    fs = 1.2e5
    om = ZIG.modes().omega_rad_s
    kept = int(np.count_nonzero(om / (2 * np.pi) <= fs / 2))
    assert 0 < kept < om.size
    x = np.zeros(300)
    x[:3] = [0.0, 1.0, 0.0]  # a triangle pulse, exact for the piecewise-linear recursion
    kw = dict(fs=fs, input_dof=IN, output_dof=OUT, quantity=quantity)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResonanceAliasWarning)
        full = respond(ZIG, x, **kw)
    low = respond(ZIG, x, **kw, n_modes=kept)  # no mode above fs/2: no warning
    with pytest.warns(ResonanceAliasWarning, match="drops their ringing") as rec:
        y = respond(ZIG, x, **kw, method="fft")
    stated = float(str(rec[0].message).split("peaks at ")[1].split(" %")[0]) / 100
    # the lost modes' own exact response is full − low (linearity in the modes); 2e-3: the
    # message rounds to 3 significant digits
    share = np.max(np.abs(full - low)) / np.max(np.abs(y))
    assert stated == pytest.approx(share, rel=2e-3)


def test_ringdown_samples_closed_form_and_contributing_modes_only():
    import math

    from models.grain.structures import ModalDamping

    s = force_chain(5, contact_force_N=0.1, damping=ModalDamping(0.02))  # straight, 3 free
    kn, kt, m = s.k_n_N_per_m[0], s.k_t_N_per_m[0], s.masses_kg[0]
    sin1 = math.sin(math.pi / 8)  # lowest mode of a fixed–fixed chain of 3 masses
    w_axial, w_trans = 2 * math.sqrt(kn / m) * sin1, 2 * math.sqrt(kt / m) * sin1
    fs, tol = 1e6, 1e-6

    def need(w):  # t = ln(1/tol) / (c/2), c = 2 ζ ω
        return math.ceil(math.log(1 / tol) / (0.02 * w) * fs)

    # all modes: the slowest is the lowest transverse one (k_t < k_n)
    assert ringdown_samples(s, fs=fs, tol=tol) == need(w_trans)
    # z to z on a straight chain: only the axial modes contribute
    zz = dict(input_dof=(2, "z"), output_dof=(1, "z"))
    assert ringdown_samples(s, fs=fs, tol=tol, **zz) == need(w_axial)
    assert need(w_axial) < need(w_trans)
    # one DOF alone selects nothing: all modes
    assert ringdown_samples(s, fs=fs, tol=tol, input_dof=(2, "z")) == need(w_trans)
    assert ringdown_samples(s, fs=fs, tol=tol, output_dof=(2, "z")) == need(w_trans)
    # default tol 1e-8
    assert ringdown_samples(s, fs=fs) == math.ceil(math.log(1e8) / (0.02 * w_trans) * fs)
    _raises("a zero (rigid or mechanism) mode never rings down (its displacement drifts), so "
            "the FFT would wrap around — use method='modal'", ringdown_samples,
            force_chain(5, contact_force_N=0.1, tangential="none"), fs=fs)
    _raises("an undamped mode never rings down; the FFT method needs damping in every "
            "contributing mode — use method='modal'", ringdown_samples,
            s.with_damping(ModalDamping(0.0)), fs=fs)


def test_fft_share_of_a_zero_output_is_infinite():
    # no force, modes above fs/2: the FFT output is 0, the lost modes' share is inf
    with pytest.warns(ResonanceAliasWarning, match=r"peaks at inf % of this output's peak"):
        y = respond(ZIG, np.zeros(64), fs=1.2e5, input_dof=IN, output_dof=OUT, method="fft")
    np.testing.assert_array_equal(y, 0.0)


def test_residual_needs_a_non_singular_stiffness():
    loose = force_chain(5, contact_force_N=0.1, tangential="none")
    msg = ("residual=True needs a non-singular K, but the structure has zero modes (k_t = 0 "
           "or an unfixed particle)")
    _raises(msg, frf, loose, [1e3], input_dof=(2, "z"), output_dof=(2, "z"), n_modes=8,
            residual=True)
    _raises(msg, frf, loose, [1e3], input_dof=(2, [0, 0, 1.0]), output_dof=None, n_modes=8,
            residual=True)


def test_fft_lengths_pad_to_the_contributing_ringdown():
    from scipy.fft import next_fast_len

    from models.grain.response import _FFT_BYTES_PER_SAMPLE, _fft_lengths
    from models.grain.structures import ModalDamping

    s = force_chain(5, contact_force_N=0.1, damping=ModalDamping(0.05))
    fs, zz = 1e6, ((2, "z"), (1, "z"))  # z to z: the axial modes only
    opts = FFTOptions(ringdown_tol=1e-4)
    need = 300 + ringdown_samples(s, fs=fs, tol=1e-4, input_dof=zz[0], output_dof=zz[1])
    assert need != 300 + ringdown_samples(s, fs=fs, tol=1e-4)  # the DOFs matter here
    assert need != 300 + ringdown_samples(s, fs=fs, input_dof=zz[0], output_dof=zz[1])
    # "pad" pads by the whole ring-down, wherever the input ends
    for end in (0, 1, 300):
        assert _fft_lengths(s, 300, fs, opts, *zz, end=end) == next_fast_len(need, real=True)
    # "raise": the message gives the length needed, in samples and seconds: the input's
    # end plus the ring-down
    exact = FFTOptions(ringdown_tol=1e-4, wraparound="raise")
    ring = need - 300
    _raises(f"FFTOptions(wraparound='raise'): the record of 300 samples is shorter than the "
            f"input (7 samples) plus the response's ring-down ({ring} samples to decay by "
            f"ringdown_tol=0.0001): the FFT would wrap around; give at least {7 + ring} "
            f"samples ({(7 + ring) / fs:.4g} s) or use FFTOptions(wraparound='pad')",
            _fft_lengths, s, 300, fs, exact, *zz, end=7)
    # padding above max_samples: the length, duration and memory it would take
    padded = next_fast_len(need, real=True)
    lim = FFTOptions(ringdown_tol=1e-4, max_samples=padded - 1)
    gib = padded * _FFT_BYTES_PER_SAMPLE / 2**30
    _raises(f"FFTOptions(wraparound='pad') would pad the record of 300 samples to {padded} "
            f"samples ({padded / fs:.4g} s, ~{gib:.3g} GiB) for the slowest mode to ring "
            f"down, above max_samples={padded - 1}; use method='modal' (exact, no padding), "
            "raise FFTOptions(max_samples=...) or ringdown_tol, or add damping",
            _fft_lengths, s, 300, fs, lim, *zz, end=1)


def test_fft_raise_accepts_the_record_length_it_asks_for():
    # "raise" asks for the input's end plus the ring-down; the record zero-padded to that
    # length is accepted (it failed for every record before the fix: need = n + ring-down)
    from models.grain.structures import ModalDamping

    s = force_chain(5, contact_force_N=0.1, damping=ModalDamping(0.05))
    kw = dict(fs=1e6, input_dof=(2, "z"), output_dof=(1, "z"), method="fft")
    raising = FFTOptions(wraparound="raise")
    x = np.zeros(50)
    x[:40] = np.hanning(42)[1:-1]  # a smooth force, non-zero up to sample 39
    with pytest.raises(ValueError, match="give at least") as err:
        respond(s, x, **kw, fft=raising)
    asked = int(str(err.value).split("give at least ")[1].split()[0])
    ring = ringdown_samples(s, fs=1e6, input_dof=(2, "z"), output_dof=(1, "z"))
    assert asked == 40 + ring  # one past the last non-zero sample, plus the ring-down
    long = np.concatenate([x, np.zeros(asked - 50)])
    y = respond(s, long, **kw, fft=raising)
    assert y.size == asked
    # the same response as the padded FFT: the record's end is rung down to ringdown_tol =
    # 1e-8 of the envelope, so what wraps around is ~1e-8 of the peak (bound 1e-7: a few
    # modes' envelopes; measured 6e-9; the padded FFT and the exact recursion differ by
    # 2e-3, the band-limited reading of the force)
    pad = respond(s, long, **kw)
    assert np.max(np.abs(y - pad)) <= 1e-7 * np.max(np.abs(pad))
    # one sample shorter is refused
    with pytest.raises(ValueError, match=f"give at least {asked} samples"):
        respond(s, long[:-1], **kw, fft=raising)


def test_fft_raise_refuses_a_short_record_naming_the_option_and_what_it_needs():
    from models.grain.structures import ModalDamping

    s = force_chain(5, contact_force_N=0.1, damping=ModalDamping(0.05))
    fs, io = 1e6, dict(input_dof=(2, "z"), output_dof=(1, "z"))
    raising = FFTOptions(wraparound="raise", ringdown_tol=1e-6)
    ring = ringdown_samples(s, fs=fs, tol=1e-6, **io)
    # ceil(ln(1e6) / (ζ ω_1) · fs), the slowest axial mode (closed form, as ringdown_samples)
    m = s.modes()
    axial = np.abs(m.shapes[s.dof(1, "z")] * m.shapes[s.dof(2, "z")]) > 1e-12
    assert ring == math.ceil(math.log(1e6) / np.min(m.damping_per_s[axial] / 2) * fs)
    x = np.zeros(ring)
    x[:40] = np.hanning(42)[1:-1]  # the force ends at sample 39: it needs 40 + ring samples
    need = 40 + ring
    msg = (f"FFTOptions(wraparound='raise'): the record of {ring} samples is shorter than the "
           f"input (40 samples) plus the response's ring-down ({ring} samples to decay by "
           f"ringdown_tol=1e-06): the FFT would wrap around; give at least {need} samples "
           f"({need / fs:.4g} s) or use FFTOptions(wraparound='pad')")
    with pytest.raises(ValueError, match="^" + re.escape(msg) + "$"):
        respond(s, x, fs=fs, method="fft", fft=raising, **io)
    # the half-sine pulse ends at T: ceil(T fs) samples of input (T = 20.5 samples here)
    pulse = HalfSinePulse(20.5 / fs, peak_force_N=1e-3)
    need = 21 + ring
    with pytest.raises(ValueError, match=re.escape(
            f"the record of {need - 1} samples is shorter than the input (21 samples)")):
        half_sine_response(s, pulse=pulse, fs=fs, n_samples=need - 1, method="fft",
                           fft=raising, **io)
    y = half_sine_response(s, pulse=pulse, fs=fs, n_samples=need, method="fft", fft=raising,
                           **io)
    exact = half_sine_response(s, pulse=pulse, fs=fs, n_samples=need, **io)
    # 1e-5 of the peak: the record's end is rung down to ringdown_tol = 1e-6 of the
    # envelope, which wraps onto its start (measured 9e-7; the padded FFT is 1.4e-7 from
    # the exact recursion: the spectrum beyond fs/2)
    assert np.max(np.abs(y - exact)) <= 1e-5 * np.max(np.abs(exact))
    # no padding in "raise", so max_samples does not limit a record that holds its ring-down
    small = FFTOptions(wraparound="raise", ringdown_tol=1e-6, max_samples=need // 2)
    assert half_sine_response(s, pulse=pulse, fs=fs, n_samples=need, method="fft",
                              fft=small, **io).size == need
    # an impulse in the first sample (end = 1) needs 1 + ring samples; one sample fewer fails
    x0 = np.zeros(ring)
    x0[0] = 1.0
    with pytest.raises(ValueError, match=re.escape(
            f"the record of {ring} samples is shorter than the input (1 samples)")):
        respond(s, x0, fs=fs, method="fft", fft=raising, **io)
    assert respond(s, np.concatenate([x0, [0.0]]), fs=fs, method="fft", fft=raising,
                   **io).size == ring + 1
    # an all-zero force has nothing to ring down: any record is accepted (the zero
    # response), also an empty one
    z = respond(s, np.zeros(10), fs=fs, method="fft", fft=raising, **io)
    np.testing.assert_array_equal(z, np.zeros(10))
    assert respond(s, np.zeros(0), fs=fs, method="fft", fft=raising, **io).shape == (0,)


def test_fft_response_on_an_odd_padded_length():
    from scipy.fft import next_fast_len

    from models.grain.structures import ModalDamping

    s = ZIG.with_damping(ModalDamping(0.2))
    fs = 2e6
    rd = ringdown_samples(s, fs=fs, input_dof=IN, output_dof=OUT)
    # a record length whose padded FFT length (a 2-3-5 number) is odd
    n = next(k for k in range(200, 5000) if next_fast_len(k + rd, real=True) % 2)
    t = np.arange(n) / fs
    T = 40 / fs  # smooth and well sampled: the FFT and the exact recursion agree
    x = np.where(t < T, np.sin(np.pi * t / T) ** 2, 0.0)
    exact = respond(s, x, fs=fs, input_dof=IN, output_dof=OUT)
    fft = respond(s, x, fs=fs, input_dof=IN, output_dof=OUT, method="fft")
    # 1e-3 of the peak: band-limited vs piecewise-linear reading of the force (as above)
    assert np.max(np.abs(fft - exact)) <= 1e-3 * np.max(np.abs(exact))


@pytest.mark.parametrize(("sign", "effect"), [(1.0, "more than doubles its force"),
                                              (-1.0, "opens")])
def test_preload_warning_names_the_most_loaded_contact_and_its_effect(sign, effect):
    # straight chain of 5 (ends fixed), force along z on particle 3: the right spring (k_n)
    # and the three left ones in series (k_n/3) share it, u = 3F/(4k_n): contact 3 (3–4)
    # changes by ∓3F/4 (compressed for +z), contacts 0–2 by ±F/4
    from models.grain.contact import ContactPreloadWarning

    s = force_chain(5, contact_force_N=1e-3)
    F = 8e-3 * sign
    pulse = HalfSinePulse(1e-5, peak_force_N=abs(F))
    # a pulse has no sign, so the −z load (a negative peak) goes to the warning itself
    msg = (f"the pulse's peak force {abs(F):.4g} N changes the normal force of contact 3 "
           f"(particles 3–4) by {0.75 * abs(F):.4g} N (quasi-static), {0.75 * abs(F) / 1e-3:.3g}"
           f"× its static preload 0.001 N: the contact {effect} and the linearised contact "
           "model no longer holds; lower the pulse or raise the preload (contact_force_N or "
           "confining_stress_Pa)")
    if sign > 0:
        with pytest.warns(ContactPreloadWarning) as rec:
            half_sine_response(s, pulse=pulse, fs=2e6, n_samples=20, input_dof=(3, "z"),
                               output_dof=(3, "z"))
        assert str(rec[0].message) == msg
    else:
        from models.grain.response import _warn_preload

        with pytest.warns(ContactPreloadWarning) as rec:
            _warn_preload(s, (3, "z"), F)
        assert str(rec[0].message) == msg.replace(f"{abs(F):.4g} N changes", f"{F:.4g} N changes")


def test_fft_of_an_empty_force_is_empty():
    with pytest.warns(ResonanceAliasWarning, match=r"peaks at inf %"):
        y = respond(ZIG, np.zeros(0), fs=1.2e5, input_dof=IN, output_dof=OUT, method="fft")
    assert y.shape == (0,)


def test_force_response_spectrum_is_the_frf_times_the_force_spectrum():
    fs = 1e6
    x = np.zeros(40)
    x[3], x[7] = 1.0, -0.5  # F(f) = (e^{-2πif·3/fs} − 0.5 e^{-2πif·7/fs}) / fs
    for nfft in (None, 64):
        N = 40 if nfft is None else nfft
        f, Y = force_response_spectrum(ZIG, x, fs=fs, input_dof=IN, output_dof=OUT, nfft=nfft,
                                       kind="mobility", n_modes=5)
        ref_f = np.arange(N // 2 + 1) * fs / N
        # 1e-12: the same grid and a few exponentials
        np.testing.assert_allclose(f, ref_f, rtol=1e-12)
        F = (np.exp(-2j * np.pi * ref_f * 3 / fs) - 0.5 * np.exp(-2j * np.pi * ref_f * 7 / fs)) / fs
        H = frf(ZIG, ref_f, input_dof=IN, output_dof=OUT, kind="mobility", n_modes=5)
        np.testing.assert_allclose(Y, H * F, rtol=1e-10, atol=1e-12 * np.max(np.abs(H * F)))


def test_a_mode_the_output_does_not_see_may_be_undamped_at_its_resonance():
    # undamped straight chain, force along x and z on particle 2, output z of particle 1:
    # the transverse modes are driven (φᵀf ≠ 0) but have no z motion, so their resonance is
    # no singularity of this FRF; it is the axial modes' sum, H = Σ_axial φ_o φ_z / (ω_r² − ω²)
    from models.grain.structures import ModalDamping

    s = force_chain(5, contact_force_N=0.1, damping=ModalDamping(0.0))
    m = s.modes()
    o, zi, xi = s.dof(1, "z"), s.dof(2, "z"), s.dof(2, "x")
    axial = np.abs(m.shapes[o]) > 1e-8
    trans = (~axial) & (np.abs(m.shapes[xi]) > 1e-8)
    assert trans.any()
    f = m.frequencies_Hz[trans][:1]
    w2 = (2 * np.pi * f[0]) ** 2
    ref = np.sum(m.shapes[o, axial] * m.shapes[zi, axial] / (m.omega_rad_s[axial] ** 2 - w2))
    H = frf(s, f, input_dof=(2, [1.0, 0.0, 1.0]), output_dof=(1, "z"))
    # 1e-9: the transverse terms are 0 · 1/(ω_r² − ω²) ~ 1e-16 · 1/(round-off) in the sum
    np.testing.assert_allclose(H, [ref], rtol=1e-9)
    # while the resonance of an undamped mode the output does see is refused
    fa = m.frequencies_Hz[axial][:1]
    with pytest.raises(ValueError, match=r"^the response is infinite: mode \d+ \("):
        frf(s, fa, input_dof=(2, [1.0, 0.0, 1.0]), output_dof=(1, "z"))


def test_static_contact_force_change_with_zero_modes_and_soft_springs():
    from models.grain.response import static_contact_force_change
    from models.grain.structures import Structure

    # k_t = 0: transverse zero modes carry no force; axial: springs in series (3F/4, F/4)
    s = force_chain(5, contact_force_N=0.1, tangential="none")
    dF = static_contact_force_change(s, input_dof=(3, "z"), force_N=2.0)
    # 1e-9: modal sum vs closed form (the zero modes' shapes are round-off in z)
    np.testing.assert_allclose(dF, [0.5, 0.5, 0.5, -1.5], rtol=1e-9)
    # springs so soft that ω² < 1 (rad/s)²: one free particle of 1 kg on k_n = 0.5 N/m
    soft = Structure([[0, 0, 0], [0, 0, 1.0]], [0.5, 0.5], [1.0, 1.0], [[0, 1]], [[0, 0, 1.0]],
                     [True, False], [1.0], [0.5], [0.2])
    assert np.all(soft.modes().omega_rad_s ** 2 < 1)
    # a force F along the contact: u = F / k_n, Δf = k_n u = F (1e-12: round-off)
    np.testing.assert_allclose(static_contact_force_change(soft, input_dof=(1, "z"),
                                                           force_N=3.0), [3.0], rtol=1e-12)


def test_preload_warning_points_at_the_caller():
    # stacklevel=3: the warning is reported at the line that called half_sine_response.
    # Under mutmut a trampoline frame sits between, so there this is checked by hand.
    import models.grain.response as resp
    from models.grain.contact import ContactPreloadWarning

    if "mutants" in resp.__file__:
        pytest.skip("mutmut's trampoline shifts the stack by one frame")
    s = force_chain(5, contact_force_N=1e-3)
    with pytest.warns(ContactPreloadWarning) as rec:
        half_sine_response(s, pulse=HalfSinePulse(1e-5, peak_force_N=8e-3), fs=2e6,
                           n_samples=20, input_dof=(3, "z"), output_dof=(3, "z"))
    assert rec[0].filename == __file__


def test_alias_warnings_full_text():
    fs = 1.2e5
    m = ZIG.modes()
    i, o = ZIG.dof(*IN), ZIG.dof(*OUT)
    g = m.shapes[o] * m.shapes[i]
    fr = m.frequencies_Hz
    lost = [r for r in range(len(m)) if fr[r] > fs / 2 and abs(g[r]) > 1e-14 * abs(g).max()]
    assert len(lost) >= 2
    names = ", ".join(f"mode {r} ({fr[r]:.4g} Hz)" for r in lost)
    fix = f"raise fs above {2 * fr[lost].max():.4g} Hz to resolve them"
    head = f"fs/2 = {fs / 2:.4g} Hz is below the resonance of {names}: "
    x = np.zeros(100)
    x[1] = 1.0
    kw = dict(fs=fs, input_dof=IN, output_dof=OUT)
    with pytest.warns(ResonanceAliasWarning) as rec:
        respond(ZIG, x, **kw)
    assert str(rec[0].message) == head + (
        "the samples are exact, but these modes ring faster than the record can show and "
        "appear aliased (at |f − k·fs|); " + fix)
    with pytest.warns(ResonanceAliasWarning) as rec:
        respond(ZIG, x, **kw, method="fft")
    msg = str(rec[0].message)
    share = msg.split("peaks at ")[1].split(" %")[0]
    assert msg == head + (
        f"method='fft' evaluates the response only up to fs/2 and drops their ringing: their "
        f"own response peaks at {share} % of this output's peak (the FFT output's error is of "
        "that order); use method='modal' (exact samples, those modes aliased) or " + fix)


def test_alias_warning_points_at_the_caller():
    import models.grain.response as resp

    if "mutants" in resp.__file__:
        pytest.skip("mutmut's trampoline shifts the stack by one frame")
    with pytest.warns(ResonanceAliasWarning) as rec:
        impulse_response(ZIG, fs=1.2e5, n_samples=10, input_dof=IN, output_dof=OUT)
    assert rec[0].filename == __file__


def test_impulse_response_of_one_mode_is_the_damped_sine():
    m = ZIG.modes()
    i, o = ZIG.dof(*IN), ZIG.dof(*OUT)
    g, w, c = m.shapes[o, 0] * m.shapes[i, 0], m.omega_rad_s[0], m.damping_per_s[0]
    wd = math.sqrt(w**2 - (c / 2) ** 2)
    fs, n = 1e6, 200
    t = np.arange(n) / fs
    ref = g * np.exp(-c * t / 2) * np.sin(wd * t) / wd  # h(t) of q̈ + c q̇ + ω² q = δ
    y = impulse_response(ZIG, fs=fs, n_samples=n, input_dof=IN, output_dof=OUT, n_modes=1)
    # 1e-10 of the peak: exact recursion vs closed form, round-off only
    assert np.max(np.abs(y - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_half_sine_response_keeps_n_modes_in_both_methods():
    from models.grain.structures import ModalDamping

    s = ZIG.with_damping(ModalDamping(0.2))
    pulse = HalfSinePulse(20e-6, peak_force_N=1e-3)  # 40 samples at 2 MHz: well sampled
    kw = dict(pulse=pulse, fs=2e6, n_samples=400, input_dof=IN, output_dof=OUT)
    full = half_sine_response(s, **kw)
    for k in (1, 3):
        modal = half_sine_response(s, **kw, n_modes=k)
        fft = half_sine_response(s, **kw, n_modes=k, method="fft")
        assert np.max(np.abs(modal - full)) > 0.05 * np.max(np.abs(full))
        # 1e-3 of the peak: the FFT's error is the pulse spectrum beyond fs/2 (measured ~1e-5)
        assert np.max(np.abs(fft - modal)) <= 1e-3 * np.max(np.abs(modal))


def test_half_sine_fft_states_the_lost_modes_share_exactly():
    fs = 1.2e5
    om = ZIG.modes().omega_rad_s
    kept = int(np.count_nonzero(om / (2 * np.pi) <= fs / 2))
    kw = dict(pulse=PULSE, fs=fs, n_samples=300, input_dof=IN, output_dof=OUT)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResonanceAliasWarning)
        full = half_sine_response(ZIG, **kw)
    low = half_sine_response(ZIG, **kw, n_modes=kept)
    with pytest.warns(ResonanceAliasWarning, match="drops their ringing") as rec:
        y = half_sine_response(ZIG, **kw, method="fft")
    stated = float(str(rec[0].message).split("peaks at ")[1].split(" %")[0]) / 100
    # linearity in the modes, as for respond; 2e-3: 3 significant digits in the message
    assert stated == pytest.approx(np.max(np.abs(full - low)) / np.max(np.abs(y)), rel=2e-3)


def test_half_sine_response_spectrum_is_the_frf_times_the_pulse_spectrum():
    from models.grain.excitation import half_sine_spectrum

    f = np.array([0.0, 1e4, 4e4])
    pulse = HalfSinePulse(20e-6, peak_force_N=2.0)
    for kind, n_modes in (("mobility", 3), ("accelerance", None)):
        Y = half_sine_response_spectrum(ZIG, f, pulse=pulse, input_dof=IN, output_dof=OUT,
                                        kind=kind, n_modes=n_modes)
        ref = frf(ZIG, f, input_dof=IN, output_dof=OUT, kind=kind, n_modes=n_modes) * \
            half_sine_spectrum(f, duration_s=20e-6, peak_force_N=2.0)
        # 1e-13: the same product
        np.testing.assert_allclose(Y, ref, rtol=1e-13, atol=1e-13 * np.max(np.abs(ref)))


# -- second pass (frf and its helpers: _scale, _force_vector, _check_finite_at, _dof) ----
def _dense_receptance(s, f_Hz, force):
    """(K − ω²M + iωC)⁻¹ f by numpy's dense solve, one frequency at a time (reference)."""
    return np.array([np.linalg.solve(s.K - (2 * np.pi * fk) ** 2 * s.M
                                     + 2j * np.pi * fk * s.C, force) for fk in f_Hz])


@pytest.mark.parametrize("method", ["modal", "direct"])
def test_every_kind_is_the_dense_receptance_times_its_power_of_i_omega(method):
    # mobility = iω · receptance, accelerance = −ω² · receptance (x = X e^{iωt}); the
    # receptance itself from a dense solve, not from frf, so a wrong factor in _scale for
    # one kind cannot cancel against the same factor in the reference
    f = np.array([0.0, 3e3, 2e4, 7e4])
    w = 2 * np.pi * f
    i, o = ZIG.dof(*IN), ZIG.dof(*OUT)
    force = np.zeros(ZIG.n_dof)
    force[i] = 1.0
    X = _dense_receptance(ZIG, f, force)
    d = np.array([0.3, -0.5, 0.8])
    fv = np.zeros(ZIG.n_dof)
    fv[[ZIG.dof(3, a) for a in "xyz"]] = d
    XV = _dense_receptance(ZIG, f, fv)
    for kind, p in (("receptance", 1.0), ("mobility", 1j * w), ("accelerance", -(w**2))):
        one = frf(ZIG, f, input_dof=IN, output_dof=OUT, kind=kind, method=method)
        every = frf(ZIG, f, input_dof=(3, d), output_dof=None, kind=kind, method=method)
        ref, refv = p * X[:, o], (p * XV.T).T if np.ndim(p) else p * XV
        # 1e-9 of the peak: modal sum or batched solve vs numpy's solve, cond(Z) ≲ 1e4
        assert np.max(np.abs(one - ref)) <= 1e-9 * np.max(np.abs(ref)), kind
        assert np.max(np.abs(every - refv)) <= 1e-9 * np.max(np.abs(refv)), kind


def test_an_integer_input_dof_drives_that_dof_in_the_direct_solve():
    # the direct path builds the force vector with _force_vector: an int DOF is a unit force
    f = np.array([0.0, 2e4])
    i = ZIG.dof(*IN)
    force = np.zeros(ZIG.n_dof)
    force[i] = 1.0
    H = frf(ZIG, f, input_dof=i, output_dof=None, method="direct")
    # 1e-10 of the peak: the same system solved in a batch and one by one
    ref = _dense_receptance(ZIG, f, force)
    assert np.max(np.abs(H - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_a_non_finite_direction_is_named():
    _raises("input_dof direction holds a non-finite value at flat index 1", frf, ZIG, [1e3],
            input_dof=(3, [0.0, np.nan, 1.0]), output_dof=None)


def test_infinite_response_messages_in_full():
    from models.grain.structures import ModalDamping

    s = ZIG.with_damping(ModalDamping(0.0))
    m = s.modes()
    f2 = m.frequencies_Hz[2]
    msg = (f"the response is infinite: mode 2 ({f2:.6g} Hz) is undamped (ζ = 0) and a "
           "requested frequency is its resonance; add damping (e.g. ModalDamping(1e-6)) or "
           "leave out that frequency")
    for method in ("modal", "direct"):
        with pytest.raises(ValueError, match="^" + re.escape(msg) + "$"):
            frf(s, [1e3, f2], input_dof=IN, output_dof=OUT, method=method)
    free = force_chain(6, contact_force_N=0.1, tangential="none")
    with pytest.raises(ValueError, match=r"^the response is infinite: mode \d+ is a zero "
                       r"\(rigid or mechanism\) mode and 0 Hz is requested; fix more "
                       r"particles, give k_t > 0, or leave out 0 Hz$"):
        frf(free, [0.0], input_dof=(2, "x"), output_dof=(2, "x"))


def test_a_zero_mode_at_a_tiny_non_zero_frequency_is_finite():
    # the resonance test of a zero mode is w² ≤ 1e-12 · 1e-300: any w > 0 is allowed and
    # gives the free-mass receptance −1/(m ω²) (here at 1e-8 Hz, ω² ≈ 4e-15 (rad/s)²)
    s = force_chain(6, contact_force_N=0.1, tangential="none")
    m = s.masses_kg[2]
    f = np.array([1e-8, 1e-3])
    H = frf(s, f, input_dof=(2, "x"), output_dof=(2, "x"))
    # 1e-9: the free mode dominates by ~1e20 at 1e-8 Hz; the elastic modes add ≲ 1e-9 at 1 mHz
    np.testing.assert_allclose(H, -1 / (m * (2 * np.pi * f) ** 2), rtol=1e-9)
    # an undamped elastic mode is refused within |ω² − ω_r²| ≤ 1e-12 ω_r² of its resonance
    # (here 1e-14 off: 2e-14 ω_r²) and finite just outside (1e-9 off: 2e-9 ω_r²)
    from models.grain.structures import ModalDamping

    u = ZIG.with_damping(ModalDamping(0.0))
    f2 = u.modes().frequencies_Hz[2]
    assert u.modes().omega_rad_s[2] > 1e3  # so that 1e-12 ω_r² and 1e-12 ω_r³ differ widely
    with pytest.raises(ValueError, match=r"^the response is infinite: mode 2 \("):
        frf(u, [f2 * (1 + 1e-14)], input_dof=IN, output_dof=OUT)
    assert np.all(np.isfinite(frf(u, [f2 * (1 + 1e-9)], input_dof=IN, output_dof=OUT)))


def test_residual_with_every_mode_kept_adds_nothing_even_with_zero_modes():
    # no mode is dropped, so there is no residual to add (and K need not be invertible):
    # the result is the plain modal sum, bit for bit, for one DOF and for a vector input
    loose = force_chain(5, contact_force_N=0.1, tangential="none")
    f = np.array([1e3, 2e4])
    for inp, out in (((2, "z"), (2, "z")), ((2, [0.0, 0.6, 0.8]), None)):
        a = frf(loose, f, input_dof=inp, output_dof=out, residual=True)
        b = frf(loose, f, input_dof=inp, output_dof=out)
        np.testing.assert_array_equal(a, b)


def test_direct_solve_at_the_resonance_of_a_mode_the_output_does_not_see():
    # as test_a_mode_the_output_does_not_see_may_be_undamped_at_its_resonance, by the direct
    # solve: its finiteness check counts a mode by φ_o (φᵀf), so the transverse resonance of
    # the undamped straight chain is no singularity of the z output, and the solve (whose
    # axial block is regular) gives the modal value
    from models.grain.structures import ModalDamping

    s = force_chain(5, contact_force_N=0.1, damping=ModalDamping(0.0))
    m = s.modes()
    o, xi = s.dof(1, "z"), s.dof(2, "x")
    axial = np.abs(m.shapes[o]) > 1e-8
    f = m.frequencies_Hz[(~axial) & (np.abs(m.shapes[xi]) > 1e-8)][:1]
    kw = dict(input_dof=(2, [1.0, 0.0, 1.0]), output_dof=(1, "z"))
    # 1e-9: dense solve vs modal sum of the axial modes (measured 4e-15)
    np.testing.assert_allclose(frf(s, f, method="direct", **kw), frf(s, f, **kw), rtol=1e-9)


def test_long_rayleigh_damped_chain_direct_equals_the_dense_system():
    # > 300 DOFs with Rayleigh damping: the sparse LU of K − ω²M + iωC, against numpy's
    # dense solve of that system (the modal-damping branch is tested in test_response.py)
    from models.grain.structures import ModalDamping, RayleighDamping

    s = force_chain(120, contact_force_N=0.1, geometry="zigzag",
                    damping=RayleighDamping(alpha_per_s=50.0, beta_s=1e-8))
    assert s.n_dof > 300
    f = np.array([1e3, 2.5e4])
    e = np.zeros(s.n_dof)
    e[s.dof(10, "z")] = 1.0
    H = frf(s, f, input_dof=(10, "z"), output_dof=None, method="direct")
    one = frf(s, f, input_dof=(10, "z"), output_dof=(50, "x"), method="direct")
    for k, fk in enumerate(f):
        wk = 2 * np.pi * fk
        ref = np.linalg.solve(s.K - wk**2 * s.M + 1j * wk * s.C, e)
        # 1e-9 of the peak: two LU solves of one system (measured 1e-13)
        assert np.max(np.abs(H[k] - ref)) <= 1e-9 * np.max(np.abs(ref))
        assert abs(one[k] - ref[s.dof(50, "x")]) <= 1e-9 * np.max(np.abs(ref))
    # no frequency: an empty answer of shape (0, n_dof) in both long-chain branches (the
    # sparse-LU branch returned shape (0,) before the fix)
    for d in (s.damping, ModalDamping(0.01)):
        assert frf(s.with_damping(d), [], input_dof=(10, "z"), output_dof=None,
                   method="direct").shape == (0, s.n_dof)


def test_iterative_modal_damped_solve_converges_to_round_off():
    # the iteration stops when a step changes x by ≤ 1e-14 of its norm (per frequency), so
    # the answer is the dense solve's to round-off, not to the 1e-9 stall guard: at ζ = 0.3
    # (contraction ≤ 0.6 per step) a stop at a 1e-9 step would leave ~1.5e-9
    from models.grain.structures import ModalDamping

    s = force_chain(120, contact_force_N=0.1, geometry="zigzag").with_damping(ModalDamping(0.3))
    f = np.array([1e3, 7e4])
    Hd = frf(s, f, input_dof=(10, "z"), output_dof=None, method="direct")
    e = np.zeros(s.n_dof)
    e[s.dof(10, "z")] = 1.0
    for k, fk in enumerate(f):
        wk = 2 * np.pi * fk
        ref = np.linalg.solve(s.K - wk**2 * s.M + 1j * wk * s.C, e)
        # 1e-11 of the peak: measured ≤ 2e-13 (cond(K) ~ 1e3 round-off)
        assert np.max(np.abs(Hd[k] - ref)) <= 1e-11 * np.max(np.abs(ref)), fk


def test_frf_keeps_the_shape_of_a_2d_frequency_array():
    # H(f) has the shape of freqs_Hz (plus n_dof with output_dof=None), element by element
    # the 1-D call's values (the same computation on the raveled frequencies: exact)
    f = np.array([[0.0, 1e3], [2e4, 7e4]])
    for method in ("modal", "direct"):
        one = frf(ZIG, f, input_dof=IN, output_dof=OUT, method=method)
        every = frf(ZIG, f, input_dof=(3, [0.0, 0.6, 0.8]), output_dof=None, method=method)
        assert one.shape == (2, 2)
        assert every.shape == (2, 2, ZIG.n_dof)
        np.testing.assert_array_equal(
            one.ravel(), frf(ZIG, f.ravel(), input_dof=IN, output_dof=OUT, method=method))
        np.testing.assert_array_equal(
            every.reshape(4, -1), frf(ZIG, f.ravel(), input_dof=(3, [0.0, 0.6, 0.8]),
                                      output_dof=None, method=method))
