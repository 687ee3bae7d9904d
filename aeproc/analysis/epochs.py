"""The array layer of the stacks: epochs on relative grids, summaries, null placement.

Functions on NumPy arrays of positions (s or m since the record start); the Trace and
catalog adapters are in :mod:`aeproc.analysis.stacking`. Conventions (truncated epochs, the valid
span of null epochs, the bootstrap) are described there.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from aeproc.core.errors import AeprocError
from models._checks import choice, finite_array, positive

CHUNK = 4_000_000  # floats per working block of the bootstrap and coincidence loops (~32 MB)
#: Output values per working block of :func:`event_epochs`, :func:`trace_epochs` and the null
#: loop of the stacks (:mod:`aeproc.analysis.stacking`). Each block makes ~8 temporaries of
#: this size (4 MB each), so a stack's working memory stays ~40 MB however many jumps and
#: null realisations it has; rows are computed independently, so the values do not depend
#: on it.
EPOCH_CHUNK = 1 << 19


# --------------------------------------------------------------------------------------
# interval helpers (shared by the null placement and the coincidence statistic)
# --------------------------------------------------------------------------------------


def merged_intervals(
    centres: np.ndarray, half: float, lo: float, hi: float
) -> tuple[np.ndarray, np.ndarray]:
    """Union of ``[c - half, c + half]`` clipped to ``[lo, hi]``, as disjoint sorted intervals."""
    c = np.sort(np.asarray(centres, dtype=float))
    a = np.clip(c - half, lo, hi)
    b = np.clip(c + half, lo, hi)
    keep = b > a
    a, b = a[keep], b[keep]
    if a.size == 0:
        return a, b
    # equal widths: sorted by start means sorted by end, so a new run starts where a > previous b
    new = np.r_[True, a[1:] > np.maximum.accumulate(b)[:-1]]
    starts = a[new]
    ends = np.maximum.reduceat(b, np.flatnonzero(new))
    return starts, ends


def complement_intervals(lo: float, hi: float, starts: np.ndarray, ends: np.ndarray):
    """``[lo, hi]`` minus the disjoint sorted intervals ``[starts, ends]``."""
    a = np.r_[lo, ends]
    b = np.r_[starts, hi]
    keep = b > a
    return a[keep], b[keep]


def uniform_on_intervals(
    a: np.ndarray, b: np.ndarray, size: Any, rng: np.random.Generator
) -> np.ndarray:
    """Draw positions uniformly on the union of disjoint intervals ``[a, b]``."""
    lengths = b - a
    cum = np.cumsum(lengths)
    u = rng.uniform(0.0, cum[-1], size=size)
    k = np.minimum(np.searchsorted(cum, u, side="right"), len(a) - 1)
    return a[k] + (u - (cum[k] - lengths[k]))


# --------------------------------------------------------------------------------------
# array layer
# --------------------------------------------------------------------------------------


def event_epochs(
    positions: np.ndarray,
    references: np.ndarray,
    *,
    edges: np.ndarray,
    span: tuple[float, float],
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """Counts (or weight sums) of events per relative bin, one row per reference.

    Parameters
    ----------
    positions : array_like, shape (n_events,)
        Event positions (s or m, same origin as ``references``), any order.
    references : array_like, shape (n_epochs,)
        Reference positions (the jumps).
    edges : array_like, shape (n_bins + 1,)
        Increasing relative bin edges; bin k is ``[edges[k], edges[k+1])``.
    span : (start, end)
        Record span; bins not wholly inside it are NaN for that epoch.
    weights : array_like, shape (n_events,), optional
        Sum these per bin instead of counting (e.g. ``signal_strength_Vs``).

    Returns
    -------
    ndarray, shape (n_epochs, n_bins)

    Examples
    --------
    >>> event_epochs([0.1, 0.2, 1.4], [1.0], edges=[-1, 0, 1], span=(0, 3)).tolist()
    [[2.0, 1.0]]
    """
    pos = np.asarray(positions, dtype=float)
    order = np.argsort(pos, kind="stable")
    pos = pos[order]
    # weights summed segment by segment (np.add.reduceat), not as differences of a cumulative
    # sum: a power-law catalog would lose the small bins to cancellation against the large ones
    w = None if weights is None else np.r_[np.asarray(weights, dtype=float)[order], 0.0]
    ref = np.asarray(references, dtype=float)
    e = np.asarray(edges, dtype=float)
    out = np.empty((ref.size, e.size - 1))
    rows = max(1, EPOCH_CHUNK // e.size)
    for i in range(0, ref.size, rows):
        absolute = ref[i : i + rows, None] + e[None, :]
        idx = np.searchsorted(pos, absolute, side="left")
        n_in = np.diff(idx, axis=1)
        if w is None:
            block = n_in.astype(float)
        else:
            sums = np.add.reduceat(w, idx.ravel()).reshape(idx.shape)[:, :-1]
            block = np.where(n_in > 0, sums, 0.0)
        inside = (absolute[:, :-1] >= span[0]) & (absolute[:, 1:] <= span[1])
        out[i : i + rows] = np.where(inside, block, np.nan)
    return out


def trace_epochs(
    x: np.ndarray,
    references: np.ndarray,
    *,
    x0: float,
    dx: float,
    grid: np.ndarray,
) -> np.ndarray:
    """Linearly interpolate a uniformly sampled series on ``references + grid``.

    Parameters
    ----------
    x : array_like, shape (n_samples,)
        The series; sample k sits at ``x0 + k * dx``.
    references : array_like, shape (n_epochs,)
    x0, dx : float
        Position of the first sample and the sample spacing (s or m).
    grid : array_like, shape (n_points,)
        Relative positions to sample each epoch at.

    Returns
    -------
    ndarray, shape (n_epochs, n_points)
        NaN where a point falls outside the sampled range.

    Examples
    --------
    >>> trace_epochs([0., 1., 2., 3.], [1.5], x0=0, dx=1, grid=[-0.5, 0, 2]).tolist()
    [[1.0, 1.5, nan]]
    """
    y = np.asarray(x, dtype=float)
    ref = np.asarray(references, dtype=float)
    g = np.asarray(grid, dtype=float)
    out = np.empty((ref.size, g.size))
    rows = max(1, EPOCH_CHUNK // max(g.size, 1))
    last = y.size - 1
    for i in range(0, ref.size, rows):
        u = (ref[i : i + rows, None] + g[None, :] - x0) / dx  # fractional sample index
        k = np.clip(np.floor(u).astype(np.int64), 0, max(y.size - 2, 0))
        f = u - k
        k1 = np.minimum(k + 1, y.size - 1)
        vals = y[k] * (1 - f) + y[k1] * f
        inside = (u >= -1e-9) & (u <= last + 1e-9)  # 1e-9 sample: round-off at the ends
        out[i : i + rows] = np.where(inside, vals, np.nan)
    return out


def summaries(
    epochs: np.ndarray,
    *,
    quantile_levels: Sequence[float],
    n_boot: int,
    ci: float,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    valid = ~np.isnan(epochs)
    n = valid.sum(axis=0).astype(np.int64)
    filled = np.where(valid, epochs, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = filled.sum(axis=0) / n
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns stay NaN
        median = np.nanmedian(epochs, axis=0)
        qs = (
            np.nanquantile(epochs, list(quantile_levels), axis=0)
            if quantile_levels
            else np.empty((0, epochs.shape[1]))
        )
    lo = np.full(epochs.shape[1], np.nan)
    hi = lo.copy()
    m = epochs.shape[0]
    if n_boot > 0 and m > 0:
        boots = np.empty((n_boot, epochs.shape[1]))
        rows = max(1, CHUNK // max(m, 1))
        for i in range(0, n_boot, rows):
            W = rng.multinomial(m, np.full(m, 1.0 / m), size=min(rows, n_boot - i)).astype(float)
            with np.errstate(invalid="ignore", divide="ignore"):
                boots[i : i + W.shape[0]] = (W @ filled) / (W @ valid)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            lo, hi = np.nanquantile(boots, [(1 - ci) / 2, (1 + ci) / 2], axis=0)
    return {"mean": mean, "median": median, "quantiles": qs, "n_epochs": n, "ci_low": lo,
            "ci_high": hi}


def null_references(
    references: np.ndarray,
    *,
    valid: tuple[float, float],
    exclusion: float,
    size: tuple[int, int],
    rng: np.random.Generator,
    what: str,
) -> np.ndarray:
    lo, hi = valid
    a, b = np.array([lo]), np.array([hi])
    if exclusion > 0:
        a, b = complement_intervals(lo, hi, *merged_intervals(references, exclusion, lo, hi))
    if a.size == 0 or np.sum(b - a) <= 0:
        raise AeprocError(
            f"no room for the null stack of {what}: the valid span [{lo:g}, {hi:g}] minus "
            f"null_exclusion={exclusion:g} around {references.size} jumps is empty; "
            "lower null_exclusion or set n_null=0"
        )
    return uniform_on_intervals(a, b, size, rng)



def check_references(references: Any) -> np.ndarray:
    ref = finite_array("jump positions", references, ndim=1)
    if ref.size == 0:
        raise AeprocError("no jump times to stack on (jumps is empty)")
    return ref



def axis_scale(align: str, rate: float | None) -> tuple[float, str]:
    choice("align", align, ("time", "displacement"))
    if align == "time":
        return 1.0, "s"
    if rate is None:
        raise AeprocError(
            "align='displacement' needs displacement_rate_m_per_s (the shear rate, m/s)"
        )
    return positive("displacement_rate_m_per_s", rate), "m"


def ns_of(obj: Any, what: str) -> np.ndarray | None:
    """int64 ns since the epoch of a jump table / catalog / array, or None if given as floats."""
    import pandas as pd

    if isinstance(obj, pd.DataFrame):
        if "onset_ns" not in obj.columns:
            raise AeprocError(f"{what} has no 'onset_ns' column; columns are {list(obj.columns)}")
        return obj["onset_ns"].to_numpy(dtype=np.int64)
    arr = np.asarray(obj)
    if arr.dtype.kind in "iu":
        return arr.astype(np.int64)
    if arr.dtype.kind == "M":
        return arr.astype("datetime64[ns]").astype(np.int64)
    return None


def span_ns(span: Any) -> tuple[int, int] | None:
    from obspy import Trace

    if isinstance(span, Trace):
        return int(span.stats.starttime.ns), int(span.stats.endtime.ns)
    if span is not None and all(isinstance(v, (int, np.integer)) for v in span):
        return int(span[0]), int(span[1])
    return None


