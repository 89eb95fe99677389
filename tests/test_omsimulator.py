"""The exported SSP in OpenModelica's OMSimulator: its Python API and its executable.

OMSimulator's build for this machine is ``shared/tools/omsimulator`` beside the checkout (or
``$ANTISLIP_OMSIMULATOR``); under ``CI=true`` a missing build fails (``native_hosts.require``).
OMSimulator passes each output on to the inputs in the order of the connections' dependencies (the
plant's outputs first, then the controller's command): the coupling of the project's Gauss-Seidel
run, plant first, which is the run compared with. Both integrate the plant at its ``rtol = 1e-7``
(OMSimulator passes 1e-4 through fmi2SetupExperiment, which the plant does not loosen to). Its
clock sums the steps: 2000 steps of 1 ms end at 1.9999999999998905 s and a last step of 1.09e-13 s
reaches the stop time, which the controller absorbs (docs/controller.md).
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from antislip_fmu import hosts
from antislip_fmu.files.locations import SCENARIO_DIR
from antislip_fmu.running.runner import run_scenario
from antislip_fmu.running.ssp import export_ssp
from native_hosts import require

H, STEPS, STOP = 1e-3, 2000, 2.0
#: The Python API (full precision) against the project's Gauss-Seidel run, relative to max |reference|
#: of each signal (measured: 3.3e-13 for the plant's outputs, 3.7e-13 for u).
API_RTOL = 1e-11
#: The executable's CSV holds 12 significant digits: relative rounding of 5e-13 of each value, and a
#: little (measured: 2.2e-12 relative to max |reference|).
CLI_RTOL = 1e-10
#: OMSimulator's summed clock against k h [s] (its time after 2000 steps is 1.1e-13 s short of 2 s).
CLOCK_ATOL = 1e-12


@pytest.fixture(scope="module")
def omsimulator():
    try:
        return hosts.omsimulator_home()
    except hosts.HostUnavailable as missing:
        require(False, str(missing))


def _scenario(name: str) -> dict:
    with open(SCENARIO_DIR / f"{name}.toml", "rb") as handle:
        scenario = tomllib.load(handle)
    assert scenario["scenario"].get("algorithm", "gauss-seidel") == "gauss-seidel"
    return scenario


@pytest.fixture(scope="module")
def runs(fmu_dir, tmp_path_factory):
    """name -> (the exported SSP, the project's Gauss-Seidel trajectory) of paper_adaptive and traction_snow."""
    folder = tmp_path_factory.mktemp("omsimulator_ssp")
    made = {}
    for name in ("paper_adaptive", "traction_snow"):
        export = export_ssp(SCENARIO_DIR / f"{name}.toml", folder / f"{name}.ssp", fmu_dir=fmu_dir)
        assert export.not_expressed == []
        made[name] = export.path, hosts.project_trajectory(run_scenario(_scenario(name), fmu_dir=fmu_dir))
    return made


def _host(run):
    try:
        return run()
    except hosts.HostUnavailable as missing:
        require(False, str(missing))


def _assert_close(data, reference, names, rtol, rows=slice(None)):
    for name in names:
        scale = np.max(np.abs(reference[name]))
        np.testing.assert_allclose(data[name][rows], reference[name][rows], rtol=0, atol=rtol * scale,
                                   err_msg=name)


def _assert_ran_to_the_stop_time(data, reference, full_precision=True):
    """STEPS + 1 points on OMSimulator's clock, then its remainder step to the stop time (in the
    executable's 12-digit CSV, the point before it also reads 2 s)."""
    assert len(data) == STEPS + 2
    np.testing.assert_allclose(data["time"][:-1], reference["time"], rtol=0, atol=CLOCK_ATOL)
    assert data["time"][-1] == STOP and (data["time"][-2] < STOP or not full_precision)


@pytest.mark.parametrize("name", ["paper_adaptive", "traction_snow"])
@pytest.mark.slow
def test_the_python_api_runs_the_ssp_like_the_projects_gauss_seidel_run(omsimulator, runs, tmp_path, name):
    """``SSP(path).instantiate()``, ``stepUntil`` on its own clock and to the stop time. traction_snow
    shows the String parameter ``mode`` applied (the host script sets it after instantiate(), which
    drops it)."""
    ssp, reference = runs[name]
    run = _host(lambda: hosts.run_omsimulator_api(ssp, STEPS, H, STOP, tmp_path))
    _assert_ran_to_the_stop_time(run.data, reference)
    _assert_close(run.data, reference, (*hosts.PLANT_OUTPUTS, "controller_u"), API_RTOL, slice(0, STEPS + 1))
    # the plant's input as it reports it after initialize(): with mode set after instantiate(), the
    # value from the start mode (adaptive); the plant's first step runs with the controller's output
    _assert_close(run.data, reference, ("u",), API_RTOL, slice(1, STEPS + 1))
    # the remainder step of 1.09e-13 s leaves the plant where it was (w changes by less than 1e-9)
    assert abs(run.data["w"][-1] - run.data["w"][-2]) < 1e-9 * np.max(np.abs(reference["w"]))


@pytest.mark.parametrize("hide_python", [False, True], ids=["bare environment", "every Python hidden"])
@pytest.mark.slow
def test_the_executable_runs_the_ssp_from_a_bare_environment(omsimulator, runs, tmp_path, hide_python):
    """``env -i PATH=/usr/bin:/bin HOME=... OMSimulator --stopTime=2 --resultFile=... paper_adaptive.ssp``:
    the SSP alone (its mode, adaptive, is the controller's start value); also with every Python
    installation of the machine hidden (a private mount namespace): the FMUs start the Python they
    carry."""
    ssp, reference = runs["paper_adaptive"]
    run = _host(lambda: hosts.run_omsimulator_cli(ssp, STOP, tmp_path, strings=False, hide_python=hide_python))
    _assert_ran_to_the_stop_time(run.data, reference, full_precision=False)
    _assert_close(run.data, reference, (*hosts.PLANT_OUTPUTS, "u", "controller_u"), CLI_RTOL, slice(0, STEPS + 1))


@pytest.mark.slow
def test_the_executable_applies_a_string_parameter_only_through_the_lua_script(omsimulator, runs, tmp_path):
    """On the SSP alone the executable cannot set ``mode = traction`` (it logs the String as an
    unknown parameter type and runs the start value, adaptive); through :func:`hosts.omsimulator_lua`
    (``oms_setString`` after ``oms_instantiate``) it runs the scenario."""
    ssp, reference = runs["traction_snow"]
    for folder in ("alone", "lua"):
        (tmp_path / folder).mkdir()
    alone = _host(lambda: hosts.run_omsimulator_cli(ssp, STOP, tmp_path / "alone", strings=False))
    assert "Unknown ParameterBinding-type" in alone.log
    assert hosts.max_relative_difference(alone.data[:STEPS + 1], reference) > 0.1
    run = _host(lambda: hosts.run_omsimulator_cli(ssp, STOP, tmp_path / "lua"))
    _assert_ran_to_the_stop_time(run.data, reference, full_precision=False)
    _assert_close(run.data, reference, (*hosts.PLANT_OUTPUTS, "controller_u"), CLI_RTOL, slice(0, STEPS + 1))
    _assert_close(run.data, reference, ("u",), CLI_RTOL, slice(1, STEPS + 1))  # t = 0: as in the API


def test_the_lua_script_sets_every_string_value_of_the_parameter_set(runs):
    ssp, _reference = runs["traction_snow"]
    assert hosts.ssp_string_parameters(ssp) == ("traction_snow", [("controller", "mode", "traction")])
    script = hosts.omsimulator_lua(ssp, STOP, "result.csv")
    assert script.index("oms_instantiate") < script.index(
        'oms_setString(model .. ".traction_snow.controller.mode", "traction")') < script.index("oms_initialize")
