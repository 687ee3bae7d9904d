"""Boundaries of ``aeproc/detection/tails.py`` that mutation testing asks for (docs/mutation.md).

``tests/aeproc/detection/_tails_reference.py`` (the per-hit NumPy loop the bit-identical test
of ``test_tails.py`` compares with) imports ``_Hit`` (its envelope and extrapolated tail),
``_setup``, ``_result`` and ``tone_noise_excess`` from ``tails.py`` itself, so a mutant of
those is shared by both sides of that test. The truths here are independent of the module:
quadratures of the definitions (scipy), the compiled kernels' own one-value formulas,
hand-worked windows and the naive reference on cases that reach the branches the dense
records do not (batches of hits, records' first and last samples, joined groups).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy import integrate
from scipy.stats import norm

from aeproc.core.errors import AeprocError
from aeproc.detection import tails
from aeproc.detection.hits import HitWindows
from aeproc.detection.tails import _Hit, tail_energies, tail_windows, tone_noise_excess


def _e_quad(r: float) -> float:
    """``e(r)`` from its definition: the phase average of ``E|r·sin φ + z| − r·|sin φ|``.

    ``E|s + z| − |s| = 2·φ(s) − 2·s·Q(s)`` for ``s ≥ 0`` (φ, Q the standard normal density
    and upper tail); averaged over φ in [0, π/2] by adaptive quadrature (tolerance 1e-12).
    """
    def g(p: float) -> float:
        s = r * math.sin(p)
        return 2.0 * norm.pdf(s) - 2.0 * s * norm.sf(s)

    brk = [min(1.0, 5.0 / r)] if r > 0 else None
    v, _ = integrate.quad(g, 0.0, math.pi / 2, epsabs=1e-15, epsrel=1e-12, limit=500,
                          points=brk)
    return v * 2.0 / math.pi


# ---------------------------------------------------------------- tone_noise_excess / _table

@pytest.fixture
def fresh_table(monkeypatch):
    """The excess table built anew for the test (it is cached at first use, so a test that
    reads it would otherwise check the table an earlier test built)."""
    monkeypatch.setattr(tails, "_TABLE", None)


def test_tone_noise_excess_at_zero_is_the_mean_absolute_normal(fresh_table):
    # e(0) = E|z| = sqrt(2/π); the table's phase average of a constant: 1e-15 (rounding)
    assert tone_noise_excess(0.0) == pytest.approx(math.sqrt(2.0 / math.pi), rel=1e-15)


@pytest.mark.parametrize("r", [1e-3, 0.01, 0.1, 0.3, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0, 30.0])
def test_tone_noise_excess_matches_the_quadrature_of_its_definition(fresh_table, r):
    # 3e-4: the table's midpoint rule over 2048 phases and its linear interpolation on 600
    # geometric steps (ratio 1.023) are measured at ≤ 1.6e-4 of e(r) for r ≤ 30
    assert float(tone_noise_excess(r)) == pytest.approx(_e_quad(r), rel=3e-4)


def test_tone_noise_excess_beyond_the_table_falls_as_one_over_r(fresh_table):
    # above the table's last r (1000) e(r)·r is constant (the documented 1/(π r) asymptote,
    # continued from the table's last value): exact up to rounding (1e-15)
    r = np.array([1000.0, 1000.5, 2000.0, 1e4, 1e6])
    got = tone_noise_excess(r)
    np.testing.assert_allclose(got * r, got[0] * 1000.0, rtol=1e-15)
    # the asymptote itself, 1/(π r): the 2048-phase midpoint rule cannot resolve the phases
    # |sin φ| < 1/r that carry e(r) at r ~ 1000 and is measured 4.9 % low there; 6 % allows it
    np.testing.assert_allclose(got, 1.0 / (math.pi * r), rtol=0.06)
    # and the quadrature, at r just below and above the table's end (same 6 %)
    for v in (999.0, 1500.0):
        assert float(tone_noise_excess(v)) == pytest.approx(_e_quad(v), rel=0.06)


def test_tone_noise_excess_is_the_kernels_one_value_formula_bit_for_bit(fresh_table):
    """The compiled ``excess`` (numba, not mutated) is written from ``np.interp``'s formula and
    the 1/r continuation independently of ``tone_noise_excess``: the two agree exactly, at
    the table's nodes, inside its cells (the last one too), at its end and beyond."""
    from aeproc.detection._tail_kernels import excess, slopes

    gx, gv = tails._table()
    sl = slopes(gx, gv)
    mids = 0.5 * (gx[:-1] + gx[1:])
    last = np.linspace(gx[-2], gx[-1], 7)
    r = np.r_[-1.0, gx, mids, last, np.nextafter(gx[-1], 0.0), 1000.0, 1000.25, 3e3, 1e7]
    want = np.array([excess(float(v), gx, gv, sl, 0)[0] for v in r])
    got = tone_noise_excess(r)
    np.testing.assert_array_equal(got, want)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(tone_noise_excess(r.tolist()), want)  # a list, too
    assert tone_noise_excess(2000.0).shape == ()  # a scalar in, a 0-d array out


