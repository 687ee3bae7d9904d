"""What a campaign compares: one summary row per experiment, the catalog, the report.

:func:`summary_row` turns one experiment's :class:`aeproc.pipeline.Results` into numbers
(its fields, and per AE role the hit count, the energy exponent ± its standard error, the
b-value ± its Shi & Bolt error; the number of jumps; the stress-stack amplitude with the
band of its bootstrap confidence intervals; the p-value of the pre-jump HF activity).
:func:`write_partition` writes an experiment's part of the campaign catalog (Parquet,
Hive-partitioned by experiment); :func:`write_summary` the table as CSV and Parquet;
:func:`campaign_report` one small HTML file with those results against a field.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from aeproc.core._util import atomic_path, get_logger

__all__ = ["RESULT_COLUMNS", "campaign_report", "summary_row", "write_partition",
           "write_summary"]

log = get_logger(__name__)

#: Result columns of the summary table (``<role>`` is ``lf`` and ``hf``), with their units.
RESULT_COLUMNS = {
    "n_hits_<role>": "hits in the role's catalog",
    "energy_exponent_<role>": "power-law exponent of signal_strength_Vs (aeproc.pipeline."
                              "energy_statistics)",
    "energy_exponent_se_<role>": "its standard error",
    "b_value_<role>": "Aki–Utsu b-value of amplitude_dBAE / 20 above M_c (maxc), ΔM = 0.05",
    "b_value_se_<role>": "its Shi & Bolt standard error",
    "n_jumps": "stress jumps found",
    "stack_amplitude_stress_Pa": "max − min of the mean stress stack",
    "stack_amplitude_stress_lo_Pa": "lower end of its band (bootstrap CIs at the extremes)",
    "stack_amplitude_stress_hi_Pa": "upper end of its band",
    "hf_precursor_p_value": "permutation p-value of the pre-jump HF counts (null stack)",
}
_ROLES = ("lf", "hf")


def _b_value(cat: Any) -> tuple[float, float]:
    from aeproc.analysis.stats import b_value, magnitudes_from_dBAE

    if cat is None or "amplitude_dBAE" not in cat.columns or len(cat) < 10:
        return math.nan, math.nan
    try:
        fit = b_value(magnitudes_from_dBAE(cat["amplitude_dBAE"].to_numpy(float)),
                      bin_width=0.05, mc="maxc")
    except (ValueError, ZeroDivisionError):  # too few above M_c
        return math.nan, math.nan
    return float(fit.b), float(fit.b_se_shi_bolt)


def _stack_amplitude(s: Any) -> tuple[float, float, float]:
    if s is None or not np.isfinite(s.mean).any():
        return math.nan, math.nan, math.nan
    hi, lo = int(np.nanargmax(s.mean)), int(np.nanargmin(s.mean))
    amp = float(s.mean[hi] - s.mean[lo])
    return amp, float(s.ci_low[hi] - s.ci_high[lo]), float(s.ci_high[hi] - s.ci_low[lo])


def summary_row(results: Any, fields: Mapping[str, Any]) -> dict[str, Any]:
    """One experiment's row: ``name``, its ``fields``, the :data:`RESULT_COLUMNS`."""
    r = results
    row: dict[str, Any] = {"name": r.name, **fields}
    for role in _ROLES:
        cat = r.catalogs.get_columns(role)  # the few columns, not the whole catalog
        st = r.stats.get(role) or {}
        row[f"n_hits_{role}"] = len(cat) if cat is not None else 0
        row[f"energy_exponent_{role}"] = float(st.get("alpha", math.nan))
        row[f"energy_exponent_se_{role}"] = float(st.get("alpha_se", math.nan))
        row[f"b_value_{role}"], row[f"b_value_se_{role}"] = _b_value(cat)
    row["n_jumps"] = len(r.jumps) if r.jumps is not None else 0
    (row["stack_amplitude_stress_Pa"], row["stack_amplitude_stress_lo_Pa"],
     row["stack_amplitude_stress_hi_Pa"]) = _stack_amplitude(r.stacks.get("stress"))
    sig = r.significance.get("hf_counts")
    row["hf_precursor_p_value"] = float(sig.p_value) if sig is not None else math.nan
    return row


