"""Figures in the spirit of the paper's Figs. 7–11.

Every function takes the pieces it draws (a stress Trace, catalogs, stacks, ...)
plus ``ax=``/``axes=`` to draw into existing axes, and returns the
:class:`matplotlib.figure.Figure`. Figures are made with
:class:`matplotlib.figure.Figure` directly (no pyplot state, no ``plt.show()``);
saving uses the Agg canvas. A panel whose data are missing says why in the
panel instead of staying blank.

Axes: displacement in mm when the shear rate is known (time in s otherwise),
stress in kPa, AE amplitude in V, the paper's AE "energy" as signal strength
∫|v| dt in V·s, frequency in kHz.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core.errors import AeprocError

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from obspy import Trace

    from aeproc.analysis.stacking import Significance, Stack

#: Panel and legend names of the channel roles. They claim no frequency band: a sensor's band
#: depends on the hardware, and Fig. 8 states the band its data show.
ROLE_LABEL = {"lf": "LF AE", "hf": "HF AE", "force": "force"}
ROLE_COLOR = {"lf": "#1f77b4", "hf": "#d62728", "stress": "#333333"}
_MAX_LINE_POINTS = 6000  # a stress trace is drawn as a min/max envelope above this
#: How Fig. 7 marks the stress jumps: its title and the report's caption both use these words.
JUMP_MARKER = "orange ticks at the top"
JUMP_COLOR = "#ff7f0e"
#: Goodness-of-fit rule of Fig. 10 (Clauset, Shalizi & Newman 2009, Sect. 4.1): a power law
#: whose bootstrap p-value is ≤ this is rejected, and drawn dotted and labelled so.
GOF_P_REJECT = 0.1
#: Figure formats of the report and the paper, and the accepted resolutions (dots per inch).
FIGURE_FORMATS = ("png", "pdf", "svg")
DPI_RANGE = (30, 1200)


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def _axes(axes: Any, nrows: int, ncols: int, *, figsize: tuple[float, float], **kw: Any):
    """Return (figure, 2-D array of axes): the given ones, or a new constrained-layout grid."""
    if axes is not None:
        arr = np.asarray(axes, dtype=object).reshape(nrows, ncols) if np.ndim(axes) else (
            np.array([[axes]], dtype=object))
        if arr.size != nrows * ncols:
            raise AeprocError(f"axes must hold {nrows}x{ncols} axes, got {arr.size}")
        return arr.flat[0].figure, arr
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    arr = np.asarray(fig.subplots(nrows, ncols, squeeze=False, **kw), dtype=object)
    return fig, arr


def figure_options(fig_format: str = "png", dpi: int = 110) -> tuple[str, int]:
    """Check a figure format and resolution; return them (the format in lower case).

    ``fig_format`` is one of :data:`FIGURE_FORMATS`; ``dpi`` an integer in :data:`DPI_RANGE`.
    Raises :class:`~aeproc.core.errors.AeprocError` with one line naming the option otherwise.
    """
    fmt = fig_format.lower() if isinstance(fig_format, str) else fig_format
    if fmt not in FIGURE_FORMATS:
        raise AeprocError(f"fig_format (--format) must be one of {', '.join(FIGURE_FORMATS)}, "
                          f"got {fig_format!r}")
    lo, hi = DPI_RANGE
    if isinstance(dpi, bool) or not isinstance(dpi, (int, np.integer)) or not lo <= dpi <= hi:
        raise AeprocError(f"dpi (--dpi) must be an integer from {lo} to {hi}, got {dpi!r}")
    return fmt, int(dpi)


def figure_bytes(fig: Figure, *, fig_format: str = "png", dpi: int = 110) -> bytes:
    """``fig`` rendered as PNG, PDF or SVG (:func:`figure_options` checks the options).

    PNG is ``figsize × dpi`` pixels; PDF and SVG are vector (``dpi`` only for rasterised
    artists). PDF and SVG carry no creation date, so the same figure gives the same bytes;
    SVG text is drawn as paths, so the file needs no font.
    """
    import io

    from matplotlib import rc_context
    from matplotlib.backend_bases import FigureCanvasBase
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fmt, dpi = figure_options(fig_format, dpi)
    if type(fig.canvas) is FigureCanvasBase:  # a bare Figure(): draw with Agg
        FigureCanvasAgg(fig)
    buf = io.BytesIO()
    metadata = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(fmt)
    with rc_context({"svg.fonttype": "path"}):
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=metadata)
    return buf.getvalue()


def save_figure(fig: Figure, path: str | os.PathLike[str], *, fig_format: str = "png",
                dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` in ``fig_format`` at ``dpi``, atomically; return the path."""
    from aeproc.core._util import atomic_path

    data = figure_bytes(fig, fig_format=fig_format, dpi=dpi)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)
    return Path(path)