# ---------------------------------------------------------------- _Hit: envelope and tail

def _hit(*, amp_b: float, tau: float, b: int, a: int = 0) -> _Hit:
    """A hit whose fitted envelope has amplitude ``amp_b`` at sample ``b``."""
    # m − σ² = exp(alpha − 2(i − a)/τ) and amplitude = sqrt(2 (m − σ²))
    alpha = math.log(amp_b * amp_b / 2.0) + 2.0 * (b - a) / tau if math.isfinite(tau) else math.nan
    return _Hit(b=b, b_free=b, alpha=alpha, tau=tau, a=a, abs_sum=0.0, sq_sum=0.0)


def _tail_quad(amp_b: float, tau: float, span: float) -> tuple[float, float]:
    """∫ over the tail of a tone's mean |s| = (2/π)·A(t) and mean s² = A(t)²/2."""
    if span <= 0:
        return 0.0, 0.0
    amp = lambda t: amp_b * math.exp(-t / tau)  # noqa: E731
    v1, _ = integrate.quad(lambda t: 2.0 / math.pi * amp(t), 0.0, span, epsrel=1e-13)
    v2, _ = integrate.quad(lambda t: amp(t) ** 2 / 2.0, 0.0, span, epsrel=1e-13)
    return v1, v2


@pytest.mark.parametrize(("amp_b", "tau", "b", "a", "limit"), [
    (3.0, 40.0, 500, 120, 10_000),  # the whole exponential: (2/π)·A·τ and A²·τ/4
    (0.2, 250.0, 1000, 0, 1100),  # cut by the next hit after 0.4 τ
    (1.5, 7.0, 50, 10, 51),  # one sample to the next hit
    (5.0, 300.0, 2000, 1500, 2000),  # the next hit starts at b: nothing
    (5.0, 300.0, 2000, 1500, 1990),  # the next hit's window starts before b: nothing
])
def test_the_extrapolated_tail_is_the_integral_of_the_fitted_envelope(amp_b, tau, b, a, limit):
    h = _hit(amp_b=amp_b, tau=tau, b=b, a=a)
    # the envelope at b is the amplitude it was built with; one τ later e times less (1e-13)
    assert h.envelope(b) == pytest.approx(amp_b, rel=1e-13)
    assert h.envelope(b + round(tau)) == pytest.approx(amp_b * math.exp(-round(tau) / tau),
                                                       rel=1e-13)
    h.abs_sum, h.sq_sum = 10.0, 20.0  # what the window held: the tail is added to it
    h.add_tail(limit)
    v1, v2 = _tail_quad(amp_b, tau, limit - b)
    # 1e-12: the quadrature's tolerance (1e-13) and rounding
    assert h.abs_sum == pytest.approx(10.0 + v1, rel=1e-12)
    assert h.sq_sum == pytest.approx(20.0 + v2, rel=1e-12)


def test_without_a_fit_the_envelope_is_zero_and_no_tail_is_added():
    h = _Hit(b=100, b_free=120, alpha=math.nan, tau=math.nan, a=0, abs_sum=1.25, sq_sum=2.5)
    assert h.envelope(100) == 0.0
    assert h.envelope(0) == 0.0
    h.add_tail(10_000)
    assert (h.abs_sum, h.sq_sum) == (1.25, 2.5)


# ---------------------------------------------------------------- records and the reference

class _Source:
    """A sliceable record that is not an ndarray (as an h5py dataset): the per-hit path."""

    def __init__(self, x):
        self.x, self.shape = x, x.shape

    def __getitem__(self, item):
        return self.x[item]


def _tone(n: int, on: int, *, amp: float, tau: float, f: float = 0.07, rise: int = 8):
    """A decaying tone starting at ``on`` (linear rise over ``rise`` samples)."""
    t = np.arange(n - on, dtype=np.float64)
    env = np.where(t < rise, t / rise, np.exp(-(t - rise) / tau))
    s = np.zeros(n)
    s[on:] = amp * env * np.sin(2 * np.pi * f * t + 0.3)
    return s


