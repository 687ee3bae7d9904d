"""Coherent (superposed-epoch) stacks of stress and AE activity around stress jumps.

A *stack* cuts one epoch per reference time (a stress jump) out of a quantity,
puts the epochs on a common relative axis and summarises them bin by bin:
mean, median, quantiles, the number of epochs that cover each bin, a bootstrap
confidence band of the mean, and a *null* stack built from randomly placed
epochs, so that a feature of the stack (e.g. "HF activity rises before jumps")
can be given a significance (:meth:`Stack.significance`).

Three kinds of data are stacked, all through :func:`stack`:

- a continuous trace (the stress, an RMS envelope): each epoch is resampled on
  a common relative grid by linear interpolation (the paper's "mean stress
  jump", Fig. 9a);
- an event catalog: counts of events per bin, or the sum of a column per bin
  (``signal_strength_Vs``, the paper's V·s energy; Fig. 9b, c);
- the same on plain arrays (:func:`stack_events`, :func:`stack_trace`; the epoch
  arithmetic itself is in :mod:`aeproc.analysis.epochs`).

The Sect. 4.2.3 coincidence statistic is in :mod:`aeproc.analysis.coincidence`. The result class
:class:`Stack` is in :mod:`aeproc.analysis.stack_result`, :func:`save_stacks` / :func:`load_stacks`
in :mod:`aeproc.analysis.stack_io`; all are importable from here.

Epochs are aligned on time (axis in s) or on shear displacement (axis in m,
displacement = ``displacement_rate_m_per_s`` × time since the record start).

Conventions
-----------
- A bin is ``[lo, hi)`` relative to the reference. An epoch contributes to a bin
  only if the whole bin lies inside the record span (events) or the grid point
  lies within the sampled trace (traces); otherwise the epoch's value there is
  NaN and ``n_epochs`` for that bin is one less. Epochs cut by the record ends
  are therefore counted correctly instead of biasing the mean low.
- **Null stack.** ``n_null`` realisations, each of as many epochs as the real
  stack, with reference positions drawn uniformly over the *valid span*: the
  positions whose whole window fits inside the record. By default
  (``null_exclusion=0``) the null epochs may fall near real jumps — the null is
  then "the activity at an arbitrary time", and the test is conservative.
  ``null_exclusion=r`` removes positions within ``r`` (axis units) of any real
  jump. An empty valid span raises :class:`~aeproc.core.errors.AeprocError`.
- **Bootstrap.** ``n_boot`` resamples of the epochs with replacement (multinomial
  weights, one matrix product); the band is the percentile interval of the
  resampled means at level ``ci``.
- **Empty catalog.** An empty catalog is a measurement (no event in any window):
  the stack is all zeros with ``n_epochs`` counted as usual, and a
  :class:`UserWarning` says the catalog was empty. No jumps, or a window longer
  than the record, raise :class:`~aeproc.core.errors.AeprocError`.
- **Progress.** Each bootstrap resample and each null realisation is one tick of the
  callback of the current context (``aeproc.analysis._progress.ticking``, set by
  :func:`aeproc.pipeline.process`); the random numbers do not depend on it.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

import aeproc.analysis.epochs as _epochs
from aeproc.analysis._progress import tick
from aeproc.analysis.epochs import (
    axis_scale,
    check_references,
    event_epochs,
    ns_of,
    null_references,
    span_ns,
    summaries,
    trace_epochs,
)
from aeproc.analysis.stack_io import load_stacks, save_stacks
from aeproc.analysis.stack_result import Significance, Stack
from aeproc.core._util import get_logger
from aeproc.core._version import __version__
from aeproc.core.errors import AeprocError
from aeproc.settings._base import Settings, set_field
from models._checks import choice, finite_array, in_range, positive, positive_int

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from obspy import Trace

__all__ = [
    "Align", "CatalogBins", "Significance", "Stack", "StackAlignment", "StackLabels",
    "StackStatistics", "TraceGrid", "load_stacks", "save_stacks", "stack", "stack_events",
    "stack_trace",
]

log = get_logger(__name__)

Align = Literal["time", "displacement"]


@dataclass(frozen=True)
class StackStatistics(Settings):
    """The statistics of a stack: quantiles, the bootstrap band and the null stack.

    Attributes
    ----------
    quantiles : sequence of float
        Quantile levels summarised per point (in [0, 1]).
    n_boot : int
        Bootstrap resamples of the epochs (0: no band).
    ci : float
        Level of the bootstrap band and of :meth:`Stack.null_band`.
    n_null : int
        Null realisations (0: no null stack).
    null_exclusion : float
        Distance (axis units) around real jumps where null epochs may not be placed.
    """

    quantiles: Sequence[float] = (0.25, 0.75)
    n_boot: int = 1000
    ci: float = 0.95
    n_null: int = 1000
    null_exclusion: float = 0.0

    def __post_init__(self) -> None:
        set_field(self, "quantiles",
                  tuple(in_range("quantile level", q, 0, 1) for q in self.quantiles))
        set_field(self, "n_boot", positive_int("n_boot", self.n_boot, minimum=0))
        set_field(self, "ci", in_range("ci", self.ci, 0, 1, closed="neither"))
        set_field(self, "n_null", positive_int("n_null", self.n_null, minimum=0))
        set_field(self, "null_exclusion",
                  positive("null_exclusion", self.null_exclusion, allow_zero=True))


@dataclass(frozen=True)
class StackLabels(Settings):
    """Labels stored on a :class:`Stack`: its ``name``, ``unit`` and ``axis_unit`` (s or m)."""

    name: str = "stack"
    unit: str = ""
    axis_unit: str = "s"


@dataclass(frozen=True)
class TraceGrid(Settings):
    """The common relative grid of trace stacks.

    Attributes
    ----------
    step : float or None
        Grid spacing (axis units); None: the sample spacing (no smoothing). The grid
        always contains 0.
    baseline : {"none", "onset"}
        ``"onset"`` subtracts each epoch's value at relative 0 (stacks the change across
        the jump; the stack stays linear).
    """

    step: float | None = None
    baseline: Literal["none", "onset"] = "none"

    def __post_init__(self) -> None:
        choice("baseline", self.baseline, ("none", "onset"))


@dataclass(frozen=True)
class StackAlignment(Settings):
    """The relative axis of :func:`stack`: time (s) or shear displacement (m).

    Attributes
    ----------
    align : {"time", "displacement"}
        Displacement = ``displacement_rate_m_per_s`` × time since the record start.
    displacement_rate_m_per_s : float or None
        Shear rate, required for ``align="displacement"``.
    """

    align: Align = "time"
    displacement_rate_m_per_s: float | None = None


@dataclass(frozen=True)
class CatalogBins(Settings):
    """How :func:`stack` bins a catalog.

    Attributes
    ----------
    span : Trace or (start, end) or None
        Record span of the catalog: the Trace it was detected on, int64 ns, or float
        seconds. Required for catalogs.
    bins : int or array_like
        Number of bins over the window, or relative edges (axis units).
    quantity : {"counts", "sum"}
        Events per bin, or the sum of ``column`` per bin.
    column : str
        Column summed for ``quantity="sum"`` (default the V·s "energy").
    """

    span: Any = None
    bins: Any = 40
    quantity: Literal["counts", "sum"] = "counts"
    column: str = "signal_strength_Vs"

    def __post_init__(self) -> None:
        choice("quantity", self.quantity, ("counts", "sum"))


def _settings(where: str, options: dict[str, Any], **groups: tuple[Any, Settings]) -> list:
    """Each settings object (given, or the default) with its fields given flat in ``options``.

    ``groups`` maps a parameter name to ``(given or None, default)``; a flat name that no
    group has raises :class:`~aeproc.core.errors.AeprocError` naming the allowed ones.
    """
    objs = {g: default if given is None else given for g, (given, default) in groups.items()}
    owner = {n: g for g, obj in objs.items() for n in obj.option_names()}
    unknown = sorted(set(options) - set(owner))
    if unknown:
        raise AeprocError(f"{where}: unknown option {unknown[0]!r}; allowed: "
                          f"{', '.join(sorted(owner))}")
    return [obj.with_options(**{k: v for k, v in options.items() if owner[k] == g})
            for g, obj in objs.items()]


def _build(
    epochs_of,
    references: np.ndarray,
    *,
    axis: np.ndarray,
    edges: np.ndarray | None,
    valid: tuple[float, float],
    labels: StackLabels,
    kind: str,
    statistics: StackStatistics,
    rng: np.random.Generator,
    settings: dict[str, Any],
) -> Stack:
    st = statistics
    levels = st.quantiles
    epochs = epochs_of(references)
    s = summaries(epochs, quantile_levels=levels, n_boot=st.n_boot, ci=st.ci, rng=rng)
    tick(st.n_boot)  # the bootstrap resamples (one matrix product per chunk, in summaries)
    null = None
    if st.n_null > 0:
        refs = null_references(references, valid=valid, exclusion=st.null_exclusion,
                                size=(st.n_null, references.size), rng=rng, what=labels.name)
        null = np.empty((st.n_null, axis.size))
        # realisations per block: their epochs (and the temporaries of event_epochs /
        # trace_epochs) stay within EPOCH_CHUNK values, whatever the number of jumps
        rows = max(1, _epochs.EPOCH_CHUNK // max(references.size * axis.size, 1))
        for i in range(0, st.n_null, rows):
            block = refs[i : i + rows]
            e = epochs_of(block.ravel()).reshape(block.shape[0], block.shape[1], axis.size)
            null[i : i + rows] = e.mean(axis=1)  # null epochs lie wholly in the record: no NaN
            tick(block.shape[0])
    settings = {**settings, "n_boot": st.n_boot, "ci": st.ci, "n_null": st.n_null,
                "null_exclusion": st.null_exclusion, "null_valid_span": list(valid),
                "quantile_levels": list(levels), "aeproc_version": __version__}
    return Stack(name=labels.name, unit=labels.unit, axis=axis, axis_unit=labels.axis_unit,
                 edges=edges, epochs=epochs, references=np.asarray(references, dtype=float),
                 mean=s["mean"], median=s["median"], quantile_levels=levels,
                 quantiles=s["quantiles"], n_epochs=s["n_epochs"], ci=st.ci, ci_low=s["ci_low"],
                 ci_high=s["ci_high"], null=null, kind=kind, settings=settings)


def _window(before: float, after: float, span: tuple[float, float], what: str, unit: str):
    before = float(before)
    after = float(after)
    if not (np.isfinite(before) and np.isfinite(after)) or before + after <= 0:
        raise AeprocError(
            f"window (before={before:g}, after={after:g}) {unit} must have before + after > 0"
        )
    length = span[1] - span[0]
    if before + after > length:
        raise AeprocError(
            f"window before={before:g} + after={after:g} = {before + after:g} {unit} is longer "
            f"than the record span of {what} ({length:g} {unit}); shorten the window"
        )
    return before, after


_COMMON_DOC = """\
    statistics : StackStatistics, optional
        Quantile levels, bootstrap band and null stack (default ``StackStatistics()``).
    rng : numpy.random.Generator or int or None
        Source of randomness for the bootstrap and the null.
    **options
        Fields of the settings objects above given flat (``n_boot=200``, ``n_null=0``);
        they replace those of the objects. An unknown name raises
        :class:`~aeproc.core.errors.AeprocError` listing the allowed ones.
