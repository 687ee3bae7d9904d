"""The command line's shared behaviour: global options anywhere, examples in every --help,
required options shown as required, progress bars with honest totals, one-line errors."""

from __future__ import annotations

import re

import numpy as np
import pytest

from aeproc.cli import _COMMANDS, build_parser, main
from tests.aeproc.test_cli_synth import _tiny_scene

COMMANDS = sorted(build_parser()._subparsers._group_actions[0].choices)


def test_every_command_is_listed():
    assert len(COMMANDS) == len(_COMMANDS) == 9


@pytest.mark.parametrize("command", COMMANDS)
def test_every_help_shows_an_example_of_its_own_command(command, capsys):
    assert main([command, "--help"]) == 0
    text = capsys.readouterr().out
    example = text.split("example:", 1)[1]
    assert re.search(rf"^\s+aeproc {command}\b", example, re.M), example
    # the global options are offered on every subcommand
    for flag in ("--verbose", "--quiet", "--log-file"):
        assert flag in text


def test_synth_usage_says_out_or_list_is_required(capsys):
    assert main(["synth", "--help"]) == 0
    usage = capsys.readouterr().out.split("\n\n", 1)[0]
    assert "(-o DIR | --list)" in usage  # argparse's notation of a required choice
    assert main(["synth", "glass-4mm-60kPa"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["aeproc synth: error: one of the arguments -o/--out --list is required "
                   "(see aeproc synth --help)"]


def test_method_and_seed_have_help_text(capsys):
    assert main(["report", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert re.search(r"--method VALUE hit detector: constant threshold", text)
    assert re.search(r"--seed SEED random seed .*default: 0", text)


def test_usage_errors_are_one_line(capsys):
    assert main(["report"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("aeproc report: error: ")
    assert main(["no-such-command"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.parametrize("where", ["before", "after"])
def test_global_options_before_or_after_the_command(where, tmp_path, capsys):
    scene = str(_tiny_scene(tmp_path))
    log = tmp_path / "run.log"
    glob = ["-v", "--log-file", str(log)]
    cmd = ["synth", scene, "-o", str(tmp_path / "o")]
    argv = glob + cmd if where == "before" else cmd + glob
    assert main(argv) == 0
    err = capsys.readouterr().err
    # synth logs one INFO line when it is done: on stderr with -v, and in the log file
    assert re.search(r"INFO aeproc\.synthesis\.synth: synthesized glass-4mm-60kPa", err)
    assert "synthesized glass-4mm-60kPa" in log.read_text()
    # -q: nothing but errors (the INFO line is gone, the log file still gets it)
    log.unlink()
    quiet = (["-q", *cmd]) if where == "before" else ([*cmd, "-q"])
    assert main([*quiet, "--log-file", str(log)]) == 0
    assert "synthesized" not in capsys.readouterr().err
    assert "synthesized" in log.read_text()


def test_a_bad_log_file_is_one_line(tmp_path, capsys):
    assert main(["info", "--log-file", str(tmp_path / "no" / "such" / "dir.log")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "--log-file" in err[0]
    assert "dir.log" in err[0]


def test_synth_duration_seed_and_progress(tmp_path, capsys):
    from aeproc.io import hdf5
    from aeproc.synthesis.scene import Scene

    out = tmp_path / "o"
    assert main(["synth", str(_tiny_scene(tmp_path)), "-o", str(out), "--duration-s", "0.1",
                 "--seed", "12", "--progress"]) == 0
    err = capsys.readouterr().err
    scene = Scene.from_toml(out / "scene.toml")
    assert (scene.duration_s, scene.seed) == (0.1, 12)  # recorded as given
    for tr in hdf5.read_stream(out / "waveforms.h5"):
        assert tr.stats.npts == round(0.1 * scene.sensor(tr.stats.channel).fs_Hz)
    # stages: the sources, the two recorded sensors, the writing
    assert re.search(r"100%.*\b4/4\b", err), err[-300:]


def test_process_progress_counts_its_substeps(tmp_path, capsys):
    from aeproc.pipeline import SUBSTEPS, process
    from tests.aeproc._experiment_fixture import make_experiment

    t = make_experiment(tmp_path / "e", np.random.default_rng(1), duration_s=8.0)
    process(t.toml, steps=("detect", "jumps"), progress=True)
    err = capsys.readouterr().err
    total = SUBSTEPS["detect"] + SUBSTEPS["jumps"]
    assert re.search(rf"100%.*\b{total}/{total}\b", err), err[-300:]
    assert "detect:hf" in err  # the bar names the sub-step it finished


def test_paper_progress_total_is_the_number_of_timed_calls(monkeypatch, tmp_path, capsys):
    # the bar's total must equal the calls reproduce() makes; count them with stubs (the
    # computations themselves are tested in tests/aeproc/reporting/test_paper.py)
    from aeproc.reporting import paper

    calls = []

    class _Bar:
        def __init__(self, total, **kw):
            self.total, self.n = total, 0

        def set_postfix_str(self, s):
            pass

        def update(self, k):
            self.n += k
            calls.append(k)

        def close(self):
            calls.append(("closed", self.n, self.total))

    import tqdm.auto

    monkeypatch.setattr(tqdm.auto, "tqdm", _Bar)
    stub = lambda *a, **k: object()  # noqa: E731
    from aeproc.reporting import paper_plots, paper_summary
    from models.shear_zone import paper_figures

    for mod, names in ((paper, ("structure_figure", "write_text")),
                       (paper_figures, ("fig3", "fig5", "fig11a")),
                       (paper_summary, ("summary_rows", "summary_csv")),
                       (paper_plots, ("structure_frf", "structure_collision",
                                      "structure_friction", "fig3_stress", "fig3_release",
                                      "fig3_phases", "fig5_panel", "fig10_panel",
                                      "fig11_panel", "save"))):
        for name in names:
            monkeypatch.setattr(mod, name, stub)
    monkeypatch.setattr(paper, "_summary_document", lambda res: "")
    paper.reproduce(tmp_path / "p", mode="quick", progress=True)
    assert calls[-1] == ("closed", paper.PROGRESS_STEPS, paper.PROGRESS_STEPS)


@pytest.mark.slow
def test_report_progress_is_one_bar_that_ends_with_the_html(tmp_path, capsys):
    # `aeproc report --progress`: process() and the report advance one bar whose total counts
    # the sub-steps, the realisations (bootstrap, null, goodness of fit) and the figures; it
    # reaches total/total only with the HTML written.
    from tests.aeproc._experiment_fixture import make_experiment

    t = make_experiment(tmp_path / "e", np.random.default_rng(1), duration_s=12.0)
    out = tmp_path / "r.html"
    assert main(["report", str(t.toml), "-o", str(out), "--progress", "--n-boot", "17",
                 "--n-null", "11", "--gof-boot", "5", "--dpi", "30"]) == 0
    err = capsys.readouterr().err
    # by hand: 12 sub-steps, 6 stacks × 17 resamples, 5 null stacks × 11, 2 fits × (1 + 5);
    # 6 figures drawn, 6 embedded, 1 file
    total = 12 + 6 * 17 + 5 * 11 + 2 * 6 + 13
    assert re.search(rf"100%.*\b{total}/{total}\b", err), err[-300:]
    assert out.exists()
