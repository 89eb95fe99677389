"""The antislip command line, run as a real subprocess: bad scenarios, a run's files, the demo."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from processes import ANTISLIP, ROOT


GOOD = """
[scenario]
stop_time = 0.05
step_size = 1e-3
[command]
type = "step"
amplitude = 0.3
"""


def antislip(*args, cwd=None, timeout=600):
    return subprocess.run(ANTISLIP + [str(a) for a in args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd or ROOT)


@pytest.mark.parametrize("change, field, text", [
    ("[scenario]\nstop_time = 0.05\nstep_size = 1e-3\nspeed = 3\n", "scenario.speed", "unknown field"),
    ("[scenario]\nstop_time = '1'\nstep_size = 1e-3\n", "scenario.stop_time", "must be a number"),
    ("[scenario]\nstop_time = -1.0\nstep_size = 1e-3\n", "scenario.stop_time", "must be > 0"),
    (GOOD + "[plant]\nsurface = 'gravel'\n", "plant.surface", "is not allowed; allowed values"),
    (GOOD + "[[connections]]\nfrom = 'plant.w'\nto = 'controller.omega'\n", "connections[0].to",
     "'controller.omega' is not an input of controller; inputs of controller: i, w, u_r"),
    (GOOD + "[[connections]]\nfrom = 'plant.wheel'\nto = 'controller.w'\n", "connections[0].from",
     "'plant.wheel' is not an output of plant"),
    (GOOD + "[output]\nvariables = ['plant.sllip']\n", "output.variables[0]",
     "'plant.sllip' is not an output of plant (did you mean 'slip'?)"),
])
def test_bad_scenarios_exit_2_with_one_clear_message(tmp_path, built_fmus, change, field, text):
    if change.startswith("[scenario]"):
        change += "[command]\ntype = 'step'\namplitude = 0.3\n"
    path = tmp_path / "bad.toml"
    path.write_text(change)
    out = tmp_path / "out"
    run = antislip("run", path, "-o", out, "--fmu-dir", built_fmus["AntiSlipPlant"].parent)
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr
    message = run.stderr.strip()
    assert len(message.splitlines()) == 1, message
    assert str(path) in message and field in message and text in message, message
    assert not out.exists() or not any(out.iterdir())  # nothing half-written


def test_missing_scenario_file_exits_2(tmp_path):
    run = antislip("run", tmp_path / "nope.toml", "-o", tmp_path / "out")
    assert run.returncode == 2
    assert "nope.toml: no such scenario file" in run.stderr and "Traceback" not in run.stderr


def test_run_writes_result_metrics_and_figures(tmp_path, built_fmus):
    path = tmp_path / "short.toml"
    path.write_text(GOOD + "[controller]\nmode = 'adaptive'\n")
    out = tmp_path / "out"
    run = antislip("run", path, "-o", out, "--fmu-dir", built_fmus["AntiSlipPlant"].parent)
    assert run.returncode == 0, run.stderr
    header = (out / "result.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time"
    assert all(h.startswith(("plant.", "controller.")) for h in header[1:])
    assert {"plant.w", "plant.slip", "controller.u", "controller.v_hat", "controller.u_r"} <= set(header)
    data = np.genfromtxt(out / "result.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(data["time"], np.arange(51) * 1e-3)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["metadata"]["algorithm"] == "gauss-seidel" and metrics["metadata"]["complete"]
    assert set(metrics) == {"metrics", "metadata"}  # each fact once: no second scenario name or version key
    assert {"fmpy_version", "master_version"} <= set(metrics["metadata"])
    assert not {"fmpy", "antislip_fmu"} & set(metrics["metadata"])
    assert metrics["metrics"]["distance"] > 0
    for stem in ("speeds", "slip", "voltages", "torque", "disturbance", "estimates", "overview"):
        assert (out / f"{stem}.png").stat().st_size > 10_000


def test_demo_writes_the_comparison_and_prints_the_metrics_table(tmp_path, built_fmus):
    """Item 5: ``antislip demo`` runs the paper's two scenarios and writes readable figures."""
    out = tmp_path / "demo"
    run = antislip("demo", "-o", out, "--fmu-dir", built_fmus["AntiSlipPlant"].parent)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[0].split()[:3] == ["scenario", "peak", "slip"]
    rows = {line.split()[0]: line.split() for line in lines[2:5]}
    assert set(rows) == {"paper_open_loop", "paper_adaptive", "traction_snow"}
    assert float(rows["traction_snow"][6]) >= 97.0  # traction mode: distance vs the limit [%]
    assert float(rows["paper_open_loop"][1]) > 0.3  # open loop: the wheel slips
    assert float(rows["paper_adaptive"][2]) <= 0.1  # adaptive: slip after 0.1 s stays small
    assert (out / "comparison.png").stat().st_size > 50_000
    for name in ("paper_open_loop", "paper_adaptive"):
        assert (out / name / "result.csv").exists() and (out / name / "overview.png").exists()


def test_an_incomplete_result_is_not_written_as_a_result(tmp_path):
    """A failed run leaves result.incomplete.csv and metadata.json, never result.csv or metrics."""
    from antislip_fmu.cosim import Result, ResultMetadata
    from antislip_fmu.running.runner import write_run
    from antislip_fmu.scenario import load_scenario

    data = np.zeros(3, dtype=[("time", float), ("plant.w", float)])
    data["time"] = [0.0, 1e-3, 2e-3]
    metadata = ResultMetadata("gauss-seidel", ("plant", "controller"), 1e-3, 0.0, 0.01, 10, complete=False,
                              error="plant: fmi2DoStep failed at t = 0.002 s")
    result = Result(data, metadata)
    result.scenario = load_scenario({"scenario": {"stop_time": 0.01, "step_size": 1e-3},
                                     "command": {"type": "step", "amplitude": 0.3}})
    written = write_run(result, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metadata.json", "result.incomplete.csv"]
    assert {p.name for p in written} == {"metadata.json", "result.incomplete.csv"}
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["complete"] is False and "fmi2DoStep failed" in meta["error"]
