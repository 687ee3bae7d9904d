"""The ``aeproc`` command line.

Each subcommand parses its arguments, calls one library function and prints a
short summary. No logic lives here. User errors (:class:`aeproc.core.errors.AeprocError`,
any :class:`ValueError`, missing files) exit with status 2 and one line on
stderr, without a traceback.

Subcommands register themselves in ``_COMMANDS``: a list of functions that each
add one sub-parser and set its ``func`` default to a handler ``(args) -> int``.

The global options ``-v``/``--verbose`` (repeat for debug), ``-q``/``--quiet`` and
``--log-file FILE`` go before or after the subcommand. Settings of ``detect``, ``report``
and ``stack`` come in layers: defaults < the experiment file's ``[processing]`` table <
``--settings FILE`` < command-line options.

May import: anything of aeproc (the top room)
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

from aeproc.core._version import __version__


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (exit 2), like the other errors."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _global_options(p: argparse.ArgumentParser, *, sub: bool) -> None:
    """``-v``, ``-q``, ``--log-file``: on the main parser and (dest ``sub_*``) every subcommand."""
    pre = "sub_" if sub else ""
    default = argparse.SUPPRESS if sub else None
    g = p.add_argument_group("global options (before or after the command)")
    g.add_argument("-v", "--verbose", dest=f"{pre}verbose", action="count",
                   default=default if sub else 0, help="more log output (-vv: debug)")
    g.add_argument("-q", "--quiet", dest=f"{pre}quiet", action="store_true",
                   default=default if sub else False, help="errors only")
    g.add_argument("--log-file", dest=f"{pre}log_file", metavar="FILE", default=default,
                   help="also write the log to FILE (at least INFO)")


def _add_parser(sub: argparse._SubParsersAction, name: str, *, example: str,
                **kw: Any) -> argparse.ArgumentParser:
    """A subcommand's parser with the global options and an example in its ``--help``."""
    p = sub.add_parser(name, epilog=f"example:\n  {example}",
                       formatter_class=argparse.RawDescriptionHelpFormatter, **kw)
    _global_options(p, sub=True)
    return p


def _cmd_info(sub: argparse._SubParsersAction) -> None:
    p = _add_parser(sub, "info", help="print the versions of aeproc and its main dependencies",
                    example="aeproc info")
    p.set_defaults(func=_run_info)


def _run_info(args: argparse.Namespace) -> int:
    from importlib.metadata import PackageNotFoundError, version

    print(f"aeproc {__version__}")
    for dist in ("obspy", "numpy", "scipy", "pandas", "matplotlib", "h5py", "vallenae", "nptdms"):
        try:
            print(f"  {dist} {version(dist)}")
        except PackageNotFoundError:
            print(f"  {dist} (not installed)")
    return 0


