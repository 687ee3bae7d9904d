"""The steps of :func:`aeproc.pipeline.process` (detect, spectra, jumps, stacks, statistics)
and the progress units they tick; a data-dependent failure of a step becomes a reason in
:attr:`Results.skipped`.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Collection, Iterator, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core._util import get_logger
from aeproc.core.errors import AeprocError
from aeproc.settings import Detection, Jumps, Processing, Spectra, Stacks, Statistics
from aeproc.settings.processing import ROLES
from models._checks import positive

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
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


#: Catalog columns each step reads (a catalog handed to :func:`process` needs those of the
#: steps it runs; ``onset_ns`` always: record span checks, figures).
CATALOG_COLUMNS: dict[str, tuple[str, ...]] = {
    "detect": ("onset_ns",),
    "spectra": ("trace_id", "onset_sample"),
    "stacks": ("onset_ns", "signal_strength_Vs"),
    "stats": ("signal_strength_Vs",),
}


def check_catalogs(catalogs: Mapping[str, Any] | None,
                   steps: Collection[str]) -> dict[str, pd.DataFrame]:
    """The catalogs handed to :func:`process` (``catalogs=``), checked before any data are read.

    Each key must be a role of :data:`aeproc.settings.processing.ROLES`, each value a
    DataFrame with the columns the requested ``steps`` read (:data:`CATALOG_COLUMNS`),
    ``onset_ns`` and ``onset_sample`` as integers and ``signal_strength_Vs`` as numbers.

    Raises
    ------
    AeprocError
        One line naming the role, the column or type found and what is allowed.
    """
    import pandas as pd

    if catalogs is None:
        return {}
    if not isinstance(catalogs, Mapping):
        raise AeprocError(f"catalogs must be a mapping role -> DataFrame (roles "
                          f"{', '.join(ROLES)}), got {type(catalogs).__name__}")
    need = sorted({c for step in ("detect", *steps) for c in CATALOG_COLUMNS.get(step, ())})
    out: dict[str, pd.DataFrame] = {}
    for role, cat in catalogs.items():
        if role not in ROLES:
            raise AeprocError(f"catalogs: unknown role {role!r}; allowed: {', '.join(ROLES)}")
        if not isinstance(cat, pd.DataFrame):
            raise AeprocError(f"catalogs[{role!r}] must be a pandas DataFrame (a hit catalog), "
                              f"got {type(cat).__name__}")
        missing = [c for c in need if c not in cat.columns]
        if missing:
            raise AeprocError(f"catalogs[{role!r}] lacks column(s) {missing}, needed by the "
                              f"steps {', '.join(sorted(steps))}; it has {list(cat.columns)}")
        for col, kinds, what in (("onset_ns", "iu", "integers (ns since the epoch)"),
                                 ("onset_sample", "iu", "integers (samples)"),
                                 ("signal_strength_Vs", "iuf", "numbers (V s)")):
            if col in cat.columns and cat[col].dtype.kind not in kinds:
                raise AeprocError(f"catalogs[{role!r}] column {col!r} has dtype "
                                  f"{cat[col].dtype}; allowed: {what}")
        out[role] = cat
    return out


def _thresholds_of(res: Results, role: str, cat: pd.DataFrame,
                   used: Mapping[str, Any]) -> None:
    """Record the threshold each trace of a role's catalog used (its ``attrs["traces"]``)."""
    traces = (cat.attrs.get("traces") or {}) if isinstance(cat.attrs, Mapping) else {}
    thresholds = [i["threshold_V"] for i in traces.values()
                  if isinstance(i, Mapping) and i.get("threshold_V") is not None]
    res.settings.setdefault("detect_used", {})[role] = {
        **used, "threshold_V": max(thresholds) if thresholds else None}
    res.settings.setdefault("thresholds_V", {})[role] = {
        tid: i.get("threshold_V") for tid, i in traces.items() if isinstance(i, Mapping)}