def write_partition(catalogs: Mapping[str, Any], path: Path, *, key: str) -> Path | None:
    """The LF and HF catalogs of one experiment as one Parquet file, atomically.

    Rows in role order (``lf``, then ``hf``), the columns of the catalogs (the
    ``experiment`` column comes from the folder name, Hive style); the task key is in the
    schema metadata (``aeproc_task_key``). None (nothing written) without a catalog.
    """
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    frames = []
    for role in _ROLES:
        if role in catalogs:
            df = catalogs[role].copy()
            df.attrs = {}
            frames.append(df)
    if not frames:
        return None
    df = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
    table = pa.Table.from_pandas(df.reset_index(drop=True), preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                           b"aeproc_task_key": key.encode()})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def write_summary(rows: Sequence[Mapping[str, Any]], out_dir: Path) -> tuple[Path, Path]:
    """``OUT/summary.csv`` and ``OUT/summary.parquet`` (one row per experiment), atomically."""
    import pandas as pd

    df = pd.DataFrame(list(rows))
    csv, parquet = out_dir / "summary.csv", out_dir / "summary.parquet"
    with atomic_path(csv) as tmp:
        df.to_csv(tmp, index=False, lineterminator="\n")
    with atomic_path(parquet) as tmp:
        df.to_parquet(tmp, index=False)
    return csv, parquet


_PANELS = (("energy_exponent_{role}", "energy_exponent_se_{role}", "energy exponent"),
           ("b_value_{role}", "b_value_se_{role}", "b-value"),
           ("n_jumps", None, "stress jumps"),
           ("stack_amplitude_stress_Pa", None, "stress-stack amplitude (Pa)"))


def _figure(df: Any, x_field: str) -> Any:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 6.5))
    axes = fig.subplots(2, 2).ravel()
    numeric = df[x_field].map(lambda v: isinstance(v, (int, float)) and not isinstance(v, bool))
    x = df[x_field].astype(float) if numeric.all() else np.arange(len(df))
    for ax, (col, err, label) in zip(axes, _PANELS, strict=True):
        for k, role in enumerate(_ROLES if "{role}" in col else ("",)):
            c = col.format(role=role)
            if c not in df:
                continue
            yerr = df[err.format(role=role)] if err else None
            if c == "stack_amplitude_stress_Pa":  # the bootstrap band, asymmetric
                yerr = np.vstack([df[c] - df["stack_amplitude_stress_lo_Pa"],
                                  df["stack_amplitude_stress_hi_Pa"] - df[c]]).clip(0)
            ax.errorbar(x, df[c], yerr=yerr, fmt="o", color=f"C{k}", capsize=3,
                        label=role.upper() or None)
        ax.set_ylabel(label)
        ax.set_xlabel(x_field)
        if not numeric.all():
            ax.set_xticks(x, df[x_field].astype(str), rotation=30, fontsize=7)
        if "{role}" in col:
            ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def campaign_report(rows: Sequence[Mapping[str, Any]], out_html: Path, *, name: str,
                    x_field: str, failed: Mapping[str, str]) -> Path:
    """One self-contained HTML file: the results against ``x_field``, the table, failures.

    Error bars: the standard errors of the energy exponent and the b-value, and for the
    stress-stack amplitude the band of its bootstrap confidence intervals.
    """
    import base64

    import pandas as pd

    from aeproc.reporting.figures import figure_bytes

    df = pd.DataFrame(list(rows))
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>aeproc campaign — {html.escape(name)}</title></head><body>",
             f"<h1>Campaign {html.escape(name)}</h1>",
             f"<p>{len(df)} experiment(s) done, {len(failed)} failed.</p>"]
    if failed:
        parts.append("<h2>Failed</h2><ul>" + "".join(
            f"<li>{html.escape(k)}: {html.escape(v)}</li>" for k, v in sorted(failed.items()))
                     + "</ul>")
    if len(df) and x_field in df:
        png = base64.b64encode(figure_bytes(_figure(df.sort_values(x_field, kind="stable"),
                                                    x_field), dpi=90)).decode()
        parts.append(f'<figure><img alt="campaign results against {html.escape(x_field)}" '
                     f'src="data:image/png;base64,{png}"><figcaption>Results against '
                     f"{html.escape(x_field)}; error bars: standard errors (energy exponent, "
                     "b-value) and the bootstrap band (stack amplitude).</figcaption></figure>")
    if len(df):
        parts.append("<h2>Summary</h2>" + df.to_html(index=False, na_rep="—",
                                                     float_format=lambda v: f"{v:.4g}"))
    parts.append("</body></html>")
    with atomic_path(out_html) as tmp:
        tmp.write_text("\n".join(parts), encoding="utf-8")
    return out_html