def _cmd_synth(sub: argparse._SubParsersAction) -> None:
    p = _add_parser(sub, "synth",
                    help="synthesize a shear experiment from a scene (TOML or preset)",
                    description="Synthesize the recording a scene describes: waveforms.h5, "
                    "truth.h5, sources.h5, experiment.toml and scene.toml in DIR.",
                    example="aeproc synth glass-4mm-30kPa -o synthetic --duration-s 2 --progress")
    p.add_argument("scene", nargs="?", help="scene TOML file or preset name (see --list)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("-o", "--out", metavar="DIR", help="output folder")
    what.add_argument("--list", action="store_true", help="list the shipped scene presets")
    p.add_argument("--seed", type=int, default=None, help="override the scene's seed")
    p.add_argument("--duration-s", type=float, default=None, metavar="S",
                   help="override the scene's duration (s)")
    p.add_argument("--compression", choices=("gzip", "lzf"), default=None,
                   help="lossless HDF5 compression of the waveforms")
    p.add_argument("--progress", action="store_true",
                   help="show a progress bar (sources, each sensor, writing)")
    p.set_defaults(func=_run_synth)


def _run_synth(args: argparse.Namespace) -> int:
    from aeproc.synthesis.scene import list_presets
    from aeproc.synthesis.synth import synth

    if args.list:
        print("\n".join(list_presets()))
        return 0
    if args.scene is None:
        raise ValueError("give a SCENE (file or preset name) with -o DIR (or --list)")
    result = synth(args.scene, out_dir=args.out, rng=args.seed, compression=args.compression,
                   duration_s=args.duration_s, progress=args.progress)
    print(result.summary())
    return 0


def _cmd_demo(sub: argparse._SubParsersAction) -> None:
    p = _add_parser(sub, "demo", help="process the shipped synthetic sample and write the report",
                    description="The main job in one command: detection, features, spectra, "
                    "stress jumps, stacks and statistics of the shipped sample, and the HTML "
                    "report in the output folder.",
                    example="aeproc demo -o demo-output --progress")
    p.add_argument("-o", "--out", metavar="DIR", default="demo-output",
                   help="output folder (default: demo-output)")
    p.add_argument("--seed", type=int, default=0,
                   help="random seed of the bootstrap and null stacks (default: 0)")
    p.add_argument("--progress", action="store_true",
                   help="show a progress bar over the processing sub-steps")
    p.set_defaults(func=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from aeproc.reporting.demo import run

    print(run(args.out, progress=args.progress, rng=args.seed).text())
    return 0


def _value(text: str) -> Any:
    """A command-line value as TOML reads it (``2e-4``, ``[[0, 100]]``), else the text."""
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _add_settings(p: argparse.ArgumentParser, title: str, names: Sequence[str],
                  help_of: Callable[[str], str], *, prefix: str = "",
                  aliases: dict[str, str] | None = None) -> None:
    """One option ``--<prefix><name>`` per settings field (dest ``<prefix><name>``)."""
    g = p.add_argument_group(title)
    for name in names:
        flags = [f"--{prefix}{name}".replace("_", "-")]
        if aliases and name in aliases:
            flags.append(aliases[name])
        g.add_argument(*flags, dest=f"{prefix}{name}", type=_value, default=None,
                       metavar="VALUE", help=help_of(name))


def _given(args: argparse.Namespace, names: Sequence[str], prefix: str = "") -> dict[str, Any]:
    """The options of ``names`` given on the command line (not None)."""
    return {n: v for n in names if (v := getattr(args, f"{prefix}{n}")) is not None}


def _cmd_detect(sub: argparse._SubParsersAction) -> None:
    from aeproc.settings import Detection

    p = _add_parser(
        sub, "detect",
        help="detect AE hits in recordings and write the hit catalog",
        description="Detect hits (constant threshold with HDT/PDT/HLT, or STA/LTA) on the AE "
        "channels of an experiment (.toml) or of recording files, measure their features and "
        "write the catalog (.h5/.csv/.parquet). Times in seconds, thresholds in V or dB_AE. Every "
        "option of aeproc.settings.Detection is an option here. Settings: Detection defaults "
        "(or, when the experiment or --settings file has a [processing] table, the detection "
        "of the processed role there) < --settings FILE < options.",
        example="aeproc detect experiment.toml -o catalog.h5 --threshold-V 6e-3 --hdt-s 2e-4"
                "\n  aeproc detect piezo.npy --sampling-rate-Hz 1e6 -o catalog.csv "
                "--threshold-sigma 6",
    )
    p.add_argument("inputs", nargs="+", metavar="EXPERIMENT_OR_FILES",
                   help="one experiment .toml, or recording files")
    p.add_argument("-o", "--output", required=True, metavar="CATALOG",
                   help="catalog file to write (.h5, .parquet, or .csv with its .csv.json sidecar)")
    p.add_argument("--settings", metavar="FILE", default=None,
                   help="TOML settings: a [processing] table (the detection of the role "
                   "processed is used) or one Detection at the top level (method, [hits], ...)")
    _add_settings(p, "detection (aeproc.settings.Detection)", list(Detection.option_names()),
                  Detection.help)
    p.add_argument("--sampling-rate-Hz", type=float, default=None, metavar="HZ",
                   help="sampling rate of recordings that store none (CSV, .npy)")
    p.add_argument("--displacement-rate", type=float, default=None, metavar="M_PER_S",
                   help="shear rate for displacement_m (default: from the experiment)")
    p.add_argument("--roles", default="hf",
                   help="comma-separated channel roles to process, or 'all' (default: hf)")
    p.add_argument("--chunk-samples", type=int, default=1 << 22, help="block length (samples)")
    p.add_argument("--progress", action="store_true",
                   help="show progress bars (one per trace, over its blocks)")
    p.set_defaults(func=_run_detect)


def _run_detect(args: argparse.Namespace) -> int:
    from aeproc.pipeline import detect_recordings
    from aeproc.settings import Detection

    cat = detect_recordings(
        args.inputs, args.output, settings=args.settings,
        roles=None if args.roles == "all" else tuple(r for r in args.roles.split(",") if r),
        sampling_rate_Hz=args.sampling_rate_Hz,
        displacement_rate_m_per_s=args.displacement_rate,
        chunk_samples=args.chunk_samples, progress=args.progress, frame=False,
        **_given(args, list(Detection.option_names())),
    )
    print(f"{len(cat)} hits on {len(cat.trace_ids)} trace(s) -> {args.output}")
    return 0


def _add_process_options(p: argparse.ArgumentParser) -> None:
    """Options of :func:`aeproc.pipeline.process` shared by ``report`` and ``stack``.

    Every field of :class:`aeproc.settings.Processing`: the detection and spectra fields
    for every role (``--hdt-s``) and for one role (``--lf-hdt-s``, ``--hf-hdt-s``), and
    the jumps, stacks and statistics fields (``--min-drop-Pa``, ``--n-boot``, …).
    """
    from aeproc.settings import Processing
    from aeproc.settings.processing import ROLES

    role_names = list(Processing.role_option_names())
    _add_settings(p, "detection and spectra, every role (aeproc.settings.Processing)",
                  role_names, _role_help)
    for role in ROLES:
        _add_settings(p, f"detection and spectra, {role.upper()} only", role_names,
                      _role_help, prefix=f"{role}_",
                      aliases={"threshold_V": f"--threshold-V-{role}"})
    _add_settings(p, "jumps, stacks, statistics", list(Processing.option_names()),
                  Processing.help)
    g = p.add_argument_group("run")
    g.add_argument("--settings", metavar="FILE", default=None,
                   help="TOML file with a [processing] table (e.g. the one a report offers or "
                   "stack writes beside its file): over the experiment's [processing], under "
                   "the options")
    g.add_argument("--seed", type=int, default=0,
                   help="random seed of the bootstrap, null stacks and coincidence (default: 0; "
                   "recorded)")
    g.add_argument("--progress", action="store_true",
                   help="show a progress bar over the sub-steps (detection and spectra per "
                   "role, jumps, each stack, statistics per role)")


def _role_help(name: str) -> str:
    from aeproc.settings import Processing

    table = Processing.role_option_names()[name]
    return Processing.PER_ROLE[table].help(name)


def _process_kwargs(args: argparse.Namespace) -> dict:
    """Keywords of :func:`aeproc.pipeline.process`: options given, settings file, seed.

    Per-role options go in ``detect_options`` (``None``: every role, applied first), so
    that they override the experiment's and the settings file's values.
    """
    from aeproc.settings import Processing
    from aeproc.settings.processing import ROLES

    role_names = list(Processing.role_option_names())
    per_role = {None: _given(args, role_names)}
    per_role.update({role: _given(args, role_names, prefix=f"{role}_") for role in ROLES})
    options = {"detect_options": {r: kw for r, kw in per_role.items() if kw},
               **_given(args, list(Processing.option_names()))}
    Processing().with_options(**options)  # a bad value is named before any file is read
    return {"settings": args.settings, "rng": args.seed, "progress": args.progress,
            "command_line": getattr(args, "command_line", None), **options}


def _print_skipped(results: object) -> None:
    print(f"  seed {results.seed} (give --seed {results.seed} with the recorded settings to "
          "reproduce)")
    for key, why in sorted(results.skipped.items()):
        print(f"  not computed: {key}: {why}")


def _cmd_report(sub: argparse._SubParsersAction) -> None:
    p = _add_parser(
        sub, "report", help="process an experiment and write the self-contained HTML report",
        description="Detect LF/HF hits, find stress jumps, stack around them, fit energy "
        "distributions and write ONE HTML file (figures embedded, opens offline). What cannot "
        "be computed is listed in the report, not an error. The report records the seed, the "
        "command line and every effective setting as a TOML block to give back with "
        "--settings.",
        example="aeproc report experiment.toml -o report.html --min-drop-Pa 42 --seed 0")
    p.add_argument("experiment", metavar="EXPERIMENT", help="experiment .toml")
    p.add_argument("-o", "--output", required=True, metavar="REPORT_HTML", help="HTML to write")
    _add_figure_options(p, dpi=110)
    _add_process_options(p)
    p.set_defaults(func=_run_report)


def _add_figure_options(p: argparse.ArgumentParser, *, dpi: int | None) -> None:
    g = p.add_argument_group("figures")
    g.add_argument("--format", dest="fig_format", default="png", metavar="png|pdf|svg",
                   help="figures: png (embedded), svg (inline, vector) or pdf (files beside "
                   "the output, linked; PNG previews embedded); default png")
    g.add_argument("--dpi", type=int, default=dpi, metavar="DPI",
                   help="figure resolution, 30-1200 (default "
                   + (f"{dpi})" if dpi else "90 with --quick, 150 full)"))


def _run_report(args: argparse.Namespace) -> int:
    from aeproc.pipeline import check_outputs, process, progress_bar
    from aeproc.reporting.figures import figure_options
    from aeproc.reporting.report import report

    fig_format, dpi = figure_options(args.fig_format, args.dpi)
    kwargs = _process_kwargs(args)  # every option is checked before any data is read
    check_outputs(args.experiment, args.output, what="report")
    # one bar: process and report each add their units; it ends when the HTML is written
    with progress_bar(kwargs.pop("progress"), desc=str(args.experiment), total=0) as bar:
        results = process(args.experiment, progress=bar, **kwargs)
        out = report(results, args.output, fig_format=fig_format, dpi=dpi, progress=bar)
    print(f"{results.name}: {len(results.jumps) if results.jumps is not None else 0} jumps, "
          + ", ".join(f"{results.catalogs.rows(r)} {r.upper()} hits" for r in results.catalogs)
          + f" -> {out}")
    _print_skipped(results)
    return 0


def _cmd_stack(sub: argparse._SubParsersAction) -> None:
    p = _add_parser(
        sub, "stack", help="stack stress and AE activity around stress jumps; write HDF5 or CSV",
        description="Detect hits, find stress jumps and write the superposed-epoch stacks "
        "(stress, LF/HF counts and energy, HF RMS) to .h5 (group stacks/, with units) or .csv, "
        "and the run's settings beside them (STACKS.settings.toml, for --settings).",
        example="aeproc stack experiment.toml -o stacks.h5 --n-boot 200\n"
                "  aeproc stack experiment.toml -o again.h5 --settings stacks.settings.toml")
    p.add_argument("experiment", metavar="EXPERIMENT", help="experiment .toml")
    p.add_argument("-o", "--output", required=True, metavar="STACKS",
                   help="file to write (.h5, .hdf5 or .csv)")
    _add_process_options(p)
    p.set_defaults(func=_run_stack)


def _run_stack(args: argparse.Namespace) -> int:
    from aeproc.pipeline import settings_path, stack_experiment

    results = stack_experiment(args.experiment, args.output, **_process_kwargs(args))
    print(f"{len(results.stacks)} stacks over {len(results.jumps)} jumps -> {args.output} "
          f"(settings: {settings_path(args.output)})")
    _print_skipped(results)
    return 0


def _cmd_paper(sub: argparse._SubParsersAction) -> None:
    p = _add_parser(
        sub, "paper", help="regenerate the paper's model figures (one PNG per panel) and summary",
        description="Compute the model side of the paper's Figs. 1, 2, 3, 5, 10 and 11 into "
        "DIR (one PNG per panel) with summary.md / summary.csv: each number the paper states "
        "beside ours, the convention used and where we differ. See docs/paper.md.",
        example="aeproc paper --quick -o paper-quick --progress")
    p.add_argument("-o", "--out", metavar="DIR", default="paper-output",
                   help="output folder (default: paper-output)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--quick", dest="mode", action="store_const", const="quick",
                      help="small bundles, coarse grids (seconds)")
    mode.add_argument("--full", dest="mode", action="store_const", const="full",
                      help="the paper's sizes, N = 1e5 and 19 600 (default)")
    p.add_argument("--seed", type=int, default=0, help="root of the random streams (0)")
    p.add_argument("--progress", action="store_true",
                   help="show a progress bar over the computations and panels")
    _add_figure_options(p, dpi=None)
    p.set_defaults(func=_run_paper, mode="full")


def _run_paper(args: argparse.Namespace) -> int:
    from aeproc.reporting.paper import reproduce

    print(reproduce(args.out, mode=args.mode, seed=args.seed, progress=args.progress,
                    fig_format=args.fig_format, dpi=args.dpi).text())
    return 0


def _dask_command(sub: argparse._SubParsersAction, name: str, *, help: str, description: str,
                  progress_help: str) -> argparse.ArgumentParser:
    """A subcommand run on Dask: its TOML file, ``-o OUT``, ``--scheduler``, ``--workers``."""
    p = _add_parser(
        sub, name, help=help, description=description,
        example=f"aeproc {name} {name}.toml -o {name}-out --workers 2\n"
                f"  aeproc {name} {name}.toml -o {name}-out --scheduler tcp://head:8786")
    p.add_argument("file", metavar=name.upper(), help=f"{name} .toml")
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="output folder")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="address of a running Dask scheduler, or 'config' (Dask's own "
                   "configuration); default: an embedded local cluster")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the embedded cluster (default: the cores)")
    p.add_argument("--progress", action="store_true", default=None, help=progress_help)
    return p