def _bursts(rng, n: int = 60_000, sigma: float = 1.0):
    """Noise and eight bursts (SNR 8–300, decays 40–900 samples, two of them close)."""
    x = rng.normal(0.0, sigma, n)
    for on, amp, tau in [(2_000, 40, 300), (6_000, 8, 60), (9_000, 300, 900), (9_900, 30, 80),
                         (20_000, 100, 40), (30_000, 15, 500), (45_000, 60, 200),
                         (52_000, 200, 700)]:
        x += _tone(n, on, amp=amp * sigma, tau=tau)
    return x


def _windows(x, *, fs: float, sigma: float, k_sigma: float = 5.0, hdt_s: float = 1e-4):
    from aeproc.detection.aic import aic_onsets
    from aeproc.detection.hits import threshold_hits

    w = threshold_hits(x, fs=fs, threshold_V=k_sigma * sigma, hdt_s=hdt_s)
    return w, aic_onsets(x, w, pretrigger_samples=200, post_samples=20)


def _assert_same(got, ref):
    """Every column, the kept hits and their windows exactly (NaN == NaN)."""
    np.testing.assert_array_equal(got.kept, ref.kept)
    for f in ("start", "trigger", "peak", "end"):
        np.testing.assert_array_equal(getattr(got.windows, f), getattr(ref.windows, f))
    assert set(got.columns) == set(tails.TAIL_COLUMNS)
    for c in ref.columns:
        assert got.columns[c].dtype == ref.columns[c].dtype, c
        np.testing.assert_array_equal(got.columns[c], ref.columns[c])


def _reference(x, w, **kw):
    from tests.aeproc.detection._tails_reference import reference_tail_energies

    return reference_tail_energies(x, w, **kw)


# ---------------------------------------------------------------- _analyse_many

@pytest.mark.parametrize("batch", [1, 40, 3_000])
def test_hits_split_into_fit_batches_give_the_one_batch_result(monkeypatch, rng, batch):
    """``_FIT_BATCH`` bounds the fit samples one kernel call holds: 1 (one hit a call),
    a few hits a call, and one call give the same bits as the naive reference."""
    x = _bursts(rng)
    w, on = _windows(x, fs=1e6, sigma=1.0)
    assert len(w) >= 6
    kw = {"fs": 1e6, "sigma": 1.0, "onset": on}
    monkeypatch.setattr(tails, "_FIT_BATCH", batch)
    for merge in (False, True):
        _assert_same(tail_energies(x, w, merge=merge, **kw), _reference(x, w, merge=merge, **kw))


@pytest.mark.parametrize("fs", [1e6, 1.03e6])  # W = 32, and W = 33 (odd: W // 2 ≠ W / 2)
def test_a_decay_that_outlasts_the_tail_search_fills_the_whole_fit_buffer(rng, fs):
    """A decay of 10⁵ samples does not return to the noise within ``TAIL_MAX_S``: every
    sample from peak + W/2 to the search's end is a fit sample, so the fit buffer is exactly
    full. Both sources against the naive reference, bit for bit; and the fitted decay time
    (10⁵ samples, fitted on 10⁴) within 5 % (noise on the envelope's logarithm, SNR 300 → 3)."""
    n = 40_000
    x = rng.normal(0.0, 1.0, n) + _tone(n, 3_000, amp=300.0, tau=1e5)
    x += _tone(n, 33_000, amp=50.0, tau=100.0)  # a second burst after the search's end
    w_n, n_tail = tail_windows(fs)
    w = HitWindows(start=[2_800, 32_800], trigger=[3_002, 33_002], peak=[3_010, 33_006],
                   end=[3_400, 33_300])
    on = np.array([3_000, 33_000])
    assert 3_400 + 1 + n_tail < 33_000 - w_n  # the search ends before the second hit
    kw = {"fs": fs, "sigma": 1.0, "onset": on}
    ref = _reference(x, w, **kw)
    assert ref.columns["tail_end_sample"][0] == 3_400 + 1 + n_tail  # not back to the noise
    for src in (x, _Source(x)):
        _assert_same(tail_energies(src, w, **kw), ref)
    assert ref.columns["decay_time_s"][0] * fs == pytest.approx(1e5, rel=0.05)


