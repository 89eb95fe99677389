"""The command line a new user meets: options checked where they enter, shipped names with "did you
mean", ``antislip list``, ``--set`` and its shorthands, ``python -m antislip_fmu`` and the help texts.

Every refusal is one line naming the option or file and what is allowed, exit code 2, and nothing
written: no output, no lock file, no FMU built.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from processes import ANTISLIP, ROOT

from antislip_fmu.files.locations import SCENARIO_DIR, STUDY_DIR, shipped_files
from antislip_fmu.files.tomlfiles import parse_toml_value
from antislip_fmu.running.demo import DEMO_SCENARIOS
from antislip_fmu.scenario import load_scenario
from antislip_fmu.studies import load_study

SHORT = "[scenario]\nstop_time = 0.05\nstep_size = 1e-3\n[command]\ntype = 'step'\namplitude = 0.3\n"


def antislip(*args, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    """``antislip ARGS`` in the folder ``cwd``, as a user types it."""
    return subprocess.run(ANTISLIP + [str(a) for a in args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd)


def tree(folder: Path) -> dict[str, int]:
    """Every path under ``folder`` (hidden ones too) -> its size, to see that nothing was written."""
    return {str(p.relative_to(folder)): p.stat().st_size if p.is_file() else -1 for p in folder.rglob("*")}


def refused(run: subprocess.CompletedProcess, *expected: str) -> str:
    """The command exited 2 with one line that names everything in ``expected``."""
    assert run.returncode == 2, (run.returncode, run.stdout, run.stderr)
    message = run.stderr.strip()
    assert "Traceback" not in message and len(message.splitlines()) == 1, message
    for text in expected:
        assert text in message, message
    assert run.stdout == ""
    return message


# -- options that name a file or a folder ------------------------------------------------------------

@pytest.mark.parametrize("args, expected", [
    (["export-ssp", "paper_adaptive", "-o", "a_folder", "--fmu-dir", "{fmus}"],
     ["argument -o/--output", "a_folder is a folder; give the .ssp file to write"]),
    (["export-ssp", "paper_adaptive", "-o", "a_file/x.ssp", "--fmu-dir", "{fmus}"],
     ["argument -o/--output", "a_file/x.ssp: its folder is a file, not a folder"]),
    (["build", "-o", "a_file"], ["argument -o/--output", "a_file is a file, not a folder; give a folder"]),
    (["build", "-o", "a_file/fmus"], ["argument -o/--output", "a_file/fmus cannot be created", "is a file"]),
    (["doctor", "--fmu-dir", "a_file"], ["argument --fmu-dir", "a_file is a file, not a folder; give a folder"]),
    (["run", "paper_adaptive", "--fmu-dir", "a_file", "-o", "out"],
     ["argument --fmu-dir", "a_file is a file, not a folder; give a folder"]),
    (["sweep", "traction_evaluation", "-o", "a_file", "--fmu-dir", "new_fmus"],
     ["a_file: the output folder is a file, not a folder; give a folder (-o DIR)"]),
    (["demo", "-o", "a_file", "--fmu-dir", "new_fmus"],
     ["a_file: the output folder is a file, not a folder; give a folder (-o DIR)"]),
], ids=["ssp-folder", "ssp-in-file", "build-file", "build-in-file", "doctor", "run", "sweep", "demo"])
@pytest.mark.slow
def test_a_file_or_folder_option_of_the_wrong_kind_is_refused_and_nothing_is_written(tmp_path, fmu_dir, args,
                                                                                   expected):
    """The option is checked before anything is built, claimed or run: a sweep or demo into a file
    builds no FMUs into a new --fmu-dir, a run with a file as --fmu-dir leaves no lock file."""
    (tmp_path / "a_file").write_text("not a folder")
    (tmp_path / "a_folder").mkdir()
    before = tree(tmp_path)
    refused(antislip(*[a.format(fmus=fmu_dir) for a in args], cwd=tmp_path), *expected)
    assert tree(tmp_path) == before


# -- shipped names -----------------------------------------------------------------------------------

@pytest.mark.parametrize("command, typo, meant, kind", [
    ("run", "paper_adaptve", "paper_adaptive", "scenario"),
    ("export-ssp", "paper_adaptve", "paper_adaptive", "scenario"),
    ("sweep", "traction_evaluaton", "traction_evaluation", "study"),
])
def test_a_misspelled_shipped_name_says_what_was_meant_and_lists_the_names(tmp_path, command, typo, meant, kind):
    extra = ["-o", "x.ssp"] if command == "export-ssp" else []
    before = tree(tmp_path)
    folder = STUDY_DIR if kind == "study" else SCENARIO_DIR
    message = refused(antislip(command, typo, *extra, cwd=tmp_path), f"{typo}: no such file, and no shipped {kind}",
                      f"(did you mean '{meant}'?)", ", ".join(shipped_files(folder)))
    assert "antislip list" in message
    assert tree(tmp_path) == before


@pytest.mark.slow
def test_a_missing_path_is_still_a_missing_file(tmp_path):
    """Only a plain name is looked up among the shipped files; a path keeps the reader's message."""
    refused(antislip("run", "sub/paper_adaptve", cwd=tmp_path), "sub/paper_adaptve: no such scenario file")
    refused(antislip("sweep", "nope.toml", cwd=tmp_path), "nope.toml: no such study file")


