"""Stress jumps: abrupt drops of shear stress in the force trace, and the loading before them.

Array functions (samples, Pa) and Trace adapters (seconds, ns, metadata):

- :func:`shear_stress` — force Trace (V or N) → shear-stress Trace (Pa), via the calibration
  (N/V) and the shear area (m²);
- :func:`find` — stress Trace → one row per jump (:func:`find_drops` and
  :func:`classify_loading` on the array);
- :func:`displacement_m` — the displacement axis ``rate × time since the record start``.

Detection algorithm (:func:`find_drops`)
----------------------------------------
1. *Step statistic.* ``D[i] = mean(s[i−L:i]) − mean(s[i:i+L])`` with ``L = window_samples``: the
   drop across a short two-sided window (a matched filter for a step). An instantaneous drop
   Δ gives ``D = Δ`` at the step (minus ``slope·L`` on a loading ramp); white noise of rms σ
   gives ``std(D) = σ √(2/L)``. ``L`` should exceed the longest drop duration.
2. *Hysteresis.* A candidate starts where ``D ≥ trigger_fraction · min_drop_Pa`` and lasts
   while ``D ≥ hysteresis · trigger_fraction · min_drop_Pa``. Candidates closer than
   ``min_separation_samples`` are merged into one jump (a release in several steps is one
   release).
3. *Levels.* Straight lines are fitted by least squares to the stress just before the
   candidate (``level_samples``, not reaching back past the previous candidate) and just after
   it (not reaching the next one). Their values at the onset and end are ``stress_before_Pa``
   and ``stress_after_Pa``; ``drop_Pa`` is their difference, so noise enters only through
   the fits (standard error ≈ ``2σ/√n`` per level), not through single noisy samples.
4. *Onset and end.* The step sample is where ``D`` peaks in the candidate; the onset is the
   last sample before it still above ``before line − 10 % drop``, the end the first sample from
   it below ``after line + 10 % drop`` (the 10–90 % convention of rise times).
   ``duration_s = (end − onset)/fs``; an instantaneous drop has ``end = onset + 1``.
5. Candidates with ``drop_Pa < min_drop_Pa`` are discarded and the survivors re-measured
   (their level fits may now reach further), until none is discarded.

Loading phase (:func:`classify_loading`, the paper's Fig. 7)
-------------------------------------------------------------
The loading segment before a jump runs from the end of the previous jump (or the record
start) to its onset. Straight lines fitted to its first and last thirds give the initial and
final loading rates r₀, r₁ (Pa/s). The rule:

- ``"release"`` — no loading before this jump: the segment is shorter than
  ``min_loading_samples`` or r₀ ≤ 0 (the stress is still falling: a release in steps);
- ``"jamming"`` — r₁ ≥ ``plastic_slope_ratio`` · r₀: stress still builds at (nearly) its
  initial rate up to the jump (phase 1 of Fig. 7);
- ``"plastic"`` — r₁ < ``plastic_slope_ratio`` · r₀: decaying stress accumulation before the
  jump (phase 2).

``plastic_onset_s`` is where a running slope (window of a third of the segment) first falls
below ``plastic_slope_ratio · r₀`` (NaN for jamming/release): the jamming→plastic boundary
drawn in Fig. 7.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError
from models._checks import finite_array, in_range, positive, positive_int

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Trace

__all__ = [
    "JUMP_COLUMNS",
    "PHASES",
    "Drops",
    "classify_loading",
    "displacement_m",
    "find",
    "find_drops",
    "noise_rms_Pa",
    "shear_stress",
]

log = get_logger(__name__)

PHASES = ("jamming", "plastic", "release")
JUMP_COLUMNS = (
    "onset_ns", "onset_sample", "end_sample", "time_s", "displacement_m", "stress_before_Pa",
    "stress_after_Pa", "drop_Pa", "duration_s", "phase", "loading_rate_start_Pa_per_s",
    "loading_rate_end_Pa_per_s", "plastic_onset_s",
)


# --------------------------------------------------------------------------- stress


def shear_stress(
    force_trace: Trace, *, area_m2: float, calibration_N_per_V: float | None = None
) -> Trace:
    """Shear stress (Pa) from a force trace: ``τ = calibration · v / area``.

    Parameters
    ----------
    force_trace : Trace
        In V (``stats.aeproc.unit == "V"``, or no aeproc metadata) or in N.
    area_m2 : float
        Shear area (the experiment's ``shear_area_m2``).
    calibration_N_per_V : float, optional
        Load-cell calibration. Default: ``stats.aeproc.calibration["calibration_N_per_V"]``.
        Required for a trace in V; ignored (must be None) for a trace in N.

    Returns
    -------
    Trace
        A new trace in Pa (``stats.aeproc.unit = "Pa"``), processing recorded.

    Examples
    --------
    >>> from obspy import Trace
    >>> tr = Trace(np.array([0.5, 1.0]), header={"sampling_rate": 1600.0})
    >>> shear_stress(tr, area_m2=0.01, calibration_N_per_V=200.0).data.tolist()
    [10000.0, 20000.0]
    """
    from copy import deepcopy

    from obspy import Trace
    from obspy.core.util import AttribDict

    area = positive("area_m2", area_m2)
    meta = force_trace.stats.get("aeproc", None) or AttribDict()
    unit = meta.get("unit", "V")
    cal_meta = (meta.get("calibration") or {}).get("calibration_N_per_V")
    if unit == "Pa":
        raise AeprocError(f"trace {force_trace.id}: already a stress in Pa; pass it to find()")
    if unit == "N":
        if calibration_N_per_V is not None:
            raise AeprocError(
                f"trace {force_trace.id} is already in N; calibration_N_per_V="
                f"{calibration_N_per_V} would be applied twice (pass None)"
            )
        cal = 1.0
    elif unit == "V":
        cal = calibration_N_per_V if calibration_N_per_V is not None else cal_meta
        if cal is None:
            raise AeprocError(
                f"force trace {force_trace.id} is in V and has no calibration: pass "
                "calibration_N_per_V (load-cell N/V) or set calibration_N_per_V in the "
                "experiment's force channel"
            )
        cal = positive("calibration_N_per_V", cal)
    else:
        raise AeprocError(f"force trace {force_trace.id} has unit {unit!r}; expected 'V' or 'N'")
    # the samples converted once (no copy of the input's samples first, then a float64 one):
    # float64 inputs and product, the bits of ``asarray(data, float64) * (cal / area)``
    out = Trace(np.multiply(force_trace.data, cal / area, dtype=np.float64),
                header=deepcopy(force_trace.stats))  # as Trace.copy(), without the samples
    new_meta = AttribDict(dict(meta))
    new_meta["unit"] = "Pa"
    new_meta["calibration"] = {**dict(meta.get("calibration") or {}), "calibration_N_per_V": cal}
    new_meta["shear_area_m2"] = area
    out.stats.aeproc = new_meta
    out.stats.processing = [*force_trace.stats.get("processing", []),
                            f"aeproc.analysis.jumps.shear_stress(area_m2={area}, N_per_V={cal})"]
    return out


def displacement_m(trace: Trace, *, displacement_rate_m_per_s: float) -> np.ndarray:
    """Shear displacement of each sample: ``rate × (time since the record start)`` in m."""
    rate = positive("displacement_rate_m_per_s", displacement_rate_m_per_s)
    return np.arange(trace.stats.npts) * (rate / trace.stats.sampling_rate)


# --------------------------------------------------------------------------- array layer


@dataclass(frozen=True, eq=False)
class Drops:
    """Stress drops found by :func:`find_drops` (one entry per jump; samples, Pa)."""

    onset: np.ndarray  # int64 sample of the onset (last sample above before − 10 % drop)
    end: np.ndarray  # int64 sample of the end (first sample below after + 10 % drop)
    before_Pa: np.ndarray  # noqa: N815 - unit suffix
    after_Pa: np.ndarray  # noqa: N815

    @property
    def drop_Pa(self) -> np.ndarray:  # noqa: N802 - unit suffix
        """``before_Pa − after_Pa``."""
        return self.before_Pa - self.after_Pa


def _poly_at(s: np.ndarray, lo: int, hi: int, at: np.ndarray, deg: int) -> np.ndarray:
    """Least-squares polynomial through ``s[lo:hi]`` evaluated at samples ``at``.

    The degree drops to what the samples support, at least 3 samples per coefficient
    (``min(deg, n // 3 - 1)``: a mean for fewer than 6 samples, a line for 6 to 8); NaN if
    empty.
    """
    n = hi - lo
    at = np.asarray(at, dtype=np.float64)
    if n <= 0:
        return np.full(at.shape, np.nan)
    deg = min(deg, max(n // 3 - 1, 0))
    mid, half = (lo + hi - 1) / 2, max((hi - lo) / 2, 1.0)  # scaled abscissa: well conditioned
    coef = np.polynomial.polynomial.polyfit((np.arange(lo, hi) - mid) / half, s[lo:hi], deg)
    return np.polynomial.polynomial.polyval((at - mid) / half, coef)


def _regions(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and stop (exclusive) indices of the runs of True in ``mask``."""
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def find_drops(
    stress_Pa: Any,
    *,
    fs: float,
    min_drop_Pa: float,
    window_samples: int,
    min_separation_samples: int,
    level_samples: int,
    trigger_fraction: float = 0.5,
    hysteresis: float = 0.5,
) -> Drops:
    """Abrupt stress drops ≥ ``min_drop_Pa`` (the algorithm is in the module docstring).

    Parameters
    ----------
    stress_Pa : array_like
        Shear stress samples (Pa).
    fs : float
        Sampling rate (Hz); only checked here (everything counts in samples).
    min_drop_Pa : float
        Smallest drop reported (the paper resolves > 30 Pa).
    window_samples : int
        ``L`` of the step statistic; longer than the longest drop.
    min_separation_samples : int
        Candidates closer than this are merged into one jump.
    level_samples : int
        Samples fitted on each side for the levels before and after.
    trigger_fraction, hysteresis : float
        Candidate thresholds ``trigger_fraction·min_drop`` (start) and
        ``hysteresis·trigger_fraction·min_drop`` (continue), both in (0, 1].

    Examples
    --------
    >>> s = np.r_[np.linspace(0, 100, 500), np.linspace(20, 120, 500)]
    >>> d = find_drops(s, fs=1.0, min_drop_Pa=30, window_samples=8, min_separation_samples=8,
    ...                level_samples=100)
    >>> d.onset.tolist(), d.end.tolist(), np.round(d.drop_Pa, 1).tolist()
    ([499], [500], [80.0])
    """
    positive("fs", fs)
    s = finite_array("stress_Pa", stress_Pa, ndim=1)
    min_drop = positive("min_drop_Pa", min_drop_Pa)
    L = positive_int("window_samples", window_samples)
    sep = positive_int("min_separation_samples", min_separation_samples, minimum=0)
    W = positive_int("level_samples", level_samples, minimum=3)
    trig = in_range("trigger_fraction", trigger_fraction, 0, 1, closed="right")
    hyst = in_range("hysteresis", hysteresis, 0, 1, closed="right")
    empty = Drops(*(np.empty(0, dtype=np.int64),) * 2, *(np.empty(0),) * 2)
    if s.size < 2 * L + 1:
        return empty
    D = _step_statistic(s, L)
    hi_thr, lo_thr = trig * min_drop, hyst * trig * min_drop
    starts, stops = _regions(lo_thr <= D)
    keep = [k for k in range(starts.size) if D[starts[k] : stops[k]].max() >= hi_thr]
    starts, stops = starts[keep], stops[keep]
    if starts.size == 0:
        return empty
    gaps = starts[1:] - stops[:-1]
    first = np.r_[True, gaps >= sep]  # merge candidates closer than the minimum separation
    a = starts[first]
    b = np.maximum.reduceat(stops, np.flatnonzero(first))
    # Levels are fitted up to the neighbouring candidates; a rejected candidate must not cut a
    # neighbour's fit short (short fits are noisy and would pass noise as drops), so measure,
    # reject, and re-measure the survivors until none is rejected.
    keep = np.ones(a.size, dtype=bool)
    while True:
        d = _measure(s, D, a[keep], b[keep], W)
        ok = np.isfinite(d.before_Pa) & (d.drop_Pa >= min_drop)
        if ok.all():
            return d
        keep[np.flatnonzero(keep)[~ok]] = False
        if not keep.any():
            return empty


#: samples of the step statistic computed at once (bounds its temporaries: ~16 MB)
_D_BLOCK = 1 << 20


def _step_statistic(s: np.ndarray, L: int) -> np.ndarray:
    """``D[i] = mean(s[i−L:i]) − mean(s[i:i+L])`` for ``L ≤ i ≤ n − L`` (0 elsewhere).

    Box means from the cumulative sum of the centred samples (centring keeps them accurate),
    ``c = [0, cumsum(s − mean)]``, built block by block: each block's first term carries the
    previous sum, so the additions are those of one ``cumsum`` (the same bits); the
    statistic is evaluated in blocks of :data:`_D_BLOCK`. Whole-record memory: ``c`` and
    ``D`` only (the whole-array expression held ~7 record-length temporaries).
    """
    n = s.size
    mean = s.mean()
    c = np.empty(n + 1)
    c[0] = 0.0
    for lo in range(0, n, _D_BLOCK):
        x = s[lo : lo + _D_BLOCK] - mean
        x[0] += c[lo]
        np.cumsum(x, out=c[lo + 1 : lo + 1 + x.size])
    D = np.zeros(n)
    for lo in range(L, n - L + 1, _D_BLOCK):
        hi = min(lo + _D_BLOCK, n - L + 1)
        D[lo:hi] = (c[lo:hi] - c[lo - L : hi - L]) / L - (c[lo + L : hi + L] - c[lo:hi]) / L
    return D


def _measure(s: np.ndarray, D: np.ndarray, a: np.ndarray, b: np.ndarray, W: int) -> Drops:
    """Levels, onset and end of the candidates ``[a, b)`` (steps 3 and 4 of the algorithm)."""
    onsets, ends, before, after = [], [], [], []
    for k in range(a.size):
        lo_b = b[k - 1] if k > 0 else 0
        hi_a = a[k + 1] if k + 1 < a.size else s.size
        lo, hi = int(a[k]), int(b[k])
        idx = np.arange(lo, hi)
        # the before line also at lo − 1 (≥ lo_b, ≥ 0: D < lo_thr before sample L and between
        # candidates): the fall-back onset below may be the sample just before the candidate
        pre = _poly_at(s, max(lo_b, lo - W), lo, np.arange(lo - 1, hi), 2)  # may curve (plastic)
        post = _poly_at(s, hi, min(hi_a, hi + W), idx, 1)  # reloading starts straight (jamming)
        drop = float(np.median(pre[1:] - post))
        h = int(np.argmax(D[lo:hi]))  # the step: first sample after the largest box-mean drop
        if not np.isfinite(drop) or drop <= 0:
            onsets.append(lo + h)
            ends.append(lo + h)
            before.append(np.nan)
            after.append(np.nan)
            continue
        up = np.flatnonzero(s[lo : lo + h] >= (pre[1:] - 0.1 * drop)[:h])
        dn = np.flatnonzero(s[lo + h : hi] <= (post + 0.1 * drop)[h:])
        # no sample above: the onset is the sample just before the step (lo − 1 when the step
        # is the candidate's first sample), so that end ≥ onset + 1 always
        on = lo + (int(up[-1]) if up.size else h - 1)
        en = lo + h + (int(dn[0]) if dn.size else 0)
        onsets.append(on)
        ends.append(en)
        before.append(float(pre[on - lo + 1]))
        after.append(float(post[en - lo]))
    return Drops(np.asarray(onsets, dtype=np.int64), np.asarray(ends, dtype=np.int64),
                 np.asarray(before, dtype=np.float64), np.asarray(after, dtype=np.float64))


def _slope(s: np.ndarray, lo: int, hi: int) -> float:
    n = hi - lo
    if n < 3:
        return np.nan
    t = np.arange(n, dtype=np.float64) - (n - 1) / 2
    return float(np.dot(t, s[lo:hi]) / np.dot(t, t))


def classify_loading(
    stress_Pa: Any,
    onsets: Any,
    ends: Any,
    *,
    fs: float,
    plastic_slope_ratio: float = 0.5,
    min_loading_samples: int = 10,
) -> pd.DataFrame:
    """Classify the loading segment before each jump as jamming / plastic / release.

    The rule is in the module docstring. ``onsets`` and ``ends`` are the jumps' samples in
    time order. Returns a DataFrame with ``phase``, ``loading_rate_start_Pa_per_s``,
    ``loading_rate_end_Pa_per_s`` and ``plastic_onset_sample`` (−1 where none).

    Examples
    --------
    >>> s = np.r_[np.linspace(0, 100, 300), 100 * np.sqrt(np.linspace(0, 1, 300))]
    >>> classify_loading(s, [299, 599], [300, 600], fs=1.0).phase.tolist()
    ['jamming', 'plastic']
    """
    fs = positive("fs", fs)
    s = finite_array("stress_Pa", stress_Pa, ndim=1)
    ratio = in_range("plastic_slope_ratio", plastic_slope_ratio, 0, 1, closed="neither")
    nmin = positive_int("min_loading_samples", min_loading_samples, minimum=3)
    on = np.asarray(onsets, dtype=np.int64)
    en = np.asarray(ends, dtype=np.int64)
    phase, r0s, r1s, pl = [], [], [], []
    for k in range(on.size):
        lo, hi = (int(en[k - 1]) + 1 if k > 0 else 0), int(on[k]) + 1
        n = hi - lo
        m = max(n // 3, 3)
        r0 = _slope(s, lo, lo + m) * fs if n >= nmin else np.nan
        r1 = _slope(s, hi - m, hi) * fs if n >= nmin else np.nan
        p_on = -1
        if not n >= nmin or not r0 > 0:
            label = "release"
        elif r1 >= ratio * r0:
            label = "jamming"
        else:
            label = "plastic"
            c = np.cumsum(np.r_[0.0, s[lo:hi] - s[lo]])
            tc = np.cumsum(np.r_[0.0, np.arange(n, dtype=np.float64)])
            tt = np.cumsum(np.r_[0.0, np.arange(n, dtype=np.float64) ** 2])
            ts = np.cumsum(np.r_[0.0, np.arange(n) * (s[lo:hi] - s[lo])])
            j = np.arange(n - m + 1)
            St, Ss = tc[j + m] - tc[j], c[j + m] - c[j]
            Stt, Sts = tt[j + m] - tt[j], ts[j + m] - ts[j]
            run = (m * Sts - St * Ss) / (m * Stt - St * St) * fs  # running least-squares slope
            slow = np.flatnonzero(run < ratio * r0)
            p_on = lo + int(slow[0]) + m // 2 if slow.size else -1
        phase.append(label)
        r0s.append(r0)
        r1s.append(r1)
        pl.append(p_on)
    return pd.DataFrame({
        "phase": pd.Categorical(phase, categories=PHASES),
        "loading_rate_start_Pa_per_s": np.asarray(r0s, dtype=np.float64),
        "loading_rate_end_Pa_per_s": np.asarray(r1s, dtype=np.float64),
        "plastic_onset_sample": np.asarray(pl, dtype=np.int64),
    })


# --------------------------------------------------------------------------- Trace layer


def noise_rms_Pa(stress_Pa: Any) -> float:  # noqa: N802 - unit suffix
    """Robust white-noise rms of a stress record: 1.4826 · MAD(diff) / √2.

    First differences remove the loading trend; the median ignores the (sparse) jumps.

    Examples
    --------
    >>> x = np.random.default_rng(0).normal(scale=10.0, size=100_000) + np.arange(100_000)
    >>> round(noise_rms_Pa(x))
    10
    """
    d = np.diff(np.asarray(stress_Pa, dtype=np.float64))
    if d.size == 0:
        return 0.0
    # in place, one record-length array: the median reorders ``d`` but leaves its values,
    # so |d − median| and its median are the same numbers
    med = np.median(d, overwrite_input=True)
    np.subtract(d, med, out=d)
    np.abs(d, out=d)
    return float(1.4826 * np.median(d, overwrite_input=True) / np.sqrt(2))



def find(
    stress_trace: Trace,
    *,
    min_drop_Pa: float,
    min_separation_s: float = 0.05,
    window_s: float = 0.02,
    level_window_s: float = 0.5,
    displacement_rate_m_per_s: float | None = None,
    trigger_fraction: float = 0.5,
    hysteresis: float = 0.5,
    plastic_slope_ratio: float = 0.5,
) -> pd.DataFrame:
    """Stress jumps in a shear-stress Trace (Pa), one row per jump, in time order.

    Parameters
    ----------
    stress_trace : Trace
        Shear stress in Pa (from :func:`shear_stress`).
    min_drop_Pa : float
        Smallest drop reported (Pa).
    min_separation_s : float
        Drops closer than this merge into one jump.
    window_s : float
        Half-width of the step statistic; longer than the longest drop (default 20 ms,
        32 samples at 1.6 kHz, so ``std(D) = 0.25 σ``).
    level_window_s : float
        Stress fitted on each side for the levels before and after (default 0.5 s: the level
        error is ≈ ``2σ/√(fs·level_window_s)`` per side, 0.07 σ at 1.6 kHz).
    displacement_rate_m_per_s : float, optional
        Shear displacement rate; gives ``displacement_m`` (NaN without it).
    trigger_fraction, hysteresis, plastic_slope_ratio : float
        See :func:`find_drops` and :func:`classify_loading`.

    Returns
    -------
    DataFrame
        Columns :data:`JUMP_COLUMNS`: ``onset_ns`` (int64, exact), ``onset_sample``,
        ``end_sample``, ``time_s`` (onset since the record start), ``displacement_m``,
        ``stress_before_Pa``, ``stress_after_Pa``, ``drop_Pa``, ``duration_s``, ``phase``,
        ``loading_rate_start_Pa_per_s``, ``loading_rate_end_Pa_per_s``, ``plastic_onset_s``.
        Zero rows when none is found; ``attrs`` hold the settings and the trace id.
    """
    from aeproc.core.timing import onset_ns

    meta = stress_trace.stats.get("aeproc", None) or {}
    unit = meta.get("unit", "Pa")
    if unit != "Pa":
        raise AeprocError(
            f"trace {stress_trace.id} is in {unit!r}, not Pa: convert the force trace with "
            "aeproc.analysis.jumps.shear_stress(trace, area_m2=..., calibration_N_per_V=...) first"
        )
    fs = float(stress_trace.stats.sampling_rate)

    def samples(name: str, v: float, minimum: int) -> int:
        return max(minimum, round(positive(name, v, allow_zero=minimum == 0) * fs))

    L = samples("window_s", window_s, 1)
    sep = samples("min_separation_s", min_separation_s, 0)
    W = samples("level_window_s", level_window_s, 3)
    rate = None
    if displacement_rate_m_per_s is not None:
        rate = positive("displacement_rate_m_per_s", displacement_rate_m_per_s)
    try:
        s = finite_array("stress_Pa", stress_trace.data, ndim=1)
    except ValueError as exc:
        raise AeprocError(f"trace {stress_trace.id}: {exc}") from None
    noise = noise_rms_Pa(s)
    if noise > 0 and min_drop_Pa < 1.5 * noise:
        import warnings

        warnings.warn(
            f"trace {stress_trace.id}: min_drop_Pa={min_drop_Pa:g} is below 1.5× the noise rms "
            f"(≈ {noise:.3g} Pa from sample differences): expect noise to pass as jumps",
            stacklevel=2,
        )
    d = find_drops(s, fs=fs, min_drop_Pa=min_drop_Pa, window_samples=L,
                   min_separation_samples=sep, level_samples=W,
                   trigger_fraction=trigger_fraction, hysteresis=hysteresis)
    cls = classify_loading(s, d.onset, d.end, fs=fs, plastic_slope_ratio=plastic_slope_ratio)
    t = d.onset / fs
    pl = cls["plastic_onset_sample"].to_numpy()
    df = pd.DataFrame({
        "onset_ns": np.asarray(onset_ns(stress_trace, d.onset), dtype=np.int64),
        "onset_sample": d.onset,
        "end_sample": d.end,
        "time_s": t,
        "displacement_m": t * rate if rate is not None else np.full(t.size, np.nan),
        "stress_before_Pa": d.before_Pa,
        "stress_after_Pa": d.after_Pa,
        "drop_Pa": d.drop_Pa,
        "duration_s": (d.end - d.onset) / fs,
        "phase": cls["phase"],
        "loading_rate_start_Pa_per_s": cls["loading_rate_start_Pa_per_s"],
        "loading_rate_end_Pa_per_s": cls["loading_rate_end_Pa_per_s"],
        "plastic_onset_s": np.where(pl >= 0, pl / fs, np.nan),
    })
    df.attrs.update({
        "trace_id": stress_trace.id, "sampling_rate_Hz": fs,
        "starttime_ns": int(stress_trace.stats.starttime.ns), "min_drop_Pa": float(min_drop_Pa),
        "min_separation_s": float(min_separation_s), "window_s": float(window_s),
        "level_window_s": float(level_window_s), "trigger_fraction": float(trigger_fraction),
        "hysteresis": float(hysteresis), "plastic_slope_ratio": float(plastic_slope_ratio),
        "displacement_rate_m_per_s": rate, "noise_rms_Pa": noise,
    })
    log.info("trace %s: %d stress jumps ≥ %g Pa", stress_trace.id, len(df), min_drop_Pa)
    return df