def test_a_non_finite_sample_past_the_tail_search_is_not_read(rng):
    """Nothing after ``end + TAIL_MAX_S`` is read: a NaN there (and at the record's end) is
    no error, on either source, and the result is the finite record's."""
    n = 40_000
    x = rng.normal(0.0, 1.0, n) + _tone(n, 3_000, amp=300.0, tau=1e5)
    _, n_tail = tail_windows(1e6)
    w = HitWindows(start=[2_800], trigger=[3_002], peak=[3_010], end=[3_400])
    kw = {"fs": 1e6, "sigma": 1.0, "onset": np.array([3_000])}
    ref = tail_energies(x, w, **kw)
    y = x.copy()
    y[3_400 + 1 + n_tail] = np.nan  # the first sample the search does not reach
    y[-1] = np.inf
    for src in (y, _Source(y)):
        _assert_same(tail_energies(src, w, **kw), ref)


@pytest.mark.parametrize("where", [0, 1, 399, 2_350])
@pytest.mark.parametrize("source", [False, True])
def test_a_non_finite_sample_in_a_hit_is_named_with_its_record_and_index(rng, where, source):
    x = rng.normal(0.0, 1.0, 6_000) + _tone(6_000, 10, amp=50.0, tau=80.0)
    x += _tone(6_000, 2_300, amp=50.0, tau=80.0)
    w = HitWindows(start=[0, 2_290], trigger=[11, 2_302], peak=[15, 2_306], end=[400, 2_700])
    x[where] = np.nan
    src = _Source(x) if source else x
    with pytest.raises(AeprocError, match=rf"^rec holds a non-finite sample at index {where}: "):
        tail_energies(src, w, fs=1e6, sigma=1.0, onset=np.array([10, 2_300]), name="rec")


def test_the_compiled_kernels_are_loaded_on_first_use_and_kept(monkeypatch, rng):
    """A fresh process has no kernels loaded: ``_kernels`` loads them once and keeps them."""
    x = _bursts(rng)
    w, on = _windows(x, fs=1e6, sigma=1.0)
    kw = {"fs": 1e6, "sigma": 1.0, "onset": on}
    want = tail_energies(x, w, **kw)
    monkeypatch.setattr(tails, "_KERNELS", None)
    _assert_same(tail_energies(x, w, **kw), want)
    from aeproc.detection import _tail_kernels

    assert (_tail_kernels.scan, _tail_kernels.means) == tails._KERNELS
    first = tails._KERNELS
    tail_energies(x, w, **kw)
    assert tails._KERNELS is first


def test_the_excess_table_is_built_on_first_use_and_kept(fresh_table):
    assert tails._TABLE is None
    e = tone_noise_excess([0.0, 3.0])
    table = tails._TABLE
    assert table is not None
    assert tails._table() is table  # kept: not built again
    tone_noise_excess(5e3)
    assert tails._TABLE is table
    # the values: as the quadrature tests above (e(0) exact to rounding, 3e-4 at r = 3)
    assert e[0] == pytest.approx(math.sqrt(2.0 / math.pi), rel=1e-15)
    assert e[1] == pytest.approx(_e_quad(3.0), rel=3e-4)


# ---------------------------------------------------------------- windows by hand (_setup)

def _zero_record():
    """Two hits on a record that is exactly 0 outside them (σ = 0: nothing is subtracted,
    the totals are the plain sums over each hit's window)."""
    x = np.zeros(3_000)
    x[465], x[466] = 0.7, 0.5  # just before / at the first hit's window start (498 − 32)
    x[498:521] = 0.9 ** np.arange(23) * (-1.0) ** np.arange(23)  # hit 1: 498 … 520
    x[521] = 0.25  # the sample after hit 1's last crossing: hit 2's window start
    x[595:611] = np.linspace(1.0, 0.2, 16)  # hit 2: 595 … 610
    w = HitWindows(start=[480, 580], trigger=[500, 600], peak=[500, 595], end=[520, 610])
    return x, w, np.array([498, 540])  # hit 2's onset − W = 508 is before hit 1's end


def test_windows_of_hits_by_hand_on_a_record_without_noise():
    """W = 32 at 1 MHz. Hit 1: a = 498 − 32 = 466; its envelope (the mean of x² over
    [i − 16, i + 16)) is 0 from i = 537, but hit 2's window starts at 521 (after hit 1's last
    crossing, 520): b = 521. Hit 2: a = 521, b = 611 + 16 = 627 (its last sample is 610).
    Neither has a decay to fit (fewer than W samples from peak + 16 to b)."""
    x, w, on = _zero_record()
    r = tail_energies(x, w, fs=1e6, sigma=0.0, onset=on)
    assert r.columns["tail_end_sample"].tolist() == [521, 627]
    assert r.columns["tail_end_sample"].dtype == np.int64
    # 1e-14: the sums are over the same samples, in another order at most
    np.testing.assert_allclose(r.columns["signal_strength_total_Vs"] * 1e6,
                               [np.abs(x[466:521]).sum(), np.abs(x[521:627]).sum()], rtol=1e-14)
    np.testing.assert_allclose(r.columns["energy_total_V2s"] * 1e6,
                               [(x[466:521] ** 2).sum(), (x[521:627] ** 2).sum()], rtol=1e-14)
    assert np.isnan(r.columns["decay_time_s"]).all()
    assert r.kept.tolist() == [0, 1]
    for f in ("start", "trigger", "peak", "end"):
        np.testing.assert_array_equal(getattr(r.windows, f), getattr(w, f))