def test_list_shows_every_shipped_scenario_and_study_with_its_description(tmp_path):
    run = antislip("list", cwd=tmp_path)
    assert run.returncode == 0 and run.stderr == "", run.stderr
    scenarios, studies = run.stdout.split("studies (antislip sweep NAME):\n")
    assert scenarios.startswith("scenarios (antislip run NAME):\n")
    for text, folder, load in ((scenarios, SCENARIO_DIR, load_scenario), (studies, STUDY_DIR, load_study)):
        lines = [line.split(maxsplit=1) for line in text.splitlines() if line.startswith("  ")]
        expected = {name: load(path).description for name, path in shipped_files(folder).items()}
        assert dict(lines) == expected and all(expected.values())


# -- the metrics of a study's figures and tables -----------------------------------------------------

def test_a_misspelled_metric_of_a_study_figure_is_refused_before_any_run(tmp_path, fmu_dir):
    base = (ROOT / "tests" / "studies" / "base.toml").as_posix()
    study = tmp_path / "typo.toml"
    study.write_text(f"[study]\nbase = '{base}'\n[[vary]]\nfield = 'controller.mode'\nvalues = ['open_loop']\n"
                     "[[figures]]\nx = 'controller.mode'\ny = ['distance', 'peak_slip_afer_0.1s']\n")
    before = tree(tmp_path)
    refused(antislip("sweep", study, "-o", tmp_path / "out", "--fmu-dir", fmu_dir, cwd=tmp_path),
            str(study), "figures[0].y[1]", "'peak_slip_afer_0.1s' is not a metric of a run",
            "(did you mean 'peak_slip_after_0.1s'?)", "metrics: peak_slip, ")
    assert tree(tmp_path) == before


# -- --set, --stop-time, --step-size -----------------------------------------------------------------

@pytest.mark.slow
def test_set_runs_the_scenario_as_if_the_file_said_so(tmp_path, fmu_dir):
    """``--set`` and ``--stop-time`` give the run of a file with those values written in, and the
    run's record says what was set."""
    plain = tmp_path / "short.toml"
    plain.write_text(SHORT)
    edited = tmp_path / "edited.toml"
    edited.write_text(SHORT.replace("0.05", "0.03") + "[plant]\nM = 0.09\nsurface = 'ice'\n"
                                                      "[controller]\nmode = 'traction'\n")
    runs = {"set": antislip("run", plain, "-o", "set", "--fmu-dir", fmu_dir, "-q", "--set", "plant.M=0.09",
                            "--set", "controller.mode=traction", "--set", "plant.surface=\"ice\"",
                            "--stop-time", "0.03", cwd=tmp_path),
            "file": antislip("run", edited, "-o", "file", "--fmu-dir", fmu_dir, "-q", cwd=tmp_path)}
    for run in runs.values():
        assert run.returncode == 0, run.stderr
    assert (tmp_path / "set" / "result.csv").read_text() == (tmp_path / "file" / "result.csv").read_text()
    metadata = json.loads((tmp_path / "set" / "metrics.json").read_text())["metadata"]
    assert metadata["stop_time"] == 0.03
    assert metadata["scenario_source"] == (f'{plain} (with plant.M = 0.09, controller.mode = "traction", '
                                           f'plant.surface = "ice", scenario.stop_time = 0.03)')