def explain(ax: Axes, message: str, *, keep_x: bool = False) -> None:
    """Write why a panel is empty into the middle of it, wrapped to the panel's width.

    ``keep_x`` keeps the x ticks (panels sharing a meaningful x axis with others).
    """
    import textwrap

    width_in = ax.get_position().width * ax.figure.get_figwidth()
    chars = max(20, int(width_in * 72 / (9 * 0.6) * 0.85))  # 9 pt text, ~0.6 em per glyph
    ax.text(0.5, 0.5, textwrap.fill(message, chars), ha="center", va="center", fontsize=9,
            color="0.35", transform=ax.transAxes)
    if not keep_x:
        ax.set_xticks([])
    ax.set_yticks([])


def _x_of_ns(ns: np.ndarray, origin_ns: int, rate: float | None) -> np.ndarray:
    t = (np.asarray(ns, dtype=np.int64) - origin_ns) / 1e9
    return t * rate * 1e3 if rate else t


def _x_label(rate: float | None) -> str:
    return "shear displacement (mm)" if rate else "time since record start (s)"


def _envelope(x_at: Callable[[np.ndarray], np.ndarray], y: np.ndarray,
              n: int = _MAX_LINE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Min/max per block so a long trace draws fast and keeps its extremes.

    ``x_at`` gives the x of sample indices of ``y`` (only the drawn ones are computed, so a
    long trace's x axis is never made whole); ``y`` is read through views of its blocks.
    """
    if y.size <= n:
        return x_at(np.arange(y.size)), np.asarray(y)
    k = int(np.ceil(y.size / (n // 2)))
    m = y.size // k * k
    yb = y[:m].reshape(-1, k)
    xb = x_at(np.arange(0, m, k))
    return np.repeat(xb, 2), np.column_stack([yb.min(axis=1), yb.max(axis=1)]).ravel()


def _trace_x(tr: Trace, origin_ns: int, rate: float | None) -> Callable[[np.ndarray], np.ndarray]:
    """x (mm or s) of sample indices of ``tr``: its start plus ``Trace.times()`` rounded to
    ns, the same values as for the whole ``times()`` array, for any subset of indices."""
    t0, fs = int(tr.stats.starttime.ns), float(tr.stats.sampling_rate)
    return lambda i: _x_of_ns(t0 + np.round(np.asarray(i) / fs * 1e9).astype(np.int64),
                              origin_ns, rate)


def _index_range(x_at: Callable[[np.ndarray], np.ndarray], n: int, lo: float,
                 hi: float) -> tuple[int, int]:
    """``(a, b)``: the samples ``a:b`` of a trace of ``n`` samples whose x lies in
    ``[lo, hi]`` (x non-decreasing in the index), by bisection on ``x_at``."""
    def first(pred: Callable[[float], bool]) -> int:  # first index where pred holds
        a, b = 0, n
        while a < b:
            mid = (a + b) // 2
            if pred(float(x_at(np.array([mid]))[0])):
                b = mid
            else:
                a = mid + 1
        return a

    return first(lambda v: v >= lo), first(lambda v: v > hi)


#: Fig. 7 draws at most this many stems in a panel. A panel with more hits is cut into this
#: many equal x bins and only the largest hit of each bin is drawn, at its own position and
#: value: the stems rise from zero, so the largest one covers the others of its bin, and at
#: 110 dpi a bin is about a fifth of a pixel of the full-record panels. The picture is the
#: one every stem would draw, in memory and time that do not grow with the catalog.
MAX_STEMS = 4096


def stem_subset(x: np.ndarray, y: np.ndarray, lo: float, hi: float,
                n: int = MAX_STEMS) -> np.ndarray:
    """Indices of the hits Fig. 7 draws in a panel spanning ``[lo, hi]``.

    Every hit when there are at most ``n``; otherwise, in each of ``n`` equal bins of
    ``[lo, hi]`` (hits outside go to the end bins), the first hit with the bin's largest
    ``y`` (see :data:`MAX_STEMS`). Deterministic: no randomness.

    Examples
    --------
    >>> stem_subset(np.array([0.1, 0.2, 0.6, 0.7]), np.array([1., 3., 2., 2.]), 0, 1,
    ...             n=2).tolist()
    [1, 2]
    """
    if x.size <= n:
        return np.arange(x.size)
    width = (hi - lo) / n
    k = np.floor((x - lo) / width) if width > 0 else np.zeros(x.size)
    k = np.clip(k, 0, n - 1).astype(np.intp)
    best = np.full(n, -np.inf)
    np.maximum.at(best, k, y)
    top = np.flatnonzero(y == best[k])  # the hits that are their bin's largest
    _, first = np.unique(k[top], return_index=True)
    return top[first]


def _value_column(cat: pd.DataFrame, prefer: Sequence[str]) -> str | None:
    return next((c for c in prefer if c in cat.columns), None)


def _unit_text(column: str) -> str:
    label = _VALUE_LABEL.get(column, "")
    return label[label.find("(") + 1 : -1] if "(" in label else ""


_VALUE_LABEL = {"amplitude_V": "amplitude (V)", "signal_strength_Vs": "signal strength (V s)",
                "energy_V2s": "energy (V² s)"}


# --------------------------------------------------------------------------------------
# Fig. 7: stress with LF and HF events, with a zoom on one jump cycle
# --------------------------------------------------------------------------------------


def auto_zoom(jumps: pd.DataFrame | None, span: tuple[float, float], x_of_jumps: np.ndarray,
              ) -> tuple[float, float]:
    """A window around one full jump cycle: the largest drop that has a predecessor."""
    if jumps is None or len(jumps) < 2:
        lo, hi = span
        mid, half = 0.5 * (lo + hi), 0.05 * (hi - lo)
        return mid - half, mid + half
    drops = jumps["drop_Pa"].to_numpy(float) if "drop_Pa" in jumps else np.ones(len(jumps))
    i = 1 + int(np.argmax(drops[1:]))
    cycle = x_of_jumps[i] - x_of_jumps[i - 1]
    return x_of_jumps[i - 1] - 0.1 * cycle, x_of_jumps[i] + 0.35 * cycle


def fig_stress_events(
    stress: Trace | None,
    catalogs: Mapping[str, pd.DataFrame],
    *,
    jumps: pd.DataFrame | None = None,
    displacement_rate_m_per_s: float | None = None,
    origin_ns: int | None = None,
    zoom: tuple[float, float] | None = None,
    value: Sequence[str] = ("amplitude_V", "signal_strength_Vs"),
    axes: Any = None,
    reasons: Mapping[str, str] | None = None,
) -> Figure:
    """Fig. 7: shear stress, LF and HF events versus displacement, and a zoom on one cycle.

    Parameters
    ----------
    stress : obspy.Trace or None
        Shear stress in Pa (drawn in kPa).
    catalogs : mapping role -> DataFrame
        ``"lf"`` and ``"hf"`` catalogs with ``onset_ns`` and a value column.
    jumps : DataFrame, optional
        Jump table (``onset_ns``, ``drop_Pa``): jumps are marked, and the zoom
        defaults to the cycle ending in the largest drop.
    displacement_rate_m_per_s : float, optional
        Shear rate; the x axis is displacement (mm) when given, time (s) otherwise.
    origin_ns : int, optional
        Origin of the x axis; default the stress trace start (or the first event).
    zoom : (lo, hi), optional
        Right-column window in x-axis units (mm or s).
    value : sequence of str
        Catalog columns to draw as stems, first present wins.
    axes : 3x2 array of Axes, optional
    reasons : mapping, optional
        Why a panel is empty (``"stress"``, ``"lf"``, ``"hf"`` keys).

    Returns
    -------
    Figure
    """
    reasons = dict(reasons or {})
    fig, ax = _axes(axes, 3, 2, figsize=(11, 7), sharex="col",
                    gridspec_kw={"width_ratios": [2.2, 1]})
    rate = displacement_rate_m_per_s
    if origin_ns is None:
        if stress is not None:
            origin_ns = int(stress.stats.starttime.ns)
        else:
            starts = [int(c["onset_ns"].min()) for c in catalogs.values() if len(c)]
            origin_ns = min(starts) if starts else 0
    xj = None if jumps is None or not len(jumps) else _x_of_ns(jumps["onset_ns"], origin_ns, rate)
    spans = []
    if stress is not None:
        x_at = _trace_x(stress, origin_ns, rate)
        npts = int(stress.stats.npts)
        spans.append(tuple(x_at(np.array([0, npts - 1]))))
    for c in catalogs.values():
        if len(c):
            xc = _x_of_ns(c["onset_ns"], origin_ns, rate)
            spans.append((xc.min(), xc.max()))
    span = (min(s[0] for s in spans), max(s[1] for s in spans)) if spans else (0.0, 1.0)
    if zoom is None:
        zoom = auto_zoom(jumps, span, xj) if xj is not None else auto_zoom(None, span, None)
    for col in range(2):
        a = ax[0, col]
        if stress is None:
            explain(a, "stress not available: " + reasons.get("stress", "no force channel"),
                    keep_x=True)
        else:
            i0, i1 = (0, npts) if col == 0 else _index_range(x_at, npts, *zoom)
            xx, yy = _envelope(lambda i, i0=i0: x_at(i0 + i), stress.data[i0:i1])
            a.plot(xx, yy / 1e3, color=ROLE_COLOR["stress"], lw=0.7)
            a.set_ylabel("shear stress (kPa)")
            if xj is not None:  # a rug of jump onsets along the top edge
                a.vlines(xj, 0.93, 1.0, transform=a.get_xaxis_transform(), color=JUMP_COLOR,
                         lw=1.2, label="stress jumps")
        for row, role, tag in ((1, "lf", "b"), (2, "hf", "c")):
            a = ax[row, col]
            cat = catalogs.get(role)
            if cat is None or not len(cat):
                why = reasons.get(role, "no events detected" if cat is not None else
                                  "no channel with this role")
                explain(a, f"{ROLE_LABEL[role]}: {why}", keep_x=True)
                if col == 0:
                    a.set_title(f"({tag}) {ROLE_LABEL[role]}: no hits", fontsize=9, loc="left")
                continue
            vc = _value_column(cat, value)
            xc = _x_of_ns(cat["onset_ns"], origin_ns, rate)
            yc = cat[vc].to_numpy(float) if vc else np.ones(len(cat))
            sel = np.ones(xc.size, bool) if col == 0 else (xc >= zoom[0]) & (xc <= zoom[1])
            at = np.flatnonzero(sel)
            at = at[stem_subset(xc[at], yc[at], *(span if col == 0 else zoom))]
            a.vlines(xc[at], 0, yc[at], color=ROLE_COLOR[role], lw=0.6)
            top = float(yc[sel].max()) if sel.any() else float(yc.max())  # zoom: its own scale
            a.set_ylim(0, max(top * 1.08, 1e-30))
            a.set_ylabel(f"{role.upper()} {_VALUE_LABEL.get(vc, 'events')}")
            if col == 0:
                a.set_title(f"({tag}) {ROLE_LABEL[role]}: {len(cat)} hits", fontsize=9,
                            loc="left")
            elif not sel.any():
                a.text(0.5, 0.5, "no hit in this cycle", ha="center", transform=a.transAxes,
                       fontsize=8, color="0.35")
    for row in range(3):
        ax[row, 0].axvspan(*zoom, color="0.85", zorder=0, lw=0)
        ax[row, 1].set_xlim(*zoom)
        if ax[row, 0].get_xticks().size:
            ax[row, 0].set_xlim(*span)
    ax[2, 0].set_xlabel(_x_label(rate))
    ax[2, 1].set_xlabel(_x_label(rate))
    cycle = xj is not None and len(xj) >= 2
    what = "the jump cycle" if cycle else "the window"
    ticks = f"{JUMP_MARKER}: {len(xj)} stress jumps; " if xj is not None else ""
    ax[0, 0].set_title(f"(a) shear stress; {ticks}grey: {what} zoomed on the right",
                       fontsize=9, loc="left")
    ax[0, 1].set_title("one jump cycle" if cycle else "zoom", fontsize=9, loc="left")
    return fig


# --------------------------------------------------------------------------------------
# Fig. 8: average spectra with peaks
# --------------------------------------------------------------------------------------


def fig_spectra(
    spectra: Mapping[str, Any],
    *,
    peaks: Mapping[str, pd.DataFrame] | None = None,
    units: Mapping[str, str] | None = None,
    axes: Any = None,
    reasons: Mapping[str, str] | None = None,
    roles: Sequence[str] = ("lf", "hf"),
) -> Figure:
    """Fig. 8: average amplitude spectrum per channel role, with its spread and peaks.

    Parameters
    ----------
    spectra : mapping role -> AverageSpectrum
        Objects with ``freqs_Hz``, ``mean``, ``quantile_levels``, ``quantiles``,
        ``n_events`` (:class:`aeproc.analysis.spectra.AverageSpectrum`).
    peaks : mapping role -> DataFrame, optional
        :func:`aeproc.analysis.spectra.spectral_peaks` tables (``frequency_Hz``, ``amplitude``).
    units : mapping role -> str, optional
        Amplitude unit per role (default ``"V"``).
    axes : sequence of Axes, optional
        One per role.
    reasons : mapping, optional
        Why a role has no spectrum.
    roles : sequence of str

    Returns
    -------
    Figure
    """
    peaks, units, reasons = dict(peaks or {}), dict(units or {}), dict(reasons or {})
    fig, ax = _axes(axes, 1, len(roles), figsize=(5 * len(roles), 4.2))
    for a, role, tag in zip(ax.flat, roles, "abcd", strict=False):
        sp = spectra.get(role)
        a.set_title(f"({tag}) {ROLE_LABEL.get(role, role)}", fontsize=9, loc="left")
        if sp is None:
            explain(a, "no spectrum: " + reasons.get(role, "no events"))
            continue
        f = np.asarray(sp.freqs_Hz) / 1e3
        keep = f > 0
        a.set_title(spectrum_title(tag, role, f[keep], np.asarray(sp.mean)[keep]), fontsize=9,
                    loc="left")
        levels = list(sp.quantile_levels)
        if 0.25 in levels and 0.75 in levels:
            lo, hi = sp.quantiles[levels.index(0.25)], sp.quantiles[levels.index(0.75)]
            a.fill_between(f[keep], lo[keep], hi[keep], color=ROLE_COLOR.get(role, "C0"),
                           alpha=0.2, lw=0, label="25–75 % of events")
        a.plot(f[keep], sp.mean[keep], color=ROLE_COLOR.get(role, "C0"), lw=1,
               label=f"mean of {sp.n_events} events")
        pk = peaks.get(role)
        if pk is not None and len(pk):
            a.plot(pk["frequency_Hz"] / 1e3, pk["amplitude"], "o", mfc="none", color="k",
                   ms=6, label="peaks")
            last, lift = -np.inf, 0
            for fr, am in sorted(zip(pk["frequency_Hz"] / 1e3, pk["amplitude"], strict=True)):
                # neighbours closer than 8 % of the axis get staggered labels, not overlapping
                lift = lift + 11 if fr - last < 0.08 * f.max() else 0
                last = fr
                a.annotate(f"{fr:.3g} kHz", (fr, am), xytext=(0, 6 + lift),
                           textcoords="offset points", ha="center", fontsize=8)
        a.set_yscale("log")
        y0, y1 = a.get_ylim()
        a.set_ylim(y0, y1 * (y1 / y0) ** 0.12)  # room for the peak labels at the top
        a.set_xlim(0, f.max())
        a.set_xlabel("frequency (kHz)")
        a.set_ylabel(f"amplitude ({units.get(role, 'V')})")
        # below the panel: inside it the legend collides with peak labels
        a.legend(fontsize=8, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.16),
                 ncol=3)
    return fig


def spectrum_title(tag: str, role: str, freqs_kHz: np.ndarray, mean: np.ndarray) -> str:
    """Fig. 8 panel title from the data: the band drawn and the frequency of the strongest bin.

    The band is the one the panel shows (the spectrum's frequencies), never a nominal sensor
    band that the data could contradict.
    """
    name = ROLE_LABEL.get(role, role)
    ok = np.isfinite(mean)
    if not freqs_kHz.size or not ok.any():
        return f"({tag}) {name}"
    top = float(freqs_kHz[ok][np.argmax(mean[ok])])
    return (f"({tag}) {name}: spectrum 0–{freqs_kHz.max():.3g} kHz, "
            f"strongest at {top:.3g} kHz")


# --------------------------------------------------------------------------------------
# Fig. 9: stacks
# --------------------------------------------------------------------------------------


def _axis_scale(s: Stack) -> tuple[float, str]:
    if s.axis_unit == "m":
        return 1e3, "displacement relative to jump (mm)"
    return 1.0, "time relative to jump (s)"


def draw_stack(ax: Axes, s: Stack, *, color: str = "C0", label: str | None = None,
               significance: Significance | None = None) -> None:
    """Draw one stack (mean, bootstrap band, quantile or null band) into ``ax``."""
    k, _ = _axis_scale(s)
    n = int(s.n_epochs.max()) if s.n_epochs.size else 0
    band = s.null_band()
    if s.unit == "Pa":
        value_scale, unit = 1e-3, "kPa"
    else:
        value_scale, unit = si_prefix(np.nanmax(np.abs(np.r_[s.mean, s.ci_high, 0.0])), s.unit)
    if s.kind == "events":
        e = s.edges * k
        v = value_scale
        if band is not None:
            ax.stairs(band[1] * v, e, baseline=band[0] * v, fill=True, color="0.82",
                      label=f"null {100 * s.ci:.0f} % (random epochs)")
            ax.stairs(s.null_mean * v, e, baseline=None, color="0.4", ls="--", lw=0.8,
                      label="null mean")
        if np.isfinite(s.ci_low).any():
            ax.stairs(s.ci_high * v, e, baseline=s.ci_low * v, fill=True, color=color,
                      alpha=0.3, label=f"bootstrap {100 * s.ci:.0f} % of the mean")
        ax.stairs(s.mean * v, e, baseline=None, color=color, lw=1.4,
                  label=label or f"mean of {n} jumps")
        ax.set_ylim(bottom=0)
    else:
        x = s.axis * k
        if band is not None and s.unit != "Pa":  # a stress level has no meaningful null
            ax.fill_between(x, band[0] * value_scale, band[1] * value_scale, color="0.82",
                            lw=0, label=f"null {100 * s.ci:.0f} % (random epochs)")
        lv = list(s.quantile_levels)
        if 0.25 in lv and 0.75 in lv:
            ax.fill_between(x, s.quantiles[lv.index(0.25)] * value_scale,
                            s.quantiles[lv.index(0.75)] * value_scale, color=color, alpha=0.12,
                            lw=0, label="25–75 % of jumps")
        if np.isfinite(s.ci_low).any():
            ax.fill_between(x, s.ci_low * value_scale, s.ci_high * value_scale, color=color,
                            alpha=0.35, lw=0, label=f"bootstrap {100 * s.ci:.0f} %")
        ax.plot(x, s.mean * value_scale, color=color, lw=1.3, label=label or f"mean of {n} jumps")
    ax.axvline(0, color="k", lw=0.6, ls=":")
    ax.set_ylabel(unit)
    if significance is not None:
        lo, hi = (w * k for w in significance.window)
        xu = "mm" if s.axis_unit == "m" else "s"
        ax.axvspan(lo, hi, color="#ffdd57", alpha=0.3, lw=0, zorder=0)
        ax.text(0.01, 0.97, f"pre-jump window [{lo:.3g}, {hi:.3g}) {xu}: "
                f"{significance.ratio:.2f}× the null, p = {significance.p_value:.2g}",
                transform=ax.transAxes, va="top", fontsize=8)
        y0, y1 = ax.get_ylim()  # head-room so the test result sits above the data
        ax.set_ylim(y0, y1 + 0.18 * (y1 - y0))
    # the legend goes beside the panel: on it, it would hide bands
    ax.legend(fontsize=7, frameon=False, loc="upper left", bbox_to_anchor=(1.01, 1.0))


def si_prefix(vmax: float, unit: str) -> tuple[float, str]:
    """Scale factor and prefixed unit so that ``vmax`` reads between 1 and 1000.

    Only units starting with ``V`` get a prefix (``"V s per bin"`` -> ``"µV s per bin"``).

    Examples
    --------
    >>> si_prefix(2.5e-5, "V s per bin")
    (1000000.0, 'µV s per bin')
    """
    if not unit.startswith("V") or not np.isfinite(vmax) or vmax <= 0:
        return 1.0, unit
    for factor, p in ((1.0, ""), (1e3, "m"), (1e6, "µ"), (1e9, "n"), (1e12, "p")):
        if vmax * factor >= 1:
            return factor, p + unit
    return 1e12, "p" + unit


def fig_stacks(
    stacks: Mapping[str, Stack],
    *,
    names: Sequence[str] = ("stress", "lf_counts", "hf_counts"),
    significance: Mapping[str, Significance] | None = None,
    axes: Any = None,
    reasons: Mapping[str, str] | None = None,
) -> Figure:
    """Fig. 9: stacked stress, LF and HF activity around jumps, with bands.

    Parameters
    ----------
    stacks : mapping name -> Stack
    names : sequence of str
        One panel per name, top to bottom.
    significance : mapping name -> Significance, optional
        Drawn as a shaded window with its ratio to the null and p-value.
    axes : sequence of Axes, optional
    reasons : mapping, optional
        Why a stack is missing.

    Returns
    -------
    Figure
    """
    significance, reasons = dict(significance or {}), dict(reasons or {})
    fig, ax = _axes(axes, len(names), 1, figsize=(8.5, 2.4 * len(names) + 0.6), sharex=True)
    titles = {"stress": "mean stress jump", "lf_counts": "LF AE activity",
              "hf_counts": "HF AE activity", "lf_energy": "LF AE energy",
              "hf_energy": "HF AE energy", "hf_rms": "HF RMS envelope"}
    xlabel = None
    for a, name, tag in zip(ax.flat, names, "abcdefgh", strict=False):
        a.set_title(f"({tag}) {titles.get(name, name)}", fontsize=9, loc="left")
        s = stacks.get(name)
        if s is None:
            explain(a, f"{titles.get(name, name)} not computed: "
                    + reasons.get(f"stack:{name}", reasons.get(name, "missing input")))
            continue
        role = name.split("_")[0]
        draw_stack(a, s, color=ROLE_COLOR.get(role, "C0"), significance=significance.get(name))
        if s.kind == "trace" and s.unit == "Pa":
            a.set_ylabel("shear stress (kPa)")
        elif s.kind == "events":
            a.set_ylabel(a.get_ylabel() + f"\n(bin {_bin_label(s)})")
        elif s.kind == "trace":
            a.set_ylabel(f"RMS ({a.get_ylabel()})")
        xlabel = _axis_scale(s)[1]
    ax.flat[-1].set_xlabel(xlabel or "")
    return fig


def _bin_label(s: Stack) -> str:
    w = float(np.diff(s.edges).mean())
    if s.axis_unit == "m":
        return f"{w * 1e6:.3g} µm" if w < 1e-4 else f"{w * 1e3:.3g} mm"
    return f"{w * 1e3:.3g} ms" if w < 0.1 else f"{w:.3g} s"


# --------------------------------------------------------------------------------------
# Fig. 10: energy distributions
# --------------------------------------------------------------------------------------


def ccdf(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`aeproc.analysis.stats.ccdf` of the finite positive values (log axes)."""
    from aeproc.analysis.stats import ccdf as _ccdf

    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x) & (x > 0)]
    return _ccdf(x) if x.size else (x, x)


#: Fig. 10 draws a CCDF of more distinct values than this through that many of its exact
#: points (:func:`ccdf_subset`); Fig. 11 draws a cumulative energy of more hits than this at
#: that many equal x bins (:func:`cumulative_energy`). Either way the curve is within a
#: fraction of a pixel of the one through every hit, and costs the same for any catalog.
MAX_CURVE_POINTS = 4096


def ccdf_subset(p: np.ndarray, n: int = MAX_CURVE_POINTS) -> np.ndarray:
    """Indices of the points of a CCDF ``p`` (decreasing, from :func:`ccdf`) Fig. 10 draws.

    Every point when there are at most ``n``. Otherwise the ``n // 4`` points of the largest
    values (the tail, where each step shows on log axes) and, before them, the first point at
    or below each of ``n - n // 4`` levels geometrically spaced from ``p[0]`` down to the
    tail's first ``p``. Drawn as a "pre" staircase through these exact points, the curve
    differs from the full one by less than the ratio of two levels in ``P``:
    ``(N / (n // 4)) ** (1 / (n - n // 4 - 1))`` for N distinct values, 0.3 % at N = 10⁷ with
    the default ``n``. Deterministic: no randomness.

    Examples
    --------
    >>> p = np.arange(10, 0, -1) / 10  # levels 1, 0.56, 0.32, 0.18, 0.1, then the tail
    >>> ccdf_subset(p, n=6).tolist()
    [0, 5, 7, 9]
    """
    if p.size <= n:
        return np.arange(p.size)
    tail = max(1, n // 4)
    m = p.size - tail
    levels = np.geomspace(p[0], p[m], max(2, n - tail))
    body = np.searchsorted(-p[: m + 1], -levels, side="left")  # first index with p ≤ level
    return np.unique(np.r_[0, body, np.arange(m, p.size)])


def fit_verdict(p_value: float | None) -> str:
    """How Fig. 10 labels a fit: ``"rejected"`` (p ≤ :data:`GOF_P_REJECT`), ``"not rejected"``
    or ``"not tested"`` (no bootstrap p-value)."""
    if p_value is None or not np.isfinite(p_value):
        return "not tested"
    return "rejected" if p_value <= GOF_P_REJECT else "not rejected"


def _draw_fit(a: Axes, f: Mapping[str, float], values: np.ndarray, *, color: str,
              unit: str) -> None:
    """One power-law fit on the CCDF axes, anchored at ``P(X ≥ x_min)`` of all ``values``."""
    xm, alpha = float(f["xmin"]), float(f["alpha"])
    p_xm = np.count_nonzero(values >= xm) / values.size  # = n_tail / n, ties counted
    xx = np.geomspace(xm, values.max(), 50)
    p = f.get("p_value")
    verdict = fit_verdict(p)
    gof = {"not tested": "GoF not tested",
           "rejected": f"rejected (GoF p = {p:.2g} ≤ {GOF_P_REJECT:g})",
           "not rejected": f"GoF p = {p:.2g}"}[verdict]
    a.plot(xx, p_xm * (xx / xm) ** (1 - alpha), color=color,
           ls=":" if verdict == "rejected" else "--", lw=1,
           label=f"power law α = {alpha:.2f}, x ≥ {xm:.2g} {unit}: {gof}")


def fig_energy_distributions(
    catalogs: Mapping[str, pd.DataFrame],
    *,
    column: str = "signal_strength_Vs",
    fits: Mapping[str, Mapping[str, float]] | None = None,
    model: Mapping[str, np.ndarray] | None = None,
    model_scale: str = "median",
    ax: Axes | None = None,
    reasons: Mapping[str, str] | None = None,
) -> Figure:
    """Fig. 10: CCDFs of event energies per role, with power-law fits and a model overlay.

    Parameters
    ----------
    catalogs : mapping role -> DataFrame
    column : str
        Energy column (default the paper's V·s signal strength).
    fits : mapping role -> {"alpha": α, "xmin": x_min, "p_value": p}, optional
        Power-law fits (density ∝ x^-α): drawn from x_min, anchored on the CCDF of all the
        role's values there (``n_tail / n``, ties counted). A fit whose goodness-of-fit
        ``p_value`` is ≤ :data:`GOF_P_REJECT` is drawn dotted and labelled "rejected"; a
        missing or NaN ``p_value`` is labelled "not tested".
    model : mapping label -> ndarray, optional
        Model energies (e.g. attenuated strong-fiber energies) in arbitrary units.
    model_scale : {"median", "none"}
        ``"median"`` rescales each model sample to the median of the first
        catalog, for a shape comparison (the paper's units are arbitrary).
    ax : Axes, optional
    reasons : mapping, optional

    Returns
    -------
    Figure
    """
    fits, reasons = dict(fits or {}), dict(reasons or {})
    fig, axs = _axes(ax, 1, 1, figsize=(6, 4.5))
    a = axs[0, 0]
    ref_median = None
    drawn = 0
    missing = []
    for role, cat in catalogs.items():
        if cat is None or not len(cat) or column not in cat:
            missing.append(f"{role.upper()}: {reasons.get(role, 'no events')}")
            continue
        values = cat[column].to_numpy(float)
        values = values[np.isfinite(values) & (values > 0)]
        x, p = ccdf(values)
        if not x.size:
            continue
        ref_median = ref_median or float(np.median(values))
        keep = ccdf_subset(p)  # every point up to MAX_CURVE_POINTS
        # "pre": the curve is P(X ≥ x) for every x in (x_i-1, x_i], ties included
        a.step(x[keep], p[keep], where="pre", color=ROLE_COLOR.get(role, "C0"), lw=1.2,
               label=f"{ROLE_LABEL.get(role, role)} ({values.size} hits)")
        drawn += 1
        f = fits.get(role)
        if f and np.isfinite(f.get("alpha", np.nan)):
            _draw_fit(a, f, values, color=ROLE_COLOR.get(role, "C0"), unit=_unit_text(column))
    for i, (label, sample) in enumerate((model or {}).items()):
        x, p = ccdf(sample)
        if not x.size:
            continue
        if model_scale == "median" and ref_median:
            x = x * ref_median / np.median(x)
        a.step(x, p, where="post", color=f"C{i + 2}", lw=1, ls="-.",
               label=f"model: {label}" + (" (scaled to the median)" if model_scale == "median"
                                          else ""))
        drawn += 1
    if not drawn:
        explain(a, "no energies to draw: " + "; ".join(missing or ["no catalogs"]))
        return fig
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel(f"x: {_VALUE_LABEL.get(column, column)}")
    a.set_ylabel("fraction of events ≥ x")
    a.legend(fontsize=8, frameon=False, loc="lower left")
    if missing:
        a.set_title("not drawn: " + "; ".join(missing), fontsize=8, loc="left", color="0.35")
    return fig


# --------------------------------------------------------------------------------------
# Fig. 11: energy release by class versus displacement
# --------------------------------------------------------------------------------------


def cumulative_energy(x: np.ndarray, e: np.ndarray, hi: float,
                      n: int = MAX_CURVE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(x, cumulative energy)`` of Fig. 11 (b) for hits at ``x`` with energies ``e``.

    Up to ``n`` hits: ``(0, 0)`` then each hit in x order with the energy up to and
    including it. More: the cumulative energy at the ``n + 1`` edges of ``n`` equal bins from
    ``min(0, x)`` to ``max(hi, x)`` (each bin's sum by :func:`numpy.histogram`, in memory
    that does not grow with the hits); joined by straight lines the curve is exact at the
    edges and within one bin (1/``n`` of the axis) of the per-hit curve between them.
    """
    if x.size <= n:
        o = np.argsort(x)
        return np.r_[0.0, x[o]], np.r_[0.0, np.cumsum(e[o])]
    lo, top = min(0.0, float(x.min())), max(float(hi), float(x.max()))
    edges = np.linspace(lo, top if top > lo else lo + 1.0, n + 1)
    per_bin = np.histogram(x, bins=edges, weights=e)[0]
    return edges, np.r_[0.0, np.cumsum(per_bin)]


def fig_energy_release(
    catalogs: Mapping[str, pd.DataFrame],
    *,
    displacement_rate_m_per_s: float | None = None,
    origin_ns: int,
    end_ns: int | None = None,
    column: str = "signal_strength_Vs",
    n_bins: int = 40,
    model: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    axes: Any = None,
    reasons: Mapping[str, str] | None = None,
) -> Figure:
    """Fig. 11: energy release rate and cumulative energy by class versus displacement.

    Parameters
    ----------
    catalogs : mapping class -> DataFrame
        Usually ``{"lf": ..., "hf": ...}`` (the paper compares LF with strong
        fibers and HF with weak fibers).
    displacement_rate_m_per_s : float, optional
        x axis in mm when given, in s otherwise.
    origin_ns, end_ns : int
        Record start (and end) in ns since the epoch.
    column : str
        Energy column.
    n_bins : int
        Bins of the release-rate histogram over the record.
    model : mapping label -> (x, cumulative_fraction), optional
        Model curves in the same x units (mm or s), drawn on the cumulative panel.
    axes : two Axes, optional
    reasons : mapping, optional

    Returns
    -------
    Figure
    """
    reasons = dict(reasons or {})
    fig, ax = _axes(axes, 2, 1, figsize=(7, 6), sharex=True)
    rate = displacement_rate_m_per_s
    unit = "mm" if rate else "s"
    xs = {r: _x_of_ns(c["onset_ns"], origin_ns, rate) for r, c in catalogs.items()
          if c is not None and len(c) and column in c}
    if not xs:
        why = "; ".join(f"{r.upper()}: {reasons.get(r, 'no events')}" for r in catalogs)
        for a in ax.flat:
            explain(a, "no energies to draw: " + (why or "no catalogs"))
        return fig
    hi = _x_of_ns(np.array([end_ns]), origin_ns, rate)[0] if end_ns else max(
        v.max() for v in xs.values())
    edges = np.linspace(0.0, hi, n_bins + 1)
    rates = {r: np.histogram(x, bins=edges, weights=catalogs[r][column].to_numpy(float))[0]
             / np.diff(edges) for r, x in xs.items()}
    factor, rate_unit = si_prefix(max(float(v.max()) for v in rates.values()), f"V s per {unit}")
    for role, x in xs.items():
        e = catalogs[role][column].to_numpy(float)
        color = ROLE_COLOR.get(role, "C0")
        ax[0, 0].stairs(rates[role] * factor, edges, color=color, lw=1.2,
                        label=ROLE_LABEL.get(role, role))
        cx, cum = cumulative_energy(x, e, hi)
        ax[1, 0].plot(cx, cum / cum[-1], color=color, lw=1.2,
                      label=f"{ROLE_LABEL.get(role, role)}: {cum[-1]:.3g} V s in total")
    for i, (label, (mx, my)) in enumerate((model or {}).items()):
        ax[1, 0].plot(mx, my, color=f"C{i + 2}", ls="--", lw=1, label=f"model: {label}")
    ax[0, 0].set_ylim(bottom=0)
    ax[0, 0].set_ylabel(f"energy release rate\n({rate_unit})")
    ax[1, 0].set_ylabel("cumulative energy\n(fraction of class total)")
    ax[1, 0].set_ylim(0, 1.02)
    ax[1, 0].set_xlim(0, hi)
    ax[1, 0].set_xlabel(_x_label(rate))
    ax[0, 0].set_title("(a) energy release rate by class", fontsize=9, loc="left")
    ax[1, 0].set_title("(b) cumulative energy release", fontsize=9, loc="left")
    for a in ax.flat:
        a.legend(fontsize=8, frameon=False, loc="best")
    missing = [r for r in catalogs if r not in xs]
    if missing:  # said above the panel, where it cannot cover the data
        import textwrap

        note = "not drawn: " + "; ".join(
            f"{r.upper()} ({reasons.get(r, 'no events')})" for r in missing)
        ax[0, 0].set_title("(a) energy release rate by class\n" + textwrap.fill(note, 90),
                           fontsize=9, loc="left")
    return fig