def _supplied(res: Results, by_role, role: str, cat: pd.DataFrame) -> None:
    """Install a catalog handed to :func:`process`: checked against the role's traces and
    recorded as supplied (settings and provenance), not detected."""
    import pandas as pd

    ids = {tr.id for tr in by_role[role]}
    if not ids:
        raise AeprocError(f"catalogs[{role!r}] was given but the recording has no channel "
                          f"with role {role!r}")
    if "trace_id" in cat.columns:
        found = set(map(str, pd.unique(cat["trace_id"])))
        if found - ids:
            raise AeprocError(f"catalogs[{role!r}] has trace_id(s) {sorted(found - ids)} that "
                              f"are not {role.upper()} traces of the recording; allowed: "
                              f"{sorted(ids)}")
    record = {"rows": len(cat), "detected": False,
              "inputs": list((cat.attrs or {}).get("inputs") or [])}
    res.settings.setdefault("catalogs_supplied", {})[role] = record
    res.provenance.setdefault("catalogs_supplied", {})[role] = record
    _thresholds_of(res, role, cat, {**((cat.attrs or {}).get("detector") or {}),
                                    "catalog": "supplied"})
    res.catalogs[role] = cat


def _detect(res: Results, by_role, detection: Mapping[str, Detection], *,
            supplied: Mapping[str, pd.DataFrame] | None = None, detect: bool = True) -> None:
    """Each role's catalog: the one handed in (``supplied``), else detected (when ``detect``)
    and written a superblock at a time to a temporary file, of which only
    :data:`~aeproc.pipeline._catalogs.COLUMNS` are read back (:mod:`aeproc.pipeline._catalogs`).
    """
    from obspy import Stream

    from aeproc.detection.detector import detect_to_file
    from aeproc.pipeline._catalogs import catalog_folder, read_columns

    supplied = supplied or {}
    folder = None
    for role in ROLES:
        key = f"detect:{role}"
        if role in supplied:
            _supplied(res, by_role, role, supplied[role])
            cat = supplied[role]
        elif not detect:
            continue
        elif not by_role[role]:
            res.skipped[key] = f"no channel with role {role!r} in the recording"
            continue
        else:
            with _step(res, key):
                s = detection[role]
                folder = folder or catalog_folder()
                path = folder.path / f"catalog_{role}.h5"
                ids = detect_to_file(Stream(by_role[role]), s, output=path, roles=(role,),
                                     displacement_rate_m_per_s=res.displacement_rate_m_per_s)
                cat = read_columns(path, ids["trace_id"].array, ids.attrs)
                _thresholds_of(res, role, cat, s.options())
                res.catalogs.attach(role, path, cat, folder)
            if role not in res.catalogs:
                continue
        if not len(cat):
            why = ("the catalog handed in has no rows" if role in supplied else
                   f"no hit crossed the detection threshold ({detection[role].hits.to_dict()})")
            res.skipped[f"catalog:{role}"] = f"the {role.upper()} catalog is empty: {why}"


#: Hits whose spectra are computed at once (:func:`_role_spectrum`); more spectra than this
#: go to a scratch file, averaged a block of frequencies at a time.
SPECTRA_BATCH_HITS = 8192
#: Bytes of spectra (all hits x a block of ≥ 2 frequency bins) averaged at once from the
#: scratch file (the average's temporaries are ~3 times this).
SPECTRA_BLOCK_BYTES = 1 << 24


def _spectra(res: Results, by_role, spectra: Mapping[str, Spectra]) -> None:
    for role in ROLES:
        key = f"spectra:{role}"
        cat = res.catalogs.get_columns(role)
        if cat is None or not len(cat):
            res.skipped[key] = f"no {role.upper()} events to take spectra of"
            continue
        with _step(res, key):
            from aeproc.analysis.spectra import spectral_peaks

            s = spectra[role]
            rows = cat if s.spectrum_max_events is None else cat.iloc[:s.spectrum_max_events]
            avg, unit = _role_spectrum(by_role[role], rows, s, role=role)
            res.spectra[role] = avg
            res.spectrum_units[role] = unit
            f = avg.freqs_Hz
            res.peaks[role] = spectral_peaks(f, avg.mean, fmin_Hz=f[1],
                                             min_prominence_dB=s.peak_prominence_dB,
                                             max_peaks=5)