@pytest.mark.slow
def test_the_last_value_given_for_a_field_wins(tmp_path, fmu_dir):
    run = antislip("run", "paper_adaptive", "-o", "out", "--fmu-dir", fmu_dir, "-q", "--stop-time", "7",
                   "--set", "scenario.stop_time=0.02", "--step-size", "0.002", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    metadata = json.loads((tmp_path / "out" / "metrics.json").read_text())["metadata"]
    assert (metadata["stop_time"], metadata["step_size"], metadata["n_steps"]) == (0.02, 0.002, 10)


@pytest.mark.parametrize("args, expected", [
    (["--set", "plant.M"], ["argument --set: 'plant.M' is not FIELD=VALUE, such as plant.M=0.09"]),
    (["--set", "=3"], ["argument --set: '=3' is not FIELD=VALUE"]),
    (["--set", "plan.M=0.09"], ["{scenario} (with plan.M = 0.09): plan: unknown field (did you mean 'plant'?)"]),
    (["--set", "plant..M=1"], ["{scenario} (with plant..M = 1): 'plant..M' is not a field path"]),
    (["--set", "road[0].surface=ice"], ["(with road[0].surface = \"ice\"): 'road[0].surface': the scenario has 0 "
                                        "entries in 'road'"]),
    (["--set", "plant.M=-1"], ["{scenario} (with plant.M = -1): plant.M: plant parameter M = -1.0 must be > 0"]),
    (["--set", "plant.M=heavy"], ["plant.M: must be a number, got string 'heavy'"]),
    (["--set", "controller.mode=tracton"], ["controller.mode: controller parameter mode = 'tracton' is not allowed"]),
    (["--stop-time", "-2"], ["(with scenario.stop_time = -2): scenario.stop_time: must be > 0, got -2"]),
    (["--step-size", "soon"], ["scenario.step_size: must be a number, got string 'soon'"]),
])
@pytest.mark.parametrize("command", ["run", "export-ssp"])
@pytest.mark.slow
def test_a_bad_set_is_refused_by_the_scenario_checks_in_one_line(tmp_path, fmu_dir, command, args, expected):
    scenario = SCENARIO_DIR / "paper_adaptive.toml"
    output = ["-o", "out.ssp"] if command == "export-ssp" else ["-o", "out"]
    before = tree(tmp_path)
    refused(antislip(command, "paper_adaptive", *output, "--fmu-dir", fmu_dir, *args, cwd=tmp_path),
            *[text.format(scenario=scenario) for text in expected])
    assert tree(tmp_path) == before


@pytest.mark.slow
def test_a_set_value_is_refused_with_the_message_the_file_gets(tmp_path, fmu_dir):
    """The same field, value and words as when the file holds the value: one path checks both."""
    path = tmp_path / "heavy.toml"
    path.write_text(SHORT + "[plant]\nM = -1\n")
    from_file = refused(antislip("run", path, "--fmu-dir", fmu_dir, cwd=tmp_path))
    from_set = refused(antislip("run", tmp_path / "heavy.toml", "--set", "plant.M=-1", "--fmu-dir", fmu_dir,
                                cwd=tmp_path))
    assert from_set.replace(" (with plant.M = -1)", "") == from_file


@pytest.mark.slow
def test_export_ssp_takes_the_set_values(tmp_path, fmu_dir):
    run = antislip("export-ssp", "paper_adaptive", "-o", "heavy.ssp", "--fmu-dir", fmu_dir,
                   "--set", "plant.M=0.0875", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    with zipfile.ZipFile(tmp_path / "heavy.ssp") as archive:
        structure = archive.read("SystemStructure.ssd").decode()
    assert '<ssv:Parameter name="M">\n' in structure and '<ssv:Real value="0.0875"/>' in structure


@pytest.mark.parametrize("text, value", [("0.09", 0.09), ("5", 5), ("true", True), ('"ice"', "ice"), ("ice", "ice"),
                                         ("[0.1, 0.2]", [0.1, 0.2]), ("two words", "two words"),
                                         ("1\nmode = 3", "1\nmode = 3")])
def test_a_set_value_reads_as_a_toml_value_or_else_as_the_string(text, value):
    assert parse_toml_value(text) == value and type(parse_toml_value(text)) is type(value)


# -- python -m, help ---------------------------------------------------------------------------------

def test_python_m_antislip_fmu_is_the_antislip_command_with_a_help_for_users(tmp_path):
    run = subprocess.run([sys.executable, "-m", "antislip_fmu", "--help"], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("usage: antislip ")
    assert "Build, run and study the EV anti-slip plant and controller" in run.stdout
    examples = run.stdout.split("examples:\n", 1)[1]
    assert examples.count("\n  antislip ") >= 3 and "--set plant.M=0.09" in examples
    assert "``" not in run.stdout
    version = subprocess.run([sys.executable, "-m", "antislip_fmu", "--version"], capture_output=True, text=True,
                             cwd=tmp_path, timeout=120)
    assert version.returncode == 0 and version.stdout.startswith("antislip-fmu ")


def test_every_subcommand_has_a_help_line_and_a_description():
    from antislip_fmu.cli import make_parser

    commands = next(action for action in make_parser()._actions if isinstance(action, argparse._SubParsersAction))
    helps = {choice.dest: choice.help for choice in commands._choices_actions}
    assert set(helps) == set(commands.choices) >= {"build", "run", "export-ssp", "doctor", "demo", "sweep", "list"}
    for name, subparser in commands.choices.items():
        assert helps[name] and "``" not in helps[name] and not helps[name].endswith("."), name
        assert subparser.description and subparser.description.endswith("."), name
    demo = " ".join(commands.choices["demo"].format_help().split())
    assert all(f" {name}," in demo or f" {name} and" in demo or f"and {name}," in demo for name in DEMO_SCENARIOS)


def test_shell_completion_is_offered_when_argcomplete_is_installed(tmp_path):
    """argcomplete is optional (not a dependency): with it, the shell's request completes subcommands
    and options; without it the command runs as ever (the rest of this file)."""
    pytest.importorskip("argcomplete")
    line = "antislip run --st"
    environment = dict(os.environ, COMP_LINE=line, COMP_POINT=str(len(line)), _ARGCOMPLETE="1", _ARGCOMPLETE_IFS=" ")
    run = subprocess.run(["bash", "-c", f"{shlex.join(ANTISLIP)} 8>&1 9>/dev/null"], capture_output=True, text=True,
                         cwd=tmp_path, env=environment, timeout=120)
    assert run.returncode == 0, run.stderr
    assert set(run.stdout.split()) == {"--stop-time", "--step-size", "--stream"}
