"""The self-contained HTML report of one experiment.

:func:`report` writes ONE HTML file that opens offline: the figures (the paper's
Figs. 7–11, :mod:`aeproc.reporting.figures`) are embedded as base64 PNG or inline SVG
(with ``fig_format="pdf"`` the PDFs are written beside it and linked), and the tables
(experiment parameters, catalog summaries, jumps, stacks and their significance,
the coincidence statistic, energy fits, provenance with input hashes, settings
and versions) are inline. Nothing links to the network or to another file (but the
linked PDFs of ``fig_format="pdf"``). What
could not be computed is listed near the top with its reason, and a figure that
cannot be drawn is replaced by that reason; the report itself does not fail on
bad data.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from aeproc.core._util import atomic_path, get_logger
from aeproc.core._version import __version__
from aeproc.reporting.figures import GOF_P_REJECT, JUMP_MARKER, MAX_CURVE_POINTS, MAX_STEMS

log = get_logger(__name__)

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;max-width:1100px;
margin:2em auto;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em}h2{font-size:1.25em;border-bottom:1px solid #ccc;
padding-bottom:.2em;margin-top:1.8em}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
th,td{border:1px solid #ddd;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums}
figure{margin:1.2em 0}figure img,figure svg{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.9em;color:#444;margin-top:.3em}
.skipped{background:#fff6e0;border-left:4px solid #e0a000;padding:.5em 1em}
.meta{color:#666;font-size:.9em}code,pre{font-size:.85em;background:#f7f7f7}
pre{padding:.6em;overflow-x:auto}
"""

FIGURES = ("fig7", "fig8", "fig9", "fig9_energy", "fig10", "fig11")


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "—"
        return f"{v:.4g}"
    return str(v)