def _role_spectrum(traces: list, rows: pd.DataFrame, s: Spectra, *, role: str,
                   batch_hits: int = SPECTRA_BATCH_HITS,
                   block_bytes: int = SPECTRA_BLOCK_BYTES) -> tuple[Any, str]:
    """(average spectrum, unit) of the hits ``rows`` of one role, in bounded memory.

    :func:`aeproc.analysis.spectra.catalog_spectra` of the rows (hits whose frame runs past
    the record dropped), one trace at a time (sorted ids) and ``batch_hits`` hits at a
    time; the spectra of the traces sharing the first trace's frequencies are averaged
    (:func:`aeproc.analysis.spectra.average_spectrum`). Up to ``batch_hits`` spectra stay in
    memory; more go to an (unlinked) scratch file laid out by blocks of frequency bins, each
    block's columns contiguous for all hits, and are averaged one block (about
    ``block_bytes``, at least two bins) at a time: each bin's mean, spread and quantiles are
    those of its own column, so the result is that of the whole matrix, bit for bit.
    """
    import warnings

    import pandas as pd
    from obspy import Stream

    from aeproc.analysis.spectra import average_spectrum, catalog_spectra

    tid = rows["trace_id"]
    codes, ids = (tid.cat.codes.to_numpy(), list(tid.cat.categories)) if isinstance(
        tid.dtype, pd.CategoricalDtype) else pd.factorize(tid.to_numpy(dtype=object))
    order = sorted(range(len(ids)), key=lambda k: str(ids[k]))  # as catalog_spectra groups
    stream = Stream(traces)
    first = None
    tiles: _Tiles | None = None
    held: list[np.ndarray] = []
    try:
        for k in order:
            at = np.flatnonzero(codes == k)
            for lo in range(0, at.size, batch_hits):
                sub = rows.iloc[at[lo:lo + batch_hits]][["onset_sample"]].assign(
                    trace_id=str(ids[k]))
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)  # dropped edge hits
                    got = catalog_spectra(stream, sub, window_s=s.spectrum_window_s,
                                          pretrigger_s=s.spectrum_pretrigger_s,
                                          incomplete="drop")
                for es in got.values():
                    first = first or es
                    if not np.array_equal(es.freqs_Hz, first.freqs_Hz):
                        continue
                    amps = np.ascontiguousarray(es.amplitudes, dtype=np.float64)
                    if tiles is None and sum(map(len, held)) + len(amps) > batch_hits:
                        tiles = _Tiles(len(rows), first.freqs_Hz.size, block_bytes)
                        for h in held:
                            tiles.append(h)
                        held = []
                    if tiles is None:
                        held.append(amps)
                    else:
                        tiles.append(amps)
        if first is None:
            raise AeprocError(f"every {role.upper()} hit's frame runs past the record")
        f = first.freqs_Hz
        if tiles is None:
            return average_spectrum(f, np.concatenate(held)), first.unit
        return tiles.average(f), first.unit
    finally:
        if tiles is not None:
            tiles.close()