def test_a_run_of_hits_starts_after_the_hit_before_it():
    """``prev_end``: hit 2 alone, told hit 1's last crossing (520), is measured as in the call
    on both hits; without it its window starts at its onset − W = 508 (hit 1's samples in)."""
    x, w, on = _zero_record()
    second = HitWindows(start=w.start[1:], trigger=w.trigger[1:], peak=w.peak[1:],
                        end=w.end[1:])
    r = tail_energies(x, second, fs=1e6, sigma=0.0, onset=on[1:], prev_end=520)
    assert r.columns["tail_end_sample"].tolist() == [627]
    assert r.columns["signal_strength_total_Vs"][0] * 1e6 == pytest.approx(
        np.abs(x[521:627]).sum(), rel=1e-14)  # as above
    r = tail_energies(x, second, fs=1e6, sigma=0.0, onset=on[1:])
    assert r.columns["signal_strength_total_Vs"][0] * 1e6 == pytest.approx(
        np.abs(x[508:627]).sum(), rel=1e-14)
    r = tail_energies(x, second, fs=1e6, sigma=0.0, onset=on[1:], prev_end=-5)
    assert r.columns["signal_strength_total_Vs"][0] * 1e6 == pytest.approx(
        np.abs(x[508:627]).sum(), rel=1e-14)


def test_a_window_starts_at_the_record_start_and_never_after_the_trigger():
    x = np.zeros(2_000)
    x[0], x[3:20] = 0.5, np.linspace(1.0, 0.1, 17)  # a hit at the record's first samples
    x[1_200], x[1_300:1_310] = 0.4, 1.0  # a sample before the trigger, inside onset − W
    w = HitWindows(start=[0, 1_290], trigger=[3, 1_300], peak=[3, 1_300], end=[19, 1_309])
    # hit 1: onset − W < 0: a = 0; hit 2: an onset after the trigger (1 400): a = 1 300
    r = tail_energies(x, w, fs=1e6, sigma=0.0, onset=np.array([3, 1_400]))
    b = r.columns["tail_end_sample"].tolist()
    assert b == [20 + 16, 1_310 + 16]
    np.testing.assert_allclose(r.columns["signal_strength_total_Vs"] * 1e6,
                               [np.abs(x[0:36]).sum(), np.abs(x[1_300:1_326]).sum()],
                               rtol=1e-14)  # as above


@pytest.mark.parametrize("sigma", [-1e-9, np.nan, np.inf, [1.0, -1.0]])
def test_a_bad_noise_sigma_is_named(sigma):
    x, w, on = _zero_record()
    with pytest.raises(AeprocError, match=r"^rec: noise sigma must be finite and ≥ 0, got "):
        tail_energies(x, w, fs=1e6, sigma=sigma, onset=on, name="rec")


def test_onsets_and_sigmas_of_another_length_than_the_hits_are_refused():
    """Bug fixed: one onset for two hits broadcast, silently starting hit 2's window at hit
    1's onset (hit 2 then held hit 1's samples); three sigmas for two hits raised NumPy's
    ValueError. One sigma (a scalar or a one-element array) stays allowed."""
    x, w, on = _zero_record()
    for bad in (on[:1], on[0], np.r_[on, 700], on.reshape(2, 1)):
        shape = np.shape(bad)
        with pytest.raises(AeprocError, match=rf"^rec: onset must hold one sample per hit "
                                              rf"\(2\), got shape {re.escape(str(shape))}$"):
            tail_energies(x, w, fs=1e6, sigma=0.0, onset=bad, name="rec")
    for bad in ([0.0, 0.0, 0.0], np.zeros((2, 2))):
        shape = np.shape(bad)
        with pytest.raises(AeprocError, match=rf"^rec: noise sigma must be one value or one "
                                              rf"per hit \(2\), got shape "
                                              rf"{re.escape(str(shape))}$"):
            tail_energies(x, w, fs=1e6, sigma=bad, onset=on, name="rec")
    want = tail_energies(x, w, fs=1e6, sigma=0.0, onset=on)
    for one in ([0.0], np.zeros((1, 1)), np.zeros(2)):
        _assert_same(tail_energies(x, w, fs=1e6, sigma=one, onset=on), want)


