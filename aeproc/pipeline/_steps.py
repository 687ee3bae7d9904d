"""The steps of :func:`aeproc.pipeline.process` (detect, spectra, jumps, stacks, statistics)
and the progress units they tick; a data-dependent failure of a step becomes a reason in
:attr:`Results.skipped`.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError
from aeproc.settings import Detection, Jumps, Processing, Spectra, Stacks, Statistics
from aeproc.settings.processing import ROLES
from models._checks import positive

if TYPE_CHECKING:  # pragma: no cover
    from obspy import Stream, Trace


from aeproc.pipeline._results import Results

log = get_logger(__name__)


#: Sub-steps of each step, the units of the progress bar (detection and spectra per role;
#: the six stacks and the coincidence; statistics per role; a skipped one still counts).
SUBSTEPS = {"detect": 2, "spectra": 2, "jumps": 1, "stacks": 7, "stats": 2}


_BAR: contextvars.ContextVar[Any] = contextvars.ContextVar("aeproc_pipeline_bar", default=None)


@contextlib.contextmanager
def _step(results: Results, key: str) -> Iterator[None]:
    """Record a data-dependent failure of one step as a reason instead of raising."""
    from aeproc.analysis._progress import ticking

    ticks = _BAR.get()
    start = ticks.n if ticks is not None else 0
    try:
        with ticking(ticks):  # the realisations inside tick too (progress_units)
            yield
    except ValueError as exc:  # AeprocError and the validation helpers' ValueError
        log.info("step %s skipped: %s", key, exc, exc_info=log.isEnabledFor(10))
        results.skipped[key] = str(exc)
    finally:
        if ticks is not None:  # one sub-step done (SUBSTEPS)
            ticks.postfix(key)
            ticks(1)
            log.debug("step %s: %d progress units", key, ticks.n - start)


def _traces(stream: Stream, role: str) -> list[Trace]:
    return [tr for tr in stream if (tr.stats.get("aeproc", {}) or {}).get("role") == role]


def progress_units(cfg: Processing) -> dict[str, int]:
    """Units of the progress bar per step: its sub-steps (:data:`SUBSTEPS`) and the
    realisations inside them (bootstrap resamples and null stacks of the six stacks, the
    stress stack has no null; goodness-of-fit bootstraps of the two energy fits)."""
    st, n_stacks = cfg.stacks, SUBSTEPS["stacks"] - 1  # the coincidence is one unit
    return {**SUBSTEPS,
            "stacks": SUBSTEPS["stacks"] + n_stacks * st.n_boot + (n_stacks - 1) * st.n_null,
            "stats": SUBSTEPS["stats"] * (1 + cfg.statistics.gof_boot)}


@contextlib.contextmanager
def progress_bar(progress: Any, *, desc: str, total: int) -> Iterator[Any]:
    """The bar ``total`` more units of work go to, or None.

    ``progress`` False or None: no bar (None). True: a tqdm bar over ``total`` units,
    closed at the end. A tqdm-like object (``update(n)`` and a writable ``total``, e.g. a
    bar an outer call opened): ``total`` is added to its total and it is left open, so
    several calls (:func:`process`, then the report's figures) advance one bar.
    """
    if progress is None or progress is False:
        yield None
        return
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, desc=desc, unit="step")
        try:
            yield bar
        finally:
            bar.close()
        return
    progress.total = (progress.total or 0) + total
    if hasattr(progress, "refresh"):
        progress.refresh()
    yield progress


class _Ticks:
    """Units handed to a tqdm-like bar (none when it is None), counted so that a step
    (:func:`progress_units`) can be topped up to its share when some of it was skipped."""

    def __init__(self, bar: Any):
        self.bar, self.n, self._end = bar, 0, 0

    def __call__(self, k: int) -> None:
        if k > 0 and self.bar is not None:
            self.bar.update(k)
        self.n += max(k, 0)

    def planned(self, units: int) -> int:
        self._end += units
        return self._end

    def up_to(self, end: int) -> None:
        self(end - self.n)

    def postfix(self, text: str) -> None:
        if hasattr(self.bar, "set_postfix_str"):
            self.bar.set_postfix_str(text, refresh=True)  # each sub-step is named on screen


def _detect(res: Results, by_role, detection: Mapping[str, Detection]) -> None:
    from obspy import Stream

    from aeproc.detection.detector import detect

    for role in ROLES:
        key = f"detect:{role}"
        if not by_role[role]:
            res.skipped[key] = f"no channel with role {role!r} in the recording"
            continue
        with _step(res, key):
            s = detection[role]
            cat = detect(Stream(by_role[role]), s, roles=(role,),
                         displacement_rate_m_per_s=res.displacement_rate_m_per_s)
            thresholds = [i["threshold_V"] for i in cat.attrs["traces"].values()
                          if i["threshold_V"] is not None]
            res.settings.setdefault("detect_used", {})[role] = {
                **s.options(), "threshold_V": max(thresholds) if thresholds else None}
            res.settings.setdefault("thresholds_V", {})[role] = {
                tid: i["threshold_V"] for tid, i in cat.attrs["traces"].items()}
            res.catalogs[role] = cat
            if not len(cat):
                res.skipped[f"catalog:{role}"] = (
                    f"the {role.upper()} catalog is empty: no hit crossed the detection "
                    f"threshold ({s.hits.to_dict()})"
                )


def _spectra(res: Results, by_role, spectra: Mapping[str, Spectra]) -> None:
    from obspy import Stream

    for role in ROLES:
        key = f"spectra:{role}"
        cat = res.catalogs.get(role)
        if cat is None or not len(cat):
            res.skipped[key] = f"no {role.upper()} events to take spectra of"
            continue
        with _step(res, key):
            from aeproc.analysis.spectra import average_spectrum, catalog_spectra, spectral_peaks

            s = spectra[role]
            rows = cat if s.spectrum_max_events is None else cat.iloc[:s.spectrum_max_events]
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # dropped edge hits: counted below
                per_trace = catalog_spectra(Stream(by_role[role]), rows,
                                            window_s=s.spectrum_window_s,
                                            pretrigger_s=s.spectrum_pretrigger_s,
                                            incomplete="drop")
            if not per_trace:
                raise AeprocError(f"every {role.upper()} hit's frame runs past the record")
            # one average per role over the traces that share the first trace's frequencies
            first = next(iter(per_trace.values()))
            same = [s for s in per_trace.values() if np.array_equal(s.freqs_Hz, first.freqs_Hz)]
            amps = np.concatenate([s.amplitudes for s in same])
            avg = average_spectrum(first.freqs_Hz, amps)
            res.spectra[role] = avg
            res.spectrum_units[role] = first.unit
            f = first.freqs_Hz
            res.peaks[role] = spectral_peaks(f, avg.mean, fmin_Hz=f[1],
                                             min_prominence_dB=spectra[role].peak_prominence_dB,
                                             max_peaks=5)


def _jumps(res: Results, force: list, cfg: Jumps, *, calibration_N_per_V: float | None,
           area: float | None, rate: float | None) -> None:
    if not force:
        res.skipped["jumps"] = "no channel with role 'force': no stress trace, no jumps"
        return
    if area is None:
        res.skipped["jumps"] = ("shear_area_m2 unknown (not in the experiment file): cannot "
                                "turn the force into a stress")
        return
    with _step(res, "jumps"):
        from aeproc.analysis import jumps as jumps_mod

        stress = jumps_mod.shear_stress(force[0], area_m2=area,
                                        calibration_N_per_V=calibration_N_per_V)
        res.stress = stress
        kw = {} if cfg.min_separation_s is None else {"min_separation_s": cfg.min_separation_s}
        table = jumps_mod.find(stress, min_drop_Pa=cfg.min_drop_Pa,
                               displacement_rate_m_per_s=rate, **kw)
        res.jumps = table
        if not len(table):
            raise AeprocError(
                f"no stress jump with a drop ≥ min_drop_Pa={cfg.min_drop_Pa:g} Pa in the force "
                "trace"
            )


def _stacks(res: Results, by_role, cfg: Stacks, *, rate: float | None,
            rng: np.random.Generator) -> None:
    from aeproc.analysis.coincidence import coincidence
    from aeproc.analysis.stacking import stack

    if res.jumps is None or not len(res.jumps):
        why = res.skipped.get("jumps", "no jumps")
        res.skipped["stacks"] = f"no stress jumps to stack on ({why})"
        return
    align = cfg.align or ("displacement" if rate else "time")
    before, after, bins, precursor = cfg.before, cfg.after, cfg.bins, cfg.precursor_window
    n_null, rms_window_s = cfg.n_null, cfg.rms_window_s
    scale = rate if align == "displacement" else 1.0
    t = np.sort(res.jumps["onset_ns"].to_numpy(np.int64))
    interval = float(np.median(np.diff(t))) / 1e9 * scale if t.size > 1 else None
    if before is None or after is None:
        if interval is None:
            res.skipped["stacks"] = ("one jump only: give stack_before/stack_after, the "
                                     "default window is a fraction of the median jump interval")
            return
        before = 0.8 * interval if before is None else before
        after = 0.4 * interval if after is None else after
    if precursor is None:
        precursor = (-before / 4, 0.0)
    res.settings["stack_window"] = {"align": align, "before": before, "after": after,
                                    "unit": "m" if align == "displacement" else "s",
                                    "precursor_window": list(precursor)}
    common = {"before": before, "after": after, "align": align,
              "displacement_rate_m_per_s": rate, "n_boot": cfg.n_boot, "n_null": n_null,
              "null_exclusion": cfg.null_exclusion, "rng": rng}
    if res.stress is not None:
        with _step(res, "stack:stress"):
            step = max(res.stress.stats.delta * scale, (before + after) / 2000)
            # no null for the stress: a stress level at random times tests nothing, and the
            # null of a long trace stack is its main cost (benchmarks/bench_stacking.py)
            res.stacks["stress"] = stack(res.stress, res.jumps, step=step, name="stress",
                                         **{**common, "n_null": 0})
    for role in ROLES:
        cat = res.catalogs.get(role)
        if cat is None:
            res.skipped[f"stack:{role}"] = res.skipped.get(f"detect:{role}", "no catalog")
            continue
        if not len(cat):
            res.skipped[f"stack:{role}"] = f"the {role.upper()} catalog is empty"
            continue
        span = res.spans_ns[role]
        for quantity, suffix in (("counts", "counts"), ("sum", "energy")):
            name = f"{role}_{suffix}"
            with _step(res, f"stack:{name}"):
                res.stacks[name] = stack(cat, res.jumps, quantity=quantity, span=span,
                                         bins=bins, name=name, **common)
                if n_null:
                    res.significance[name] = res.stacks[name].significance(precursor)
    if by_role["hf"]:
        with _step(res, "stack:hf_rms"):
            if rms_window_s is None:
                rms_window_s = (before + after) / bins / scale / 5
                res.settings["rms_window_s_used"] = rms_window_s
            env = rms_envelope(by_role["hf"][0], window_s=rms_window_s)
            env.stats.aeproc["unit"] = env.stats.aeproc.get("unit", "V")
            res.stacks["hf_rms"] = stack(env, res.jumps, name="hf_rms", **common)
            if n_null:
                res.significance["hf_rms"] = res.stacks["hf_rms"].significance(precursor)
    lf = res.catalogs.get("lf")
    if not rate:
        res.skipped["coincidence"] = ("displacement_rate_m_per_s unknown (not in the "
                                      "experiment file): the tolerance is a displacement")
    elif lf is None or not len(lf):
        res.skipped["coincidence"] = "no LF events"
    else:
        with _step(res, "coincidence"):
            res.coincidence = coincidence(lf, res.jumps, tolerance=cfg.coincidence_tolerance_m,
                                          displacement_rate_m_per_s=rate,
                                          span=res.spans_ns["lf"], rng=rng)


def _stats(res: Results, cfg: Statistics, *, rng: np.random.Generator) -> None:
    for role in ROLES:
        key = f"stats:{role}"
        cat = res.catalogs.get(role)
        if cat is None or not len(cat):
            res.skipped[key] = f"no {role.upper()} events for energy statistics"
            continue
        if "signal_strength_Vs" not in cat.columns:
            res.skipped[key] = f"{role.upper()} catalog has no signal_strength_Vs column"
            continue
        with _step(res, key):
            res.stats[role] = energy_statistics(cat["signal_strength_Vs"].to_numpy(float),
                                                n_boot=cfg.gof_boot, rng=rng)


def energy_statistics(energies_Vs: np.ndarray, *, min_tail: int = 50, n_boot: int = 0,
                      rng: np.random.Generator | None = None) -> dict[str, Any]:
    """Power-law fit of event energies (:func:`aeproc.analysis.stats.fit_power_law`), for the
    report.

    ``x_min`` is chosen by the KS distance with at least ``min(min_tail, n // 2)`` events in
    the tail (so small catalogs still get a fit, with a larger standard error); ``n_boot``
    bootstrap refits (with ``rng``) give the goodness-of-fit p-value.

    Returns
    -------
    dict
        ``n``, ``alpha``, ``alpha_se``, ``xmin`` (V·s), ``n_tail``, ``ks_D``, ``p_value``
        (NaN when ``n_boot = 0``) and ``fit`` (the :class:`aeproc.analysis.stats.PowerLawFit`).
    """
    from aeproc.analysis import stats

    x = np.asarray(energies_Vs, dtype=float)
    x = x[np.isfinite(x) & (x > 0)]
    if x.size < 10:
        raise AeprocError(f"{x.size} positive energies: need ≥ 10 for a power-law fit")
    fit = stats.fit_power_law(x, min_tail=max(5, min(min_tail, x.size // 2)), n_boot=n_boot,
                              rng=rng)
    return {"n": int(x.size), "alpha": fit.alpha, "alpha_se": fit.alpha_se, "xmin": fit.xmin,
            "n_tail": fit.n_tail, "ks_D": fit.ks_D, "p_value": fit.p_value, "fit": fit}


def rms_envelope(trace: Trace, *, window_s: float) -> Trace:
    """RMS of ``trace`` over consecutive windows of ``window_s``: a continuous AE feature.

    The envelope sample k covers samples ``[k n, (k + 1) n)`` (``n = round(window_s fs)``)
    and is time-stamped at the window centre; the trace's unit is kept.

    Examples
    --------
    >>> from obspy import Trace
    >>> tr = Trace(np.tile([1.0, -1.0, 3.0, -3.0], 5), header={"sampling_rate": 4.0})
    >>> rms_envelope(tr, window_s=0.5).data.tolist()[:2]
    [1.0, 3.0]
    """
    from obspy import Trace

    from aeproc.core._pages import release

    fs = float(trace.stats.sampling_rate)
    n = round(positive("window_s", window_s) * fs)
    if n < 1 or trace.stats.npts < 2 * n:
        raise AeprocError(
            f"trace {trace.id}: rms window_s={window_s} s must span ≥ 1 sample and fit twice "
            f"in the record ({trace.stats.npts} samples at {fs:g} Hz)"
        )
    m = trace.stats.npts // n
    env = np.empty(m)
    # whole windows, ~2²² samples at a time (float64): a long (memory-mapped) record is
    # never converted whole, and its pages are released after each block
    per = max(1, (1 << 22) // n)
    for a in range(0, m, per):
        b = min(m, a + per)
        x = np.asarray(trace.data[a * n: b * n], dtype=np.float64).reshape(b - a, n)
        env[a:b] = np.sqrt(np.einsum("ij,ij->i", x, x) / n)
        release(trace.data)
    out = Trace(env, header={"sampling_rate": fs / n, "network": trace.stats.network,
                             "station": trace.stats.station, "location": trace.stats.location,
                             "channel": trace.stats.channel,
                             "starttime": trace.stats.starttime + 0.5 * (n - 1) / fs})
    meta = dict(trace.stats.get("aeproc", {}) or {})
    out.stats.aeproc = {**meta, "feature": f"rms over {window_s:g} s"}
    out.stats.processing = [*trace.stats.get("processing", []),
                            f"aeproc.pipeline.rms_envelope(window_s={window_s!r})"]
    return out