class _Tiles:
    """Spectra (rows) of up to ``n_max`` hits in an unlinked scratch file, by column blocks.

    Block ``b`` holds columns ``edges[b]:edges[b+1]`` of every row, contiguous (row-major
    ``n_max x width``): appending a batch of rows writes one slab per block; averaging reads
    one block at a time (``np.fromfile``, no map whose pages would stay resident).
    """

    def __init__(self, n_max: int, n_cols: int, block_bytes: int) -> None:
        import tempfile

        from aeproc.io._scratch import scratch_root

        # blocks of ≥ 2 columns: numpy then sums each column row after row, as over the
        # whole matrix (a single column would be summed pairwise: another rounding)
        width = max(2, int(block_bytes) // (8 * max(n_max, 1)))
        edges = [*range(0, n_cols, width), n_cols]
        if len(edges) > 2 and edges[-1] - edges[-2] == 1:
            del edges[-2]
        self.edges, self.n_max, self.n = edges, n_max, 0
        self.offsets = [8 * n_max * c0 for c0 in edges[:-1]]  # bytes: block b at n_max*c0
        root = scratch_root()
        root.mkdir(parents=True, exist_ok=True)
        self.fh = tempfile.TemporaryFile(  # noqa: SIM115 (closed in close())
            dir=root, prefix="aeproc-scratch-spectra-")

    def append(self, amps: np.ndarray) -> None:
        """Rows ``amps`` (float64, C order) after those already written."""
        r = len(amps)
        if self.n + r > self.n_max:
            raise AeprocError(f"more spectra ({self.n + r}) than the {self.n_max} hits")
        for off, c0, c1 in zip(self.offsets, self.edges[:-1], self.edges[1:], strict=True):
            self.fh.seek(off + 8 * self.n * (c1 - c0))
            self.fh.write(np.ascontiguousarray(amps[:, c0:c1]).tobytes())
        self.n += r

    def average(self, f: np.ndarray) -> Any:
        """:func:`aeproc.analysis.spectra.average_spectrum` of the rows, block by block."""
        from aeproc.analysis.spectra import AverageSpectrum, average_spectrum

        parts = []
        for off, c0, c1 in zip(self.offsets, self.edges[:-1], self.edges[1:], strict=True):
            self.fh.seek(off)
            block = np.frombuffer(self.fh.read(8 * self.n * (c1 - c0)), dtype=np.float64)
            parts.append(average_spectrum(f[c0:c1], block.reshape(self.n, c1 - c0)))
        p0 = parts[0]
        return AverageSpectrum(
            f, np.concatenate([p.mean for p in parts]), np.concatenate([p.std for p in parts]),
            np.concatenate([p.sem for p in parts]), p0.quantile_levels,
            np.concatenate([p.quantiles for p in parts], axis=1), self.n, p0.average)

    def close(self) -> None:
        self.fh.close()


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
        cat = res.catalogs.get_columns(role)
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
    lf = res.catalogs.get_columns("lf")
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
        cat = res.catalogs.get_columns(role)
        if cat is None or not len(cat):
            res.skipped[key] = f"no {role.upper()} events for energy statistics"
            continue
        if "signal_strength_Vs" not in cat.columns:
            res.skipped[key] = f"{role.upper()} catalog has no signal_strength_Vs column"
            continue
        with _step(res, key):
            res.stats[role] = energy_statistics(cat["signal_strength_Vs"].to_numpy(float),
                                                n_boot=cfg.gof_boot, rng=rng,
                                                xmin_candidates=cfg.xmin_candidates)


def energy_statistics(energies_Vs: np.ndarray, *, min_tail: int = 50, n_boot: int = 0,
                      rng: np.random.Generator | None = None,
                      xmin_candidates: int | None = None) -> dict[str, Any]:
    """Power-law fit of event energies (:func:`aeproc.analysis.stats.fit_power_law`), for the
    report.

    ``x_min`` is chosen by the KS distance with at least ``min(min_tail, n // 2)`` events in
    the tail (so small catalogs still get a fit, with a larger standard error); ``n_boot``
    bootstrap refits (with ``rng``) give the goodness-of-fit p-value; ``xmin_candidates``
    as for :func:`~aeproc.analysis.stats.fit_power_law` (None: the exact scan).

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
                              rng=rng, xmin_candidates=xmin_candidates)
    return {"n": int(x.size), "alpha": fit.alpha, "alpha_se": fit.alpha_se, "xmin": fit.xmin,
            "n_tail": fit.n_tail, "ks_D": fit.ks_D, "p_value": fit.p_value, "fit": fit}


#: Samples :func:`rms_envelope` converts to float64 at once (8 MB, and as many mapped pages
#: of the record resident before they are released); each window's value is computed from
#: its own samples only, so the envelope does not depend on it.
RMS_BLOCK_SAMPLES = 1 << 20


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
    # whole windows, ~RMS_BLOCK_SAMPLES at a time (float64): a long (memory-mapped) record
    # is never converted whole, and its pages are released after each block
    per = max(1, RMS_BLOCK_SAMPLES // n)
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