def _run_on_dask(run: Callable[..., Any], args: argparse.Namespace) -> int:
    """Run a campaign or an ensemble; exit 1 when any of its tasks failed."""
    result = run(args.file, args.out, scheduler=args.scheduler, workers=args.workers,
                 progress=args.progress)
    print(result.text())
    return 1 if result.failed else 0


def _cmd_campaign(sub: argparse._SubParsersAction) -> None:
    p = _dask_command(
        sub, "campaign", help="process every experiment of a campaign on Dask (resumable)",
        description="Run one task per experiment of CAMPAIGN (a campaign.toml: experiment "
        "files or globs, shared [processing], per-experiment overrides; docs/campaigns.md) on "
        "an embedded local Dask cluster or an existing one, into OUT: experiments/<name>/, "
        "the campaign catalog catalog/experiment=<name>/part-0.parquet, summary.csv/.parquet "
        "and campaign.html. Experiments done for the same inputs and settings are skipped.",
        progress_help="show the progress bar even when stderr is not a terminal")
    p.set_defaults(func=_run_campaign)


def _run_campaign(args: argparse.Namespace) -> int:
    from aeproc.campaign.engine import run_campaign

    return _run_on_dask(run_campaign, args)


def _cmd_ensemble(sub: argparse._SubParsersAction) -> None:
    p = _dask_command(
        sub, "ensemble", help="run an ensemble of fiber-bundle or scene runs on Dask (resumable)",
        description="Run one task per (parameter point, seed) of ENSEMBLE (a TOML file with an "
        "[ensemble] table: kind fbm or scene, base parameters, a grid, seeds; docs/campaigns.md) "
        "on an embedded local Dask cluster or an existing one, into OUT: runs/<key>.npz and one "
        "CSV per aggregate table (fbm: stress, energy, energy_pdf; scene: completeness, "
        "detection). Saved runs are skipped.",
        progress_help="show a progress bar over the runs")
    p.set_defaults(func=_run_ensemble)