def _table(header: Iterable[str], rows: Iterable[Iterable[Any]]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = []
    for row in rows:
        cells = []
        for v in row:
            num = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
            cls = ' class="num"' if num else ""
            cells.append(f"<td{cls}>{html.escape(_fmt(v))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _embed(fig: Any, key: str, *, fig_format: str, dpi: int, link: str | None) -> str:
    """The ``<figure>`` body of one drawn figure in ``fig_format`` (see :func:`report`)."""
    from aeproc.reporting.figures import figure_bytes

    if fig_format == "svg":  # inline vector: the <svg> element without the XML prologue
        import re

        svg = figure_bytes(fig, fig_format="svg", dpi=dpi).decode("utf-8")
        svg = svg[svg.index("<svg"):].replace("<svg", f'<svg role="img" aria-label="{key}"', 1)
        # element ids (glyphs, clip paths, groups) are unique per SVG only: prefix them, and
        # every reference to them, with the figure key so the page holds no id twice
        return re.sub(r'(id="|xlink:href="#|url\(#)(?=[^"#)])', rf"\g<1>{key}-", svg)
    data = base64.b64encode(figure_bytes(fig, fig_format="png", dpi=dpi)).decode("ascii")
    img = f'<img alt="{key}" src="data:image/png;base64,{data}">'
    if link:
        img += (f'<p class="meta">PNG preview; vector figure: '
                f'<a href="{html.escape(link)}">{html.escape(link)}</a></p>')
    return img


# --------------------------------------------------------------------------------------
# figures of one Results
# --------------------------------------------------------------------------------------


def _hit_columns(r: Any) -> dict[str, Any]:
    """Role -> the catalog columns the report uses, without loading whole catalogs
    (``Results.catalogs.columns``; a plain mapping of DataFrames as it is)."""
    cats = r.catalogs
    light = getattr(cats, "columns", None)
    return {role: light(role) if callable(light) else cats[role] for role in cats}


def figures(results: Any, *, progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Draw the report's figures for ``results``; keys as :data:`FIGURES`.

    A figure that cannot be drawn maps to a string saying why, so callers can save
    or embed what exists and explain the rest. ``progress`` is called with 1 after each
    figure (drawn or not).
    """
    out: dict[str, Any] = {}
    for key, make in _makers(results).items():
        out[key] = _draw(key, make)
        _tick(progress)
    return out


def _draw(key: str, make: Callable[[], Any]) -> Any:
    """One figure, or the reason it could not be drawn."""
    try:
        return make()
    except Exception as exc:  # a report must say what failed, not crash on it
        log.warning("figure %s could not be drawn", key, exc_info=True)
        return f"could not be drawn: {type(exc).__name__}: {exc}"


def _makers(results: Any) -> dict[str, Callable[[], Any]]:
    """Key -> a function drawing that figure of ``results`` (:data:`FIGURES` order)."""
    from aeproc.reporting import figures as fg

    r = results
    reasons = _reasons(r)
    rate = r.displacement_rate_m_per_s
    origin = r.origin_ns
    end = max((s[1] for s in r.spans_ns.values()), default=None)
    cats = _hit_columns(r)
    makers = {
        "fig7": lambda: fg.fig_stress_events(r.stress, cats, jumps=r.jumps,
                                            displacement_rate_m_per_s=rate, origin_ns=origin,
                                            reasons=reasons),
        "fig8": lambda: fg.fig_spectra(r.spectra, peaks=r.peaks, units=r.spectrum_units,
                                      reasons=reasons),
        "fig9": lambda: fg.fig_stacks(r.stacks, names=("stress", "lf_counts", "hf_counts"),
                                     significance=r.significance, reasons=reasons),
        "fig9_energy": lambda: fg.fig_stacks(r.stacks, names=("lf_energy", "hf_energy", "hf_rms"),
                                            significance=r.significance, reasons=reasons),
        "fig10": lambda: fg.fig_energy_distributions(
            {k: cats.get(k) for k in ("lf", "hf")},
            fits={k: v for k, v in r.stats.items() if isinstance(v, Mapping)},
            model=r.model.get("energies"), reasons=reasons),
        "fig11": lambda: fg.fig_energy_release(
            {k: cats.get(k) for k in ("lf", "hf")}, displacement_rate_m_per_s=rate,
            origin_ns=origin or 0, end_ns=end, model=r.model.get("energy_release"),
            reasons=reasons),
    }
    return makers


def _tick(progress: Callable[[int], None] | None) -> None:
    if progress is not None:
        progress(1)


def progress_units(fig_format: str) -> int:
    """Units of :func:`report`'s own share of the progress bar: each figure drawn, each
    embedded (its PNG or SVG encoded), each written as PDF (``fig_format="pdf"``), and the
    HTML written."""
    return len(FIGURES) * (3 if fig_format == "pdf" else 2) + 1


def _reasons(r: Any) -> dict[str, str]:
    """Panel keys -> reasons, from ``Results.skipped``."""
    out = {}
    sk = r.skipped
    out["stress"] = sk.get("jumps", "no force channel")
    for role in ("lf", "hf"):
        for key in (f"catalog:{role}", f"detect:{role}", f"stats:{role}"):
            if key in sk:
                out.setdefault(role, sk[key])
    for key, why in sk.items():
        if key.startswith("stack"):
            out[key] = why
        if key.startswith("spectra:"):
            out[key.split(":")[1]] = why
    if "stacks" in sk:
        for name in ("stress", "lf_counts", "hf_counts", "lf_energy", "hf_energy", "hf_rms"):
            out.setdefault(f"stack:{name}", sk["stacks"])
    return out


_CAPTIONS = {
    "fig7": "Fig. 7 — Shear stress (a) with low-frequency (b) and high-frequency (c) AE hits "
            f"versus shear displacement; {JUMP_MARKER} of (a) mark the detected stress jumps. "
            "Right: one jump cycle (grey box on the left). A panel with more than "
            f"{MAX_STEMS} hits draws the largest hit of each of {MAX_STEMS} equal x bins, whose "
            "stem covers the others of its bin.",
    "fig8": "Fig. 8 — Average amplitude spectra of the events of each sensor (Hamming window), "
            "with the 25–75 % spread over events and the most prominent local peaks; each "
            "title gives the band drawn and its strongest frequency.",
    "fig9": "Fig. 9 — Coherent averages around stress jumps: the mean stress jump (a) and the "
            "LF (b) and HF (c) activity (events per bin), with bootstrap bands over jumps and "
            "the null band from randomly placed epochs; shaded: the pre-jump test window.",
    "fig9_energy": "Fig. 9 (energy) — As Fig. 9 for the AE energy (signal strength, V s) per "
                   "bin and the stacked HF RMS envelope (a continuous feature).",
    "fig10": "Fig. 10 — Complementary cumulative distributions of event energies (signal "
             "strength, V s; n = number of hits) with maximum-likelihood power-law fits "
             "anchored on the distribution at x_min and, when given, a model. A fit whose "
             f"goodness-of-fit p-value is ≤ {GOF_P_REJECT:g} (Clauset et al. 2009) is "
             "rejected: drawn dotted and labelled so. A curve of more than "
             f"{MAX_CURVE_POINTS} distinct values is drawn through {MAX_CURVE_POINTS} of its "
             "exact points (all of the largest values' tail, log-spaced levels below: within "
             "0.3 % in P up to 10⁷ hits).",
    "fig11": "Fig. 11 — Energy release by class (LF, HF) versus displacement: release rate (a) "
             "and cumulative fraction of each class's total (b), through every hit, or at "
             f"{MAX_CURVE_POINTS} equal bins of the axis for a class of more hits.",
}


# --------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------


def _experiment_table(r: Any) -> str:
    units = {"normal_stress_Pa": "Pa", "displacement_rate_m_per_s": "m/s", "shear_area_m2": "m²"}
    rows = [(k, v, units.get(k, "")) for k, v in r.experiment.items()]
    for role, (a, b) in sorted(r.spans_ns.items()):
        rows.append((f"record span ({role})", (b - a) / 1e9, "s"))
    return _table(("parameter", "value", "unit"), rows)


def _catalog_table(r: Any) -> str:
    rows = []
    cats = _hit_columns(r)
    for role in ("lf", "hf"):
        cat = cats.get(role)
        if cat is None:
            rows.append((role.upper(), 0, None, None, None, None, None))
            continue
        n = len(cat)
        span = r.spans_ns.get(role)
        dur = (span[1] - span[0]) / 1e9 if span else None
        amp = cat["amplitude_V"] if "amplitude_V" in cat and n else None
        ss = cat["signal_strength_Vs"] if "signal_strength_Vs" in cat and n else None
        rows.append((role.upper(), n, n / dur if dur else None,
                     float(amp.median()) if amp is not None else None,
                     float(amp.max()) if amp is not None else None,
                     float(ss.median()) if ss is not None else None,
                     float(ss.sum()) if ss is not None else None))
    return _table(("role", "hits", "rate (1/s)", "median amplitude (V)", "max amplitude (V)",
                   "median signal strength (V s)", "total signal strength (V s)"), rows)


def _jumps_table(r: Any) -> str:
    j = r.jumps
    if j is None or not len(j):
        return "<p>No stress jumps.</p>"
    t = np.sort(j["onset_ns"].to_numpy(np.int64)) / 1e9
    rows = [("jumps", len(j), ""),
            ("median drop", float(j["drop_Pa"].median()), "Pa"),
            ("largest drop", float(j["drop_Pa"].max()), "Pa"),
            ("median interval", float(np.median(np.diff(t))) if t.size > 1 else None, "s")]
    if "duration_s" in j:
        rows.append(("median duration", float(j["duration_s"].median()), "s"))
    if "phase" in j:
        for phase, n in j["phase"].value_counts().items():
            rows.append((f"phase: {phase}", int(n), "jumps"))
    return _table(("quantity", "value", "unit"), rows)


def _stacks_table(r: Any) -> str:
    if not r.stacks:
        return "<p>No stacks.</p>"
    rows = []
    for name, s in r.stacks.items():
        st = s.settings
        rows.append((name, s.unit, s.axis_unit, st.get("before"), st.get("after"),
                     int(s.references.size), int(s.axis.size), st.get("n_boot"), st.get("n_null"),
                     st.get("null_exclusion")))
    out = _table(("stack", "unit", "axis", "before", "after", "jumps", "points", "n_boot",
                  "n_null", "null exclusion"), rows)
    if r.significance:
        srows = [(name, f"[{g.window[0]:.4g}, {g.window[1]:.4g})", g.observed, g.null_mean,
                  g.ratio, g.p_value, g.n_null) for name, g in r.significance.items()]
        out += ("<p>Pre-jump activity against the null stack (one-sided permutation test, "
                "statistic: mean of the stack over the window):</p>")
        out += _table(("stack", "window", "observed", "null mean", "ratio", "p-value",
                       "null realisations"), srows)
    return out


def _coincidence_table(r: Any) -> str:
    c = r.coincidence
    if c is None:
        return "<p>Not computed.</p>"
    tol = f"{c.tolerance * 1e3:g} mm" if c.unit == "m" else f"{c.tolerance:g} s"
    rows = [("tolerance", tol), ("LF events", c.n_events), ("jumps", c.n_jumps),
            ("LF events within tolerance of a jump", c.n_coincident),
            ("fraction of LF events", c.fraction), ("fraction of jumps with an LF event",
                                                    c.jump_fraction),
            ("null fraction (uniform events, analytic)", c.null_fraction),
            ("binomial p-value", c.p_value), ("null fraction (simulated mean)", c.null_sim_mean),
            ("simulated p-value", c.p_value_sim), ("simulations", c.n_sim)]
    return _table(("quantity", "value"), rows)


def _stats_table(r: Any) -> str:
    rows = []
    for role, s in r.stats.items():
        if isinstance(s, Mapping):
            rows.append((role.upper(), s.get("n"), s.get("alpha"), s.get("alpha_se"),
                         s.get("xmin"), s.get("p_value")))
    if not rows:
        return "<p>Not computed.</p>"
    return _table(("role", "events", "power-law α", "± (se)", "x_min (V s)", "GoF p-value"), rows)


def _provenance(r: Any) -> str:
    p = r.provenance or {}
    rows = [(i.get("path"), i.get("sha256"), i.get("bytes")) for i in p.get("inputs", [])]
    out = _table(("input", "sha256", "bytes"), rows) if rows else "<p>No input files (the " \
        "recording was passed in memory).</p>"
    out += _run_table(r)
    out += _thresholds_table(r)
    out += _settings_block(r)
    vers = [("aeproc", p.get("aeproc_version", __version__)), ("python", p.get("python"))]
    vers += list((p.get("dependencies") or {}).items())
    out += _table(("software", "version"), vers)
    derived = {k: v for k, v in r.settings.items() if k != "processing" and "." not in k}
    settings = json.dumps(derived, indent=1, default=str, sort_keys=True)
    out += ("<details><summary>Everything recorded, as JSON (flat options and values "
            f"derived during the run)</summary><pre>{html.escape(settings)}</pre></details>")
    return out


def _run_table(r: Any) -> str:
    """Seed, command line and time: with the settings block, what repeats the run."""
    p = r.provenance or {}
    seed = r.settings.get("seed")
    rows = [("seed", "—" if seed is None else str(seed)),
            ("random generator", p.get("rng", "")),
            ("command line", " ".join(p.get("command_line") or []) or "—"),
            ("steps", ", ".join(r.settings.get("steps", []))),
            ("created (UTC)", p.get("created_utc", ""))]
    window = r.settings.get("stack_window")
    if window:
        rows.append(("stack window used", f"{window.get('before'):.6g} before, "
                     f"{window.get('after'):.6g} after ({window.get('unit')}, align "
                     f"{window.get('align')})"))
    if r.settings.get("rms_window_s_used") is not None:
        rows.append(("HF RMS window used", f"{r.settings['rms_window_s_used']:.6g} s"))
    return _table(("run", "value"), rows)


def _thresholds_table(r: Any) -> str:
    """The threshold in V and the hit definition each trace actually used."""
    proc = r.settings.get("processing", {})
    rows = []
    for role, per_trace in sorted(r.settings.get("thresholds_V", {}).items()):
        det = proc.get("detection", {}).get(role, {})
        hits = det.get("hits", {})
        rule = next((f"{k} = {hits[k]:g}" for k in ("threshold_V", "threshold_dBAE",
                                                      "threshold_sigma") if k in hits), "—")
        for tid, thr in sorted(per_trace.items()):
            rows.append((role.upper(), tid, det.get("method", "threshold"), rule, thr,
                         hits.get("hdt_s"), hits.get("pdt_s"), hits.get("hlt_s")))
    if not rows:
        return "<p>No detection was run.</p>"
    return _table(("role", "trace", "method", "threshold setting", "threshold used (V)",
                   "HDT (s)", "PDT (s)", "HLT (s)"), rows)


def _settings_block(r: Any) -> str:
    """Every effective setting as a settings file: shown, and offered as a download."""
    if not hasattr(r, "settings_toml"):
        return ""
    text = r.settings_toml()
    data = base64.b64encode(text.encode("utf-8")).decode("ascii")
    name = f"{r.name}.settings.toml"
    return (f'<p id="settings">Settings of this run (every value used, per channel role). '
            f'Save it (<a download="{html.escape(name)}" '
            f'href="data:application/toml;base64,{data}">download {html.escape(name)}</a>) '
            "and give it back with <code>--settings FILE --seed "
            f'{html.escape(str(r.settings.get("seed")))}</code> (or '
            "<code>process(..., settings=FILE, rng=seed)</code>) to reproduce every number "
            f'of this report:</p><pre id="settings-toml">{html.escape(text)}</pre>')


# --------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------


def render(results: Any, *, dpi: int = 110, fig_format: str = "png",
           figs: Mapping[str, Any] | None = None, links: Mapping[str, str] | None = None,
           progress: Callable[[int], None] | None = None) -> str:
    """Return the report of ``results`` as one HTML string (figures embedded).

    ``fig_format`` and ``dpi`` as in :func:`report`; ``figs`` the figures of
    :func:`figures` (drawn here when not given); ``links`` maps a figure key to the file
    beside the HTML that holds it (the PDFs of ``fig_format="pdf"``); ``progress`` is
    called with 1 after each figure embedded (and, when ``figs`` is not given, drawn).
    """
    from aeproc.reporting.figures import figure_options

    fig_format, dpi = figure_options(fig_format, dpi)
    r = results
    links = dict(links or {})
    if figs is None:  # each figure drawn, embedded and closed before the next: one in memory
        import matplotlib.pyplot as plt

        figs = {}
        bodies: dict[str, str] = {}
        for key, make in _makers(r).items():
            fig = _draw(key, make)
            _tick(progress)
            if isinstance(fig, str):
                figs[key] = fig
                continue
            bodies[key] = _embed(fig, key, fig_format=fig_format, dpi=dpi, link=links.get(key))
            plt.close(fig)
            figs[key] = bodies[key]
    else:
        bodies = {}
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>aeproc report — {html.escape(r.name)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(r.name)}</h1>",
        f'<p class="meta">aeproc {html.escape(__version__)} · created '
        f"{html.escape(str((r.provenance or {}).get('created_utc', '')))}</p>",
    ]
    skipped = dict(r.skipped)
    for key, fig in figs.items():
        if key not in bodies and isinstance(fig, str):
            skipped[f"figure {key}"] = fig
    if skipped:
        parts.append('<section class="skipped" id="not-computed"><h2>What could not be '
                     "computed</h2>")
        parts.append(_table(("step", "reason"), sorted(skipped.items())))
        parts.append("</section>")
    parts += ["<h2>Experiment</h2>", _experiment_table(r),
              "<h2>Catalogs</h2>", _catalog_table(r),
              "<h2>Stress jumps</h2>", _jumps_table(r),
              "<h2>Stacks</h2>", _stacks_table(r),
              "<h2>Coincidence of LF events with stress jumps (Sect. 4.2.3)</h2>",
              _coincidence_table(r),
              "<h2>Energy statistics</h2>", _stats_table(r),
              "<h2>Figures</h2>"]
    for key, fig in figs.items():
        cap = html.escape(_CAPTIONS[key])
        if key not in bodies and isinstance(fig, str):
            parts.append(f'<figure id="{key}"><p>{html.escape(fig)}</p>'
                         f"<figcaption>{cap}</figcaption></figure>")
        else:
            body = bodies.get(key) or _embed(fig, key, fig_format=fig_format, dpi=dpi,
                                             link=links.get(key))
            parts.append(f'<figure id="{key}">{body}<figcaption>{cap}</figcaption></figure>')
        _tick(progress)
    parts += ["<h2>Provenance</h2>", _provenance(r), "</body></html>"]
    return "\n".join(parts)


def report(source: Any, out_html: str | Path, *, model: Mapping[str, Any] | None = None,
           fig_format: str = "png", dpi: int = 110, progress: Any = False,
           **process_kw: Any) -> Path:
    """Write the self-contained HTML report of an experiment, atomically.

    Parameters
    ----------
    source : Results, Experiment, path or Stream
        A :class:`aeproc.pipeline.Results`, or anything :func:`aeproc.pipeline.process`
        accepts (then processed with ``process_kw``).
    out_html : path
        The HTML file to write.
    model : mapping, optional
        Model overlays: ``{"energies": {label: sample}}`` for Fig. 10,
        ``{"energy_release": {label: (x, cumulative_fraction)}}`` for Fig. 11.
    fig_format : {"png", "pdf", "svg"}
        How the figures travel. ``"png"``: embedded as base64 PNG of ``figsize × dpi``
        pixels. ``"svg"``: embedded as inline SVG (vector; the HTML stays one file).
        ``"pdf"``: each figure is also written beside the HTML as ``<stem>.<figure>.pdf``
        (e.g. ``report.fig7.pdf``, atomically) and linked from the report, which embeds a
        PNG preview at ``dpi``; the HTML then needs those files beside it for the links.
    dpi : int
        Resolution, 30–1200: of the PNGs and previews, and of rasterised parts of PDF/SVG.
    progress : bool or tqdm-like
        One progress bar over the processing (when ``source`` is not a Results: its
        sub-steps and realisations, :func:`aeproc.pipeline.progress_units`), each figure
        drawn, embedded and (PDF) written, and the HTML written (:func:`progress_units`):
        it ends when the file is written. A tqdm-like object (``update(n)``, a writable
        ``total``) is advanced instead of a new bar (:func:`aeproc.pipeline.progress_bar`).
    **process_kw
        Passed to :func:`aeproc.pipeline.process` when ``source`` is not a Results.

    Returns
    -------
    Path
        The written HTML file.
    """
    from aeproc.pipeline import Results, check_outputs, process, progress_bar
    from aeproc.reporting.figures import figure_options, save_figure

    fig_format, dpi = figure_options(fig_format, dpi)  # before any processing
    check_outputs(source, out_html, what="report")  # before any work, and never an input
    out = Path(out_html)
    with progress_bar(progress, desc=out.stem, total=progress_units(fig_format)) as bar:
        tick = None if bar is None else bar.update
        results = (source if isinstance(source, Results)
                   else process(source, progress=bar, **process_kw))  # adds its own units
        if model:
            results.model = {**results.model, **model}
        figs = None  # png, svg: drawn, embedded and closed one at a time by render
        links = {}
        if fig_format == "pdf":
            figs = figures(results, progress=tick)
            for key, fig in figs.items():
                if not isinstance(fig, str):
                    links[key] = f"{out.stem}.{key}.pdf"
                    save_figure(fig, out.parent / links[key], fig_format="pdf", dpi=dpi)
                _tick(tick)
        text = render(results, dpi=dpi, fig_format=fig_format, figs=figs, links=links,
                      progress=tick)
        with atomic_path(out) as tmp:
            tmp.write_text(text, encoding="utf-8")
        _tick(tick)
    return out