def test_a_record_that_is_not_1d_is_named():
    _, w, on = _zero_record()
    with pytest.raises(AeprocError, match=r"^rec must be 1-D, got shape \(3000, 2\)$"):
        tail_energies(np.zeros((3_000, 2)), w, fs=1e6, sigma=1.0, onset=on, name="rec")
    with pytest.raises(AeprocError, match=r"^x must be 1-D, got shape"):  # the default name
        tail_energies(np.zeros((3_000, 2)), w, fs=1e6, sigma=1.0, onset=on)
    with pytest.raises(AeprocError, match=r"^x: noise sigma must be finite"):
        tail_energies(np.zeros(3_000), w, fs=1e6, sigma=-1.0, onset=on)


def test_no_hits_give_empty_columns_of_their_dtypes():
    x, _, _ = _zero_record()
    r = tail_energies(x, HitWindows.empty(), fs=1e6, sigma=np.nan, onset=np.empty(0, int))
    assert len(r.windows) == 0
    assert r.kept.dtype == np.int64
    assert r.kept.shape == (0,)
    assert set(r.columns) == set(tails.TAIL_COLUMNS)
    assert r.columns["tail_end_sample"].dtype == np.int64
    for c in ("signal_strength_total_Vs", "energy_total_V2s", "decay_time_s"):
        assert r.columns[c].dtype == np.float64
        assert r.columns[c].shape == (0,)


@pytest.mark.parametrize(("fs", "want"), [(1e6, (32, 10_000)), (1e5, (8, 1_000)),
                                          (2.8e5, (9, 2_800)), (3e3, (8, 30)), (500.0, (8, 8)),
                                          (2e7, (640, 200_000))])
def test_tail_windows_by_hand(fs, want):
    # W = max(8, round(32 µs · fs)), n_tail = max(W, round(10 ms · fs)): 2.8e5 → 8.96 → 9
    assert tail_windows(fs) == want
    assert all(type(v) is int for v in tail_windows(fs))


# ---------------------------------------------------------------- the decay fit (_finish)

def test_an_exact_exponential_envelope_gives_its_decay_time_and_tail_in_closed_form():
    """``x² = σ² + A²·exp(−2 (t − t0)/τ)`` after t0 (σ² before): the local mean square is
    ``σ² + c·A²·exp(−2 (i − t0)/τ)`` exactly (``c`` the mean of ``exp(−2j/τ)`` over the
    window's offsets j = −16 … 15), so the fit of ``log(m − σ²)`` is a line: τ exact, and
    ``b``, the window's sums and the tail follow in closed form."""
    fs, sig, amp, tau, t0, n = 1e6, 1e-3, 2e-2, 200.0, 1_000, 5_000
    t = np.arange(n)
    ex = np.where(t >= t0, amp * amp * np.exp(-2.0 * (t - t0) / tau), 0.0)
    x = np.sqrt(sig * sig + ex)
    w = HitWindows(start=[990], trigger=[t0], peak=[t0], end=[t0 + 150])
    r = tail_energies(x, w, fs=fs, sigma=sig, onset=np.array([t0]))
    c = np.mean(np.exp(-2.0 * np.arange(-16, 16) / tau))
    d = np.arange(n - t0)
    excess_m = c * amp * amp * np.exp(-2.0 * d / tau)  # m − σ² at t0 + d (full windows)
    quiet = 3.0 * math.sqrt(2.0 / 32)  # (m − σ²)/σ² at the end of the burst
    b = t0 + 151 + int(np.flatnonzero(excess_m[151:] <= quiet * sig * sig)[0])
    # the boundary is no rounding tie: 1e-6 either side of it (rounding is ~1e-15)
    assert excess_m[b - t0 - 1] > (1 + 1e-6) * quiet * sig * sig
    assert excess_m[b - t0] < (1 - 1e-6) * quiet * sig * sig
    assert r.columns["tail_end_sample"].tolist() == [b]
    # τ from an exact line: rounding of 600 logarithms (measured 6e-15; 1e-11)
    assert r.columns["decay_time_s"][0] * fs == pytest.approx(tau, rel=1e-11)
    m_b = c * amp * amp * math.exp(-2.0 * (b - t0) / tau)
    span = n - b  # the last hit: its tail runs to the record's end
    a = t0 - 32
    e_tail = m_b * tau / 2.0 * -math.expm1(-2.0 * span / tau)  # A_b² τ/4, A_b² = 2 m_b
    e_win = ex[a:b].sum()  # Σ x² − σ² N
    # the tail is 0.19 % of the total; rounding and the fit (measured 2e-16; 1e-11)
    assert r.columns["energy_total_V2s"][0] * fs == pytest.approx(e_win + e_tail, rel=1e-11)
    # |v|: Σ|x| less σ·e(â/σ) where m is above the quiet level, σ·sqrt(2/π) elsewhere
    # (m from the closed form, 1 before t0 − 16 and a mix over the first window)
    i = np.arange(a, b)
    lo, hi = i - 16, i + 16
    cs = np.r_[0.0, np.cumsum(x * x)]
    m = (cs[hi] - cs[lo]) / 32.0
    e = np.where(m > sig * sig * (1 + quiet),
                 tone_noise_excess(np.sqrt(2 * np.maximum(m - sig * sig, 0)) / sig),
                 math.sqrt(2 / math.pi))
    v_tail = 2.0 / math.pi * math.sqrt(2.0 * m_b) * tau * -math.expm1(-span / tau)
    want = np.abs(x[a:b]).sum() - sig * e.sum() + v_tail
    # 1e-11: the window's moving mean from another cumulative sum (differences of 1e-16 of
    # terms of 4e-4 in the excess) and the fit's rounding
    assert r.columns["signal_strength_total_Vs"][0] * fs == pytest.approx(want, rel=1e-11)


