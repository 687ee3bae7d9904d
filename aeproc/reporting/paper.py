# ruff: noqa: N815  (unit suffixes such as _Hz, _Pa are the project convention)
"""Reproduce the paper's model results: one figure per panel and a summary table.

:func:`reproduce` computes the model side of the paper's Figs. 1, 2, 3, 5, 10 and 11 from
:mod:`models`, draws one PNG, PDF or SVG per panel (:mod:`aeproc.reporting.paper_plots`) and writes
``summary.md`` / ``summary.csv`` (:mod:`aeproc.reporting.paper_summary`): every number the paper
states beside ours, the convention that produced ours and where and why we differ (from
``docs/errata.md``). Every "ours" value is computed; only the paper's stated values are typed
in, as the reference column.

Two fidelity settings (:func:`settings`): ``"full"`` uses the paper's bundle sizes
(N = 10⁵ for Fig. 3, 19 600 and 1 225 for Figs. 5, 10, 11) and fine grids; ``"quick"``
smaller bundles and coarser grids for a check in seconds. The grain-scale rows (Figs. 1–2,
collision) are exact and identical in both.

Choices the paper leaves open (all explicit below):

- structures: the paper presets :func:`models.grain.structures.paper_tetrahedron` and
  :func:`models.grain.structures.paper_force_chain` (their notes list every assumption);
- excitation point and direction: as :mod:`aeproc.synthesis.synth` — the first free particle, along
  its first contact normal; every panel shows the driving-point response along that
  direction ``n``: ``H_nn = Σ_ab n_a n_b H_ab`` (receptance, m/N), so both mode families
  of the tetrahedron appear;
- collision: the Sect. 2.1 beads (R = 1 mm, m = 11e-6 kg, E = 65 GPa, ν = 0.23) at 0.05 m/s,
  ``paper`` convention (the 13 µs pulse the paper draws), half-sine with the collision's
  impulse ``2 m* v``;
- friction: 130 µs of 1/f² force, rms 1 mN, band 1–400 kHz, Hamming window; one
  realisation shared by all loads is drawn, beside the rms response over many;
- randomness: figure ``k`` draws from ``numpy.random.default_rng([seed, k])`` with the
  offsets in :data:`RNG_OFFSETS`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from aeproc.core._util import atomic_path, get_logger
from aeproc.core.errors import AeprocError
from aeproc.reporting.paper_setup import (
    COLLISION,
    FRICTION,
    LOADS_PA,
    RNG_OFFSETS,
    PaperSettings,
    collision,
    rng_for,
    settings,
)

log = get_logger(__name__)

__all__ = [
    "COLLISION",
    "FRICTION",
    "LOADS_PA",
    "RNG_OFFSETS",
    "PaperResult",
    "PaperSettings",
    "StructureFigure",
    "reproduce",
    "settings",
    "structure_figure",
]

# --------------------------------------------------------------------------------------------
# Figs. 1 and 2: grain structures


@dataclass(frozen=True, eq=False)
class StructureFigure:
    """Data of Fig. 1 (tetrahedron) or Fig. 2 (force chain), all loads.

    Attributes
    ----------
    kind : {"tetrahedron", "force_chain"}
    loads_Pa : tuple of float
    freqs_Hz : ndarray
        Grid of panels a and b.
    frf : dict
        Load → driving-point receptance ``H_nn`` (complex, m/N) on ``freqs_Hz``.
    eigenfrequencies_Hz : dict
        Load → all eigenfrequencies (Hz).
    collision_spectrum : dict
        Load → ``H_nn(f) F(f)`` (complex, m/Hz) for the half-sine pulse.
    friction_freqs_Hz : ndarray
        rfft grid (≤ f_max) of panel c.
    friction_spectrum : dict
        Load → ``H_nn(f) F(f)`` (complex, m/Hz) for the friction force (one realisation,
        the one in ``friction_N``).
    friction_rms_spectrum : dict
        Load → ``|H_nn(f)| √⟨|F(f)|²⟩`` (m/Hz): the rms over ``n_friction_realisations``
        independent friction forces, which shows the mean signature without one record's
        random dips.
    n_friction_realisations : int
    pulse_t_s, pulse_N, friction_t_s, friction_N : ndarray
        The two force histories (insets).
    collision : models.grain.contact.Collision
    particle : int
        Excited (and observed) particle.
    direction : ndarray
        Unit force direction ``n``.
    positions_m : ndarray
    fixed : ndarray of bool
    """

    kind: str
    loads_Pa: tuple
    freqs_Hz: np.ndarray
    frf: dict
    eigenfrequencies_Hz: dict
    collision_spectrum: dict
    friction_freqs_Hz: np.ndarray
    friction_spectrum: dict
    friction_rms_spectrum: dict
    n_friction_realisations: int
    pulse_t_s: np.ndarray
    pulse_N: np.ndarray
    friction_t_s: np.ndarray
    friction_N: np.ndarray
    collision: Any
    particle: int
    direction: np.ndarray
    positions_m: np.ndarray
    fixed: np.ndarray


def _preset(kind: str, load_Pa: float):
    from models.grain import structures

    builders = {"tetrahedron": structures.paper_tetrahedron,
                "force_chain": structures.paper_force_chain}
    if kind not in builders:
        raise AeprocError(f"kind must be one of {', '.join(builders)}, got {kind!r}")
    return builders[kind](load_Pa)


def directional_frf(structure, freqs_Hz: np.ndarray, *, particle: int,
                    direction: np.ndarray) -> np.ndarray:
    """Driving-point receptance along unit ``direction``: ``Σ_ab n_a n_b H_ab`` (m/N)."""
    from models.grain.response import frf

    n = np.asarray(direction, dtype=float)
    H = np.zeros(np.shape(freqs_Hz), dtype=complex)
    for a in range(3):
        for b in range(3):
            if n[a] * n[b] != 0.0:
                H += n[a] * n[b] * frf(structure, freqs_Hz, input_dof=(particle, a),
                                       output_dof=(particle, b))
    return H


def structure_figure(kind: Literal["tetrahedron", "force_chain"], *, n_freqs: int = 6001,
                     f_max_Hz: float = 120e3, nfft_friction: int = 1 << 17,
                     n_friction_realisations: int = 200, loads_Pa: tuple = LOADS_PA,
                     rng: np.random.Generator) -> StructureFigure:
    """Data of Fig. 1 (``"tetrahedron"``) or Fig. 2 (``"force_chain"``); see the module notes.

    Parameters
    ----------
    kind : {"tetrahedron", "force_chain"}
    n_freqs : int
        Points of the uniform 0–``f_max_Hz`` grid (each load's eigenfrequencies are added,
        so no peak is missed).
    f_max_Hz : float
    nfft_friction : int
        Zero-padded DFT length of the friction force (sets panel c's resolution).
    n_friction_realisations : int
        Friction forces averaged (in power) for the rms response spectrum; the first one
        is the realisation drawn.
    loads_Pa : tuple of float
    rng : numpy.random.Generator
        Draws the friction force.
    """
    from aeproc.synthesis.waveforms import force_direction
    from models.grain import excitation

    structs = {load: _preset(kind, load) for load in loads_Pa}
    first = structs[loads_Pa[0]]
    particle, direction = force_direction(first, "collision")
    eig = {load: s.modes().frequencies_Hz for load, s in structs.items()}
    grid = np.linspace(0.0, f_max_Hz, int(n_freqs))
    freqs = np.union1d(grid, np.concatenate([e[e <= f_max_Hz] for e in eig.values()]))
    col = collision("paper")
    F_col = excitation.half_sine_spectrum(freqs, duration_s=col.duration_s,
                                          peak_force_N=col.half_sine_peak_force_N)
    fs = FRICTION["fs"]
    n_real = int(n_friction_realisations)
    forces = np.array([excitation.friction_force(rng=rng, **FRICTION) for _ in range(n_real)])
    fric = forces[0]
    ff = np.fft.rfftfreq(int(nfft_friction), d=1.0 / fs)
    keep = ff <= f_max_Hz
    F_all = (np.fft.rfft(forces, n=int(nfft_friction), axis=1) / fs)[:, keep]
    F_fric, F_rms = F_all[0], np.sqrt(np.mean(np.abs(F_all) ** 2, axis=0))
    frf, col_spec, fric_spec, fric_rms = {}, {}, {}, {}
    for load, s in structs.items():
        kw = {"particle": particle, "direction": direction}
        frf[load] = directional_frf(s, freqs, **kw)
        col_spec[load] = frf[load] * F_col
        H = directional_frf(s, ff[keep], **kw)
        fric_spec[load], fric_rms[load] = H * F_fric, np.abs(H) * F_rms
    pulse_fs = 50.0 / col.duration_s
    pulse = excitation.half_sine(duration_s=col.duration_s, fs=pulse_fs,
                                 impulse_Ns=col.impulse_Ns, n_samples=76)
    return StructureFigure(
        kind=kind, loads_Pa=tuple(loads_Pa), freqs_Hz=freqs, frf=frf, eigenfrequencies_Hz=eig,
        collision_spectrum=col_spec, friction_freqs_Hz=ff[keep], friction_spectrum=fric_spec,
        friction_rms_spectrum=fric_rms, n_friction_realisations=n_real,
        pulse_t_s=np.arange(pulse.size) / pulse_fs, pulse_N=pulse,
        friction_t_s=np.arange(fric.size) / fs, friction_N=fric, collision=col,
        particle=int(particle), direction=np.asarray(direction), positions_m=first.positions_m,
        fixed=first.fixed,
    )


# --------------------------------------------------------------------------------------------
# the driver


@dataclass
class PaperResult:
    """What :func:`reproduce` wrote and how long each part took.

    Attributes
    ----------
    out_dir : Path
    settings : PaperSettings
    files : list of Path
        Every file written (the panel figures, summary.md, summary.csv).
    rows : list of aeproc.reporting.paper_summary.SummaryRow
    timings_s : dict
        Part → wall time (s).
    """

    out_dir: Path
    settings: PaperSettings
    files: list = field(default_factory=list)
    rows: list = field(default_factory=list)
    timings_s: dict = field(default_factory=dict)

    @property
    def elapsed_s(self) -> float:
        return float(sum(self.timings_s.values()))

    def text(self) -> str:
        """The summary table, the files and the run time, for the terminal."""
        lines = [f"aeproc paper ({self.settings.mode}, seed {self.settings.seed}): "
                 f"{len(self.files)} files in {self.out_dir} in {self.elapsed_s:.1f} s", ""]
        for r in self.rows:
            lines.append(f"{r.quantity}: ours {r.ours()} {r.unit}, paper {r.paper}")
            lines.append(f"    [{r.convention}] {r.note}")
        lines += ["", "files: " + ", ".join(p.name for p in self.files),
                  "time: " + ", ".join(f"{k} {v:.1f} s" for k, v in self.timings_s.items())]
        return "\n".join(lines)


def _check_out_dir(out_dir: str | os.PathLike) -> Path:
    """The output checks of detect/report/stack (:func:`aeproc.core.outputs.check_output`).

    Before any computing: the folder is made and a file is created in it and removed (a
    real write, not ``os.access``), and a path that is a file is refused. ``reproduce``
    reads no input file, so there is nothing it could overwrite but its own outputs.
    """
    from aeproc.core.outputs import check_output

    out = Path(out_dir)
    try:
        return check_output(out, what="paper output folder", folder=True)
    except ValueError as exc:
        if isinstance(exc, AeprocError):
            raise
        raise AeprocError(f"paper output folder {str(out)!r} is not valid: {exc}") from None


def write_text(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (UTF-8); return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


#: The timed calls of :func:`reproduce` (the units of its progress bar): per structure
#: figure 1 computation + 3 drawings + 3 saves, Fig. 3 the same, per Fig. 5 bundle 1 + 2
#: drawings + 2 saves, Fig. 11 1 + 2 + 2, and the summary.
PROGRESS_STEPS = 2 * 7 + 7 + 2 * 5 + 5 + 1


def reproduce(out_dir: str | os.PathLike, *, mode: Literal["quick", "full"] = "full",
              seed: int = 0, dpi: int | None = None,
              fig_format: Literal["png", "pdf", "svg"] = "png",
              progress: bool = False) -> PaperResult:
    """Compute the paper's model results and write one figure per panel and the summary.

    Parameters
    ----------
    out_dir : path
        Folder to write into (created if missing). Files (``ext`` = ``fig_format``):
        ``fig1a–c.ext``, ``fig2a–c.ext``, ``fig3a–c.ext``, ``fig5a.ext``, ``fig5b.ext``,
        ``fig10a.ext``, ``fig10b.ext``, ``fig11a.ext``, ``fig11b.ext``, ``summary.md``,
        ``summary.csv`` (all atomic).
    mode : {"quick", "full"}
        Fidelity (:func:`settings`); ``docs/paper.md`` states both run times.
    seed : int
        Root of every random stream (:data:`RNG_OFFSETS`).
    dpi : int, optional
        Resolution, 30–1200 (default: the mode's, 90 quick, 150 full): a PNG is
        ``figsize × dpi`` pixels; PDF and SVG are vector (``dpi`` for rasterised parts).
    fig_format : {"png", "pdf", "svg"}
        Format of the panel files.
    progress : bool
        A progress bar over the :data:`PROGRESS_STEPS` computations, drawings and saves.

    Returns
    -------
    PaperResult
    """
    from aeproc.reporting.figures import figure_options

    s = settings(mode, seed=seed)
    fmt, dpi = figure_options(fig_format, s.dpi if dpi is None else dpi)
    s = replace(s, dpi=dpi, fig_format=fmt)
    out = _check_out_dir(out_dir)  # before the heavy imports and any computing
    from aeproc.reporting import paper_plots as pp
    from aeproc.reporting.paper_summary import summary_csv, summary_rows
    from models.shear_zone import paper_figures

    res = PaperResult(out_dir=out, settings=s)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=PROGRESS_STEPS, desc=f"paper ({mode})", unit="step")

    def timed(name: str, fn, *a, **kw):
        if bar is not None:
            bar.set_postfix_str(name)
        t0 = time.perf_counter()
        value = fn(*a, **kw)
        res.timings_s[name] = res.timings_s.get(name, 0.0) + time.perf_counter() - t0
        log.info("%s: %.2f s", name, res.timings_s[name])
        if bar is not None:
            bar.update(1)
        return value

    def save(fig, name: str) -> None:
        res.files.append(timed("plots", pp.save, fig, out / f"{name}.{fmt}", dpi=dpi,
                               fig_format=fmt))

    grid = {"n_freqs": s.n_freqs, "f_max_Hz": s.f_max_Hz, "nfft_friction": s.nfft_friction,
            "n_friction_realisations": s.n_friction_realisations}
    for fig_no, kind in ((1, "tetrahedron"), (2, "force_chain")):
        d = timed(f"fig{fig_no}", structure_figure, kind, rng=rng_for(s, f"fig{fig_no}"), **grid)
        for panel, draw in zip("abc", (pp.structure_frf, pp.structure_collision,
                                       pp.structure_friction), strict=True):
            save(timed("plots", draw, d, fig_no=fig_no), f"fig{fig_no}{panel}")
    d3 = timed("fig3", paper_figures.fig3, N=s.fig3_N, eps_max=s.eps_max, rng=rng_for(s, "fig3"),
               n_strain=s.fig3_n_strain, n_strain_bins=s.fig3_n_strain_bins)
    for panel, draw in zip("abc", (pp.fig3_stress, pp.fig3_release, pp.fig3_phases),
                           strict=True):
        save(timed("plots", draw, d3), f"fig3{panel}")
    for panel, N in zip("ab", s.fig5_N, strict=True):
        d5 = timed("fig5", paper_figures.fig5, N=N, eps_max=s.eps_max,
                   rng=rng_for(s, f"fig5{panel}"))
        save(timed("plots", pp.fig5_panel, d5, panel=panel), f"fig5{panel}")
        save(timed("plots", pp.fig10_panel, d5, panel=panel), f"fig10{panel}")
    d11 = timed("fig11", paper_figures.fig11a, N=s.fig11_N, eps_max=s.eps_max,
                rng=rng_for(s, "fig11"), n_strain_bins=s.fig11_n_strain_bins)
    for panel, cls in (("a", "strong"), ("b", "weak")):
        save(timed("plots", pp.fig11_panel, d11, fiber_class=cls), f"fig11{panel}")
    res.rows = timed("summary", summary_rows, d3, d11)
    res.files.append(write_text(out / "summary.md", _summary_document(res)))
    res.files.append(write_text(out / "summary.csv", summary_csv(res.rows)))
    if bar is not None:
        bar.close()
    return res


def _summary_document(res: PaperResult) -> str:
    from aeproc.reporting.paper_summary import summary_markdown

    s = res.settings
    head = (f"# Paper reproduction: summary ({s.mode})\n\n"
            f"Bundles: Fig. 3 N = {s.fig3_N}; Figs. 5/10 N = {s.fig5_N[0]} and {s.fig5_N[1]}; "
            f"Fig. 11 and the rule rows N = {s.fig11_N}; seed {s.seed}. "
            "\"paper\" is what the paper states; \"ours\" is computed by `aeproc paper` "
            "(see docs/paper.md).\n\n")
    return head + summary_markdown(res.rows)