def _run_ensemble(args: argparse.Namespace) -> int:
    from aeproc.campaign.ensemble import run_ensemble

    return _run_on_dask(run_ensemble, args)


_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _cmd_info,
    _cmd_synth,
    _cmd_demo,
    _cmd_detect,
    _cmd_report,
    _cmd_stack,
    _cmd_paper,
    _cmd_campaign,
    _cmd_ensemble,
]


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every registered subcommand."""
    parser = _Parser(
        prog="aeproc",
        description="Acoustic emission in sheared granular materials.",
        epilog="example:\n  aeproc report experiment.toml -o report.html -v --progress",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"aeproc {__version__}")
    _global_options(parser, sub=False)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def _logging(args: argparse.Namespace) -> list[logging.Handler]:
    """Handlers on the ``aeproc`` and ``models`` loggers for ``-v``/``-q``/``--log-file``."""
    verbose = args.verbose + getattr(args, "sub_verbose", 0)
    quiet = args.quiet or getattr(args, "sub_quiet", False)
    log_file = getattr(args, "sub_log_file", None) or args.log_file
    level = logging.ERROR if quiet else logging.WARNING - 10 * min(verbose, 2)
    fmt = logging.Formatter("%(levelname)s %(name)s: %(message)s")
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    handlers[0].setLevel(level)
    if log_file:
        handlers.append(logging.FileHandler(log_file, encoding="utf-8"))
        handlers[1].setLevel(min(level, logging.INFO))
    for name in ("aeproc", "models"):
        lg = logging.getLogger(name)
        lg.setLevel(min(h.level for h in handlers))
        for h in handlers:
            h.setFormatter(fmt)
            lg.addHandler(h)
    return handlers


def _unlog(handlers: list[logging.Handler], levels: dict[str, int]) -> None:
    """Undo :func:`_logging` (main may run many times in one process, e.g. in tests)."""
    for name, level in levels.items():
        lg = logging.getLogger(name)
        lg.setLevel(level)
        for h in handlers:
            lg.removeHandler(h)
    for h in handlers[1:]:
        h.close()


def _command_gc() -> None:
    """Garbage collection in a command's own process, which ends with the command.

    Start-up leaves ~170 000 long-lived objects that the collector tracks (the imports,
    numba's typing and target registries): the default thresholds traverse them again and
    again (~0.15 s of CPU in ``aeproc detect`` on a small file), and the interpreter's exit
    frees them one by one (~0.3 s). Young collections are made 10x rarer, and whatever is
    alive at exit is frozen, left to the operating system (the commands close their files
    themselves; the atexit handlers registered before this one still run after it, and the
    standard streams are flushed).
    """
    import atexit
    import gc

    gc.set_threshold(10_000, 10, 10)
    atexit.register(gc.freeze)  # atexit runs its handlers last-registered first


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit status (0 success, 2 user error, 130 interrupted)."""
    from aeproc.core.outputs import terminate_as_interrupt

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) and usage errors (2, one line)
        return exc.code if isinstance(exc.code, int) else 2
    args.command_line = list(sys.argv) if argv is None else ["aeproc", *argv]
    levels = {name: logging.getLogger(name).level for name in ("aeproc", "models")}
    try:
        handlers = _logging(args)
    except OSError as exc:
        print(f"aeproc {args.command}: error: --log-file: {exc}", file=sys.stderr)
        return 2
    if argv is None:  # the real command line (not a host program calling main()):
        terminate_as_interrupt()  # `kill` cleans up temporaries like Ctrl-C does
        _command_gc()
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError, KeyError) as exc:
        # OSError covers missing files, a file where a folder is wanted, permissions, a full disk
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"aeproc {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"aeproc {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        _unlog(handlers, levels)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