def _square(n: int, lo: int, hi: int, amp: float) -> np.ndarray:
    """``±amp`` alternating on [lo, hi), 0 elsewhere: |x| and its mean square constant."""
    x = np.zeros(n)
    x[lo:hi] = amp * (-1.0) ** np.arange(hi - lo)
    return x


def test_a_flat_envelope_has_no_decay_and_no_tail():
    """±3 V from 1000 to 3000 (σ = 1): m − σ² = 8 exactly wherever the window is inside; a
    second hit's window starts at 2990 − 32 = 2958, so hit 1's fit runs over [1016, 2958),
    where m is constant: its slope is exactly 0, no decay and nothing extrapolated (b = 2958).
    Hit 2's envelope is quiet (m ≤ 1.75) once at most 6 of its 32 samples are left:
    b = 2994 + 16 = 3010."""
    x = _square(5_000, 1_000, 3_000, 3.0)
    w = HitWindows(start=[990, 2_980], trigger=[1_000, 2_990], peak=[1_000, 2_990],
                   end=[1_400, 2_999])
    kw = {"fs": 1e6, "sigma": 1.0, "onset": np.array([1_000, 2_990])}
    r = tail_energies(x, w, **kw)
    assert r.columns["tail_end_sample"].tolist() == [2_958, 3_010]
    assert np.isnan(r.columns["decay_time_s"][0])
    # Σ x² − σ² N over [968, 2958): 1958 samples of 9 V², 1990 samples (1e-13: rounding)
    assert r.columns["energy_total_V2s"][0] * 1e6 == pytest.approx(9.0 * 1_958 - 1_990,
                                                                   rel=1e-13)
    _assert_same(r, _reference(x, w, **kw))


def test_a_rising_envelope_has_no_decay_and_a_larger_joined_peak_moves_the_peak():
    """A tone whose amplitude rises from 3 to 4.5 V (σ = 1, no noise): no decay to fit (NaN),
    so a later hit joins when its peak is ≤ 0 + 5 σ — and being larger than the first hit's
    peak, it becomes the group's peak (the maximum of |x| over the joined window)."""
    n = 5_000
    t = np.arange(n)
    amp = np.interp(t, [1_000, 3_000], [3.0, 4.5])
    x = np.where((t >= 1_000) & (t < 3_000), amp * np.sin(0.9 * t), 0.0)
    p1 = 1_000 + int(np.argmax(np.abs(x[1_000:1_201])))
    p2 = 2_000 + int(np.argmax(np.abs(x[2_000:2_401])))
    assert abs(x[p2]) > abs(x[p1]) + 0.5
    assert abs(x[p2]) <= 5.0
    w = HitWindows(start=[990, 1_990], trigger=[1_000, 2_000], peak=[p1, p2], end=[1_200, 2_400])
    kw = {"fs": 1e6, "sigma": 1.0, "onset": np.array([1_000, 2_000])}
    r = tail_energies(x, w, **kw)  # the default: no joins
    assert r.kept.tolist() == [0, 1]
    assert np.isnan(r.columns["decay_time_s"]).all()
    _assert_same(r, tail_energies(x, w, merge=False, **kw))
    j = tail_energies(x, w, merge=True, **kw)
    assert j.kept.tolist() == [0]
    assert j.windows.end.tolist() == [2_400]
    assert j.windows.peak.tolist() == [1_000 + int(np.argmax(np.abs(x[1_000:2_401])))]
    assert np.isnan(j.columns["decay_time_s"][0])
    _assert_same(j, _reference(x, w, merge=True, **kw))