"""


def _common_doc(func):
    """Put the shared parameter text where the docstring says ``<common>``."""
    func.__doc__ = func.__doc__.replace("    <common>\n", _COMMON_DOC + "\n")
    return func


@_common_doc
def stack_events(
    positions: np.ndarray,
    references: np.ndarray,
    *,
    before: float,
    after: float,
    bins: int | np.ndarray = 40,
    span: tuple[float, float],
    weights: np.ndarray | None = None,
    labels: StackLabels | None = None,
    statistics: StackStatistics | None = None,
    rng: np.random.Generator | int | None = None,
    **options: Any,
) -> Stack:
    """Stack event counts (or weight sums) per bin around reference positions.

    Parameters
    ----------
    positions : array_like, shape (n_events,)
        Event positions (s or m since the record start).
    references : array_like, shape (n_epochs,)
        Jump positions, same origin and unit.
    before, after : float
        Window ``[-before, +after]`` around each reference (axis units, > 0 in sum).
    bins : int or array_like
        Number of equal bins over the window, or increasing relative edges.
    span : (start, end)
        Record span of the catalog (axis units).
    weights : array_like, optional
        Per-event values to sum per bin (counts when None).
    labels : StackLabels, optional
        Name and units stored on the Stack; default ``StackLabels("events",
        "events per bin", "s")`` (``name``, ``unit``, ``axis_unit`` also flat).
    <common>
    Returns
    -------
    Stack

    Examples
    --------
    >>> s = stack_events([0.9, 1.9, 2.95], [1.0, 2.0, 3.0], before=0.5, after=0.5, bins=2,
    ...                  span=(0.0, 4.0), n_boot=0, n_null=0)
    >>> s.mean.tolist(), s.n_epochs.tolist()
    ([1.0, 0.0], [3, 3])
    """
    labels, statistics = _settings(
        "stack_events", options, labels=(labels, StackLabels("events", "events per bin")),
        statistics=(statistics, StackStatistics()),
    )
    name, axis_unit = labels.name, labels.axis_unit
    span = (float(span[0]), float(span[1]))
    ref = check_references(references)
    pos = finite_array("event positions", positions, ndim=1)
    if weights is not None:
        weights = finite_array("weights", weights, ndim=1)
        if weights.shape != pos.shape:
            raise AeprocError(f"weights has shape {weights.shape}, positions {pos.shape}")
    if np.ndim(bins) == 0:
        nb = positive_int("bins", bins)
        edges = np.linspace(-float(before), float(after), nb + 1)
        before, after = _window(before, after, span, name, axis_unit)
    else:
        edges = finite_array("bins", bins, ndim=1)
        if edges.size < 2 or np.any(np.diff(edges) <= 0):
            raise AeprocError(f"bins edges must be ≥ 2 increasing values, got {edges!r}")
        _window(-edges[0], edges[-1], span, name, axis_unit)
    if pos.size == 0:
        warnings.warn(f"{name}: the catalog is empty; the stack is all zeros", stacklevel=2)
    valid = (span[0] - edges[0], span[1] - edges[-1])
    return _build(
        lambda r: event_epochs(pos, r, edges=edges, span=span, weights=weights), ref,
        axis=0.5 * (edges[1:] + edges[:-1]), edges=edges, valid=valid, labels=labels,
        kind="events", statistics=statistics, rng=np.random.default_rng(rng),
        settings={"before": float(-edges[0]), "after": float(edges[-1]),
                  "n_bins": int(edges.size - 1), "span": list(span),
                  "weighted": weights is not None, "n_events": int(pos.size)},
    )


@_common_doc
def stack_trace(
    x: np.ndarray,
    references: np.ndarray,
    *,
    x0: float,
    dx: float,
    before: float,
    after: float,
    grid: TraceGrid | None = None,
    labels: StackLabels | None = None,
    statistics: StackStatistics | None = None,
    rng: np.random.Generator | int | None = None,
    **options: Any,
) -> Stack:
    """Stack a uniformly sampled series around reference positions.

    Parameters
    ----------
    x : array_like, shape (n_samples,)
        Series; sample k at ``x0 + k * dx`` (axis units).
    references : array_like, shape (n_epochs,)
    x0, dx : float
        First-sample position and sample spacing (s, or m when aligned on displacement).
    before, after : float
        Window ``[-before, +after]`` (axis units).
    grid : TraceGrid, optional
        Grid ``step`` of the common relative axis (default ``dx``: one point per sample)
        and ``baseline`` (``"onset"`` stacks the change across the jump); both also flat.
    labels : StackLabels, optional
        Name and units stored on the Stack; default ``StackLabels("trace", "", "s")``
        (``name``, ``unit``, ``axis_unit`` also flat).
    <common>
    Returns
    -------
    Stack

    Examples
    --------
    >>> s = stack_trace([0., 1, 2, 3, 4, 5], [2.0, 3.0], x0=0, dx=1, before=1, after=1,
    ...                 n_boot=0, n_null=0)
    >>> s.axis.tolist(), s.mean.tolist()
    ([-1.0, 0.0, 1.0], [1.5, 2.5, 3.5])
    """
    grid, labels, statistics = _settings(
        "stack_trace", options, grid=(grid, TraceGrid()),
        labels=(labels, StackLabels("trace")), statistics=(statistics, StackStatistics()),
    )
    name, baseline = labels.name, grid.baseline
    y = finite_array(f"trace {name}", x, ndim=1)
    if y.size < 2:
        raise AeprocError(f"trace {name} has {y.size} samples; need at least 2 to stack")
    dx = positive("dx", dx)
    step = dx if grid.step is None else positive("step", grid.step)
    ref = check_references(references)
    span = (float(x0), float(x0) + (y.size - 1) * dx)
    before, after = _window(before, after, span, f"trace {name}", labels.axis_unit)
    k0, k1 = math.floor(before / step + 1e-9), math.floor(after / step + 1e-9)
    axis = np.arange(-k0, k1 + 1) * step

    def epochs_of(r: np.ndarray) -> np.ndarray:
        e = trace_epochs(y, r, x0=span[0], dx=dx, grid=axis)
        if baseline == "onset":
            e = e - trace_epochs(y, r, x0=span[0], dx=dx, grid=np.zeros(1))
        return e

    return _build(
        epochs_of, ref, axis=axis, edges=None, valid=(span[0] + k0 * step, span[1] - k1 * step),
        labels=labels, kind="trace", statistics=statistics, rng=np.random.default_rng(rng),
        settings={"before": before, "after": after, "step": step, "baseline": baseline,
                  "dx": dx, "span": list(span)},
    )


# --------------------------------------------------------------------------------------
# adapter layer: Traces, catalogs and jump tables
# --------------------------------------------------------------------------------------


@_common_doc
def stack(
    data: Trace | pd.DataFrame,
    jumps: pd.DataFrame | np.ndarray,
    *,
    before: float,
    after: float,
    alignment: StackAlignment | None = None,
    catalog: CatalogBins | None = None,
    grid: TraceGrid | None = None,
    name: str | None = None,
    statistics: StackStatistics | None = None,
    rng: np.random.Generator | int | None = None,
    **options: Any,
) -> Stack:
    """Superposed-epoch stack of a trace or a catalog around stress jumps.

    Parameters
    ----------
    data : obspy.Trace or pandas.DataFrame
        A continuous quantity (stress in Pa, an RMS envelope in V, ...) or an
        event catalog with ``onset_ns`` (and ``column`` when ``quantity="sum"``).
    jumps : DataFrame or array_like
        Jump table of :func:`aeproc.analysis.jumps.find` (its ``onset_ns``), or int64 ns
        since the epoch, or float seconds in the origin of ``span``.
    before, after : float
        Window ``[-before, +after]`` in s (``align="time"``) or m (``"displacement"``).
    alignment : StackAlignment, optional
        Relative axis: ``align`` ("time" or "displacement") and
        ``displacement_rate_m_per_s`` (required for displacement); both also flat.
    catalog : CatalogBins, optional
        Catalog stacks: record ``span`` (the Trace the catalog was detected on, int64 ns,
        or float seconds; required for catalogs), ``bins``, ``quantity`` ("counts" or
        "sum") and the summed ``column``; all also flat.
    grid : TraceGrid, optional
        Trace stacks: grid ``step`` (axis units; default one sample) and ``baseline``
        ("onset" subtracts each epoch's value at the jump); both also flat.
    name : str, optional
        Stack name; default from the trace id or the quantity.
    <common>
    Returns
    -------
    Stack
        Axis relative to the jumps, in s or m.

    Notes
    -----
    Times are converted to seconds since the record start from exact int64
    nanoseconds (one integer subtraction, then one division), so MHz sample
    timing is kept.
    """
    import pandas as pd
    from obspy import Trace

    al, cb, grid, statistics = _settings(
        "stack", options, alignment=(alignment, StackAlignment()),
        catalog=(catalog, CatalogBins()), grid=(grid, TraceGrid()),
        statistics=(statistics, StackStatistics()),
    )
    scale, axis_unit = axis_scale(al.align, al.displacement_rate_m_per_s)
    ref_ns = ns_of(jumps, "jumps")
    common = {"statistics": statistics, "rng": rng}
    settings = {"align": al.align, "displacement_rate_m_per_s": al.displacement_rate_m_per_s}
    if isinstance(data, Trace):
        t0 = int(data.stats.starttime.ns)
        # int64 ns: exact difference first; floats: seconds since the trace start
        ref = ((ref_ns - t0) / 1e9 if ref_ns is not None else np.asarray(jumps, float)) * scale
        unit = str(data.stats.get("aeproc", {}).get("unit", ""))
        s = stack_trace(data.data, ref, x0=0.0, dx=data.stats.delta * scale, before=before,
                        after=after, grid=grid,
                        labels=StackLabels(name or data.id, unit, axis_unit), **common)
    elif isinstance(data, pd.DataFrame):
        quantity, column, span = cb.quantity, cb.column, cb.span
        sp_ns = span_ns(span)
        ev_ns = ns_of(data, "catalog")
        if sp_ns is not None:
            if ref_ns is None:
                raise AeprocError("span is in ns: give jumps as a jump table or int64 ns")
            ref = (ref_ns - sp_ns[0]) / 1e9 * scale
            pos = (ev_ns - sp_ns[0]) / 1e9 * scale
            sp = (0.0, (sp_ns[1] - sp_ns[0]) / 1e9 * scale)
        elif span is not None:
            if ref_ns is not None:
                raise AeprocError("span is in float seconds: give jumps as float seconds too")
            ref = np.asarray(jumps, dtype=float) * scale
            pos = data["onset_s"].to_numpy(dtype=float) * scale
            sp = (float(span[0]) * scale, float(span[1]) * scale)
        else:
            raise AeprocError("stacking a catalog needs span= (the record's Trace or start/end)")
        weights = None
        unit = "events per bin"
        if quantity == "sum":
            if column not in data.columns:
                raise AeprocError(f"catalog has no column {column!r} to sum; columns are "
                                  f"{list(data.columns)}")
            weights = data[column].to_numpy(dtype=float)
            unit = f"{_unit_of(column)} per bin"
        s = stack_events(pos, ref, before=before, after=after, bins=cb.bins, span=sp,
                         weights=weights, labels=StackLabels(name or quantity, unit, axis_unit),
                         **common)
        settings |= {"quantity": quantity, "column": column if quantity == "sum" else None}
    else:
        raise AeprocError(f"data must be an obspy Trace or a catalog DataFrame, got "
                          f"{type(data).__name__}")
    return dataclasses.replace(s, settings={**s.settings, **settings})


def _unit_of(column: str) -> str:
    units = {"Vs": "V s", "V2s": "V^2 s", "V": "V", "s": "s", "Pa": "Pa", "N": "N", "J": "J"}
    return units.get(column.rsplit("_", 1)[-1], "")