def test_a_joined_group_keeps_its_peak_definition_time_peak():
    """|x| = 3 V from 1000 with one 3.5 V sample at 1100, 100 samples after the first
    maximum: with a PDT of 50 samples the peak stays at 1000 (no new maximum within the
    PDT), without one it is 1100. The joined hit (a later re-crossing at 3 V) keeps the
    group's PDT peak."""
    x = _square(5_000, 1_000, 3_000, 3.0)
    x[1_100] = 3.5
    w = HitWindows(start=[990, 1_990], trigger=[1_000, 2_000], peak=[1_000, 2_000],
                   end=[1_400, 2_300])
    kw = {"fs": 1e6, "sigma": 1.0, "onset": np.array([1_000, 2_000]), "merge": True}
    r = tail_energies(x, w, n_pdt=50, **kw)
    assert r.kept.tolist() == [0]
    assert r.windows.peak.tolist() == [1_000]
    _assert_same(r, _reference(x, w, n_pdt=50, **kw))
    r = tail_energies(x, w, **kw)  # no PDT: the joined hit is not larger, the peak stays
    assert r.windows.peak.tolist() == [1_000]
    w2 = HitWindows(start=w.start, trigger=w.trigger, peak=[1_100, 2_000], end=w.end)
    assert tail_energies(x, w2, **kw).windows.peak.tolist() == [1_100]


def test_a_hit_joins_only_if_it_triggers_before_the_envelope_is_quiet():
    """σ = 0 and a record of zeros after hit 1 (last sample 520): the envelope is quiet
    (all 32 samples 0) from 537 on; a hit of zeros there (peak 0 ≤ 0 + 5 σ: the margin's
    equality) joins when it triggers at 536, and not at 537."""
    x, _, _ = _zero_record()
    x[521:] = 0.0
    for trig, joined in ((536, True), (537, False)):
        w2 = HitWindows(start=[480, trig - 5], trigger=[500, trig], peak=[500, trig + 3],
                        end=[520, trig + 8])
        kw = {"fs": 1e6, "sigma": 0.0, "onset": np.array([498, trig]), "merge": True}
        r = tail_energies(x, w2, **kw)
        assert r.kept.tolist() == ([0] if joined else [0, 1])
        _assert_same(r, _reference(x, w2, **kw))


def test_the_end_rule_margin_is_five_sigmas_in_volts(rng):
    """The envelope rule at σ = 1 mV: a strong burst (150 σ, τ = 1.5 ms) whose tail
    re-crosses the threshold at 6.5 ms (joined), and a new burst of 300 σ at 8 ms while the
    first is still above the noise (its own hit: its peak is far above the envelope + 5 σ)."""
    sig, n = 1e-3, 30_000
    x = rng.normal(0.0, sig, n) + _tone(n, 5_000, amp=150 * sig, tau=1_500.0, f=0.03)
    x += _tone(n, 8_000, amp=300 * sig, tau=100.0, f=0.05)
    pk = lambda lo, hi: lo + int(np.argmax(np.abs(x[lo:hi + 1])))  # noqa: E731
    w = HitWindows(start=[4_990, 6_490, 7_990], trigger=[5_001, 6_500, 8_001],
                   peak=[pk(5_001, 5_800), pk(6_500, 6_560), pk(8_001, 8_600)],
                   end=[5_800, 6_560, 8_600])
    kw = {"fs": 1e6, "sigma": sig, "onset": np.array([5_000, 6_500, 8_000]), "merge": True}
    r = tail_energies(x, w, **kw)
    assert r.kept.tolist() == [0, 2]
    assert r.windows.end.tolist() == [6_560, 8_600]
    _assert_same(r, _reference(x, w, **kw))
    assert r.columns["tail_end_sample"][0] == 7_968  # hit 1 measured up to the burst's window
    # hit 1's envelope at the burst (150 σ·e^(−2) ≈ 20 σ) is far from its peak (≥ 300 σ)
    h = tails._analyse_many(x, np.array([4_968]), np.array([w.peak[0]]), np.array([6_560]),
                            np.array([7_968]), np.array([sig]), w=32, n_tail=10_000,
                            name="x").get(0)
    assert 10 * sig < h.envelope(int(w.peak[2])) < 40 * sig
    assert h.b_free > 8_001
