"""The AntiSlipPlant FMU: validity, standalone run, accuracy, errors, instances, reset, memory ."""

from __future__ import annotations

import gc
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from fmu_helpers import FMPY, logged_fmu
from reference import driven_reference, open_loop_reference




def test_model_description_declares_units_start_values_and_structure(plant_fmu):
    md = read_model_description(str(plant_fmu))
    by_name = {v.name: v for v in md.modelVariables}
    assert md.modelName == "AntiSlipPlant"
    assert md.coSimulation is not None
    expected_units = {"u": "V", "i": "A", "w": "rad/s", "v": "m/s", "F": "N", "tau_f": "N.m", "J": "kg.m2",
                      "M": "kg", "r": "m", "L": "H", "R": "Ohm", "Ke": "V.s/rad", "Kt": "N.m/A", "Ta": "s"}
    for name, unit in expected_units.items():
        assert by_name[name].unit == unit, name
    assert {u.name for u in md.unitDefinitions} >= set(expected_units.values())
    table_1 = {"J": 4.00e-5, "M": 0.06, "r": 0.03, "B": 2.48e-5, "D": 7.84e-3, "L": 6.0e-3, "R": 4.5,
               "Ke": 0.07162, "Kt": 0.07154, "KiRi": 1.0, "K1": 60.0, "Ta": 0.01, "N": 0.7, "C": 0.0}
    for name, value in table_1.items():
        assert by_name[name].causality == "parameter"
        assert float(by_name[name].start) == value, name
    assert by_name["surface"].start == "paper_snow"
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert {v.name for v in outputs} >= {"i", "w", "w_meas", "v", "v_w", "slip", "mu", "F", "tau_f"}
    assert [u.variable.name for u in md.outputs] == [v.name for v in outputs]
    assert all(u.dependencies == [] for u in md.outputs)  # no direct feedthrough from u
    assert [u.variable.name for u in md.initialUnknowns] == [v.name for v in outputs]
    assert float(md.defaultExperiment.stopTime) == 2.0 and float(md.defaultExperiment.stepSize) == 1e-3


@pytest.mark.slow
def test_fmpy_simulate_with_no_options_spins_the_wheel_up(plant_fmu, tmp_path):
    out = tmp_path / "out.csv"
    run = subprocess.run(FMPY + ["simulate", str(plant_fmu), "--output-file", str(out)],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data["time"][-1] == pytest.approx(2.0)
    assert data["w"][-1] > 50.0  # rad/s: the wheel spun up
    assert data["v"][-1] > 1.0  # m/s: and pulled the body along
    assert np.max(data["slip"]) > 0.3  # open loop on snow: the wheel slips
    assert np.all(np.isfinite(data["w_meas"]))


@pytest.mark.parametrize("step", [1e-3])
@pytest.mark.slow
def test_fmu_matches_reference_integration(plant_fmu, step):
    """w, v, slip of the FMU vs. solve_ivp(DOP853, rtol 1e-11) within 1e-4.

    Error measure: max |FMU - reference| over the run divided by max |reference|.
    """
    n = int(round(2.0 / step))
    result = simulate_fmu(str(plant_fmu), stop_time=2.0, step_size=step, output_interval=step,
                          output=["w", "v", "slip"], start_values={"u": 0.3})
    assert len(result) == n + 1
    ref = open_loop_reference(0.3, 2.0, result["time"])
    for name in ("w", "v", "slip"):
        error = np.max(np.abs(result[name] - ref[name])) / np.max(np.abs(ref[name]))
        assert error < 1e-4, (name, error)



@pytest.mark.slow
def test_fmu_in_the_closed_loop_matches_reference_integration(fmu_dir):
    """The plant FMU in the adaptive closed loop (2 s, Gauss-Seidel through the master): w, v, slip and
    i vs. solve_ivp(DOP853, rtol 1e-11) driven by the same commands u_k, within 1e-4 (max error over
    the run / max |reference|). The command changes every step, so the amplifier's transient is
    excited at every step: this is where the internal step control is tested hardest."""
    from antislip_fmu.running.demo import SCENARIO_DIR
    from antislip_fmu.running.runner import run_scenario

    result = run_scenario(SCENARIO_DIR / "paper_adaptive.toml", fmu_dir=fmu_dir)
    ref = driven_reference(result["controller.u"][:-1], result.metadata.step_size)
    for name in ("w", "v", "slip", "i"):
        error = np.max(np.abs(result[f"plant.{name}"] - ref[name])) / np.max(np.abs(ref[name]))
        assert error < 1e-4, (name, error)

@pytest.mark.slow
def test_invalid_parameters_give_an_fmi_error_with_a_clear_message(plant_fmu):
    for name, value, text in [("M", -1.0, "M = -1.0 must be > 0"), ("r", 0.0, "r = 0.0 must be > 0"),
                              ("L", -0.006, "L = -0.006 must be > 0"), ("J", float("nan"), "J = nan must be a finite"),
                              ("surface", "mud", "surface = 'mud' is not allowed")]:
        with logged_fmu(plant_fmu) as fmu:
            fmu.fmu.setupExperiment(startTime=0.0)
            with pytest.raises(FMICallException):  # PythonFMU maps a Python exception to fmi2Fatal
                fmu.set(name, value)
            assert any(text in m for m in fmu.messages), fmu.messages


def test_nan_input_is_an_error_not_a_nan_output(plant_fmu):
    """A NaN input is refused when set (not at the next step); the input keeps its value."""
    with logged_fmu(plant_fmu) as fmu:
        fmu.initialize()
        with pytest.raises(FMICallException):
            fmu.set("u", float("nan"))
        assert any("plant input u = nan V must be finite and in [-1000, 1000] V" in m for m in fmu.messages)
        assert fmu.get("u") == [0.3]
        fmu.fmu.doStep(0.0, 1e-3)


def _run(fmu, n, u=0.3):
    values = []
    for k in range(n):
        fmu.set("u", u)
        fmu.fmu.doStep(k * 1e-3, 1e-3)
        values.append(fmu.get("w", "w_meas", "v"))
    return np.array(values)


def _in_process(n, rtol, u=0.3):
    from antislip_fmu.physics.plant import Plant, PlantParameters

    plant, values = Plant(PlantParameters(rtol=rtol)), []
    for k in range(n):
        plant.step(u, 1e-3, k * 1e-3)
        values.append([plant.w, plant.w_meas, plant.v])
    return np.array(values)


@pytest.mark.parametrize("host_tolerance,rtol,integrated_at", [
    (None, None, 1e-7),
    (1e-4, None, 1e-7),  # OMSimulator's default: looser than rtol, so rtol (it set 1e-4 before)
    (0.0, None, 1e-7),  # OMSimulator's Lua API with no tolerance set: none
    (1e-9, None, 1e-9),  # a tighter one applies
    (1e-4, 1e-5, 1e-5),  # rtol set as a start value: the tighter of the two, in either order
    (1e-6, 1e-5, 1e-6),
])
def test_a_host_tolerance_tightens_the_integration_but_never_loosens_it(plant_fmu, host_tolerance, rtol,
                                                                        integrated_at):
    """The FMU's w, w_meas, v over 300 steps equal the in-process plant at min(rtol, host tolerance),
    bit for bit."""
    with logged_fmu(plant_fmu) as fmu:
        fmu.fmu.setupExperiment(tolerance=host_tolerance, startTime=0.0)
        if rtol is not None:
            fmu.set("rtol", rtol)
        fmu.fmu.enterInitializationMode()
        fmu.fmu.exitInitializationMode()
        np.testing.assert_array_equal(_run(fmu, 300), _in_process(300, integrated_at))
    assert not np.array_equal(_in_process(300, 1e-7), _in_process(300, 1e-4))  # the test can tell them apart


@pytest.mark.slow
def test_instances_are_independent_and_reset_restores_the_initial_state(plant_fmu):
    unzipdir = extract(str(plant_fmu))
    try:
        with logged_fmu(plant_fmu, "alone", unzipdir) as alone:
            alone.initialize({"M": 0.09})
            reference_heavy = _run(alone, 300)
        with logged_fmu(plant_fmu, "a", unzipdir) as a, logged_fmu(plant_fmu, "b", unzipdir) as b:
            a.initialize({"M": 0.09})
            b.initialize({"M": 0.06, "noise_seed": 5})
            heavy, light = [], []
            for k in range(300):  # interleaved stepping
                a.set("u", 0.3)
                b.set("u", 0.3)
                a.fmu.doStep(k * 1e-3, 1e-3)
                b.fmu.doStep(k * 1e-3, 1e-3)
                heavy.append(a.get("w", "w_meas", "v"))
                light.append(b.get("w", "w_meas", "v"))
            np.testing.assert_array_equal(np.array(heavy), reference_heavy)
            assert not np.allclose(np.array(light), reference_heavy)
            a.fmu.reset()
            a.initialize({"M": 0.09})
            np.testing.assert_array_equal(_run(a, 300), reference_heavy)
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="needs Linux /proc to read the RSS")
@pytest.mark.slow
def test_hundred_instantiate_simulate_free_cycles_do_not_grow_memory(plant_fmu):
    unzipdir = extract(str(plant_fmu))
    try:
        def cycle():
            with logged_fmu(plant_fmu, "cycle", unzipdir) as fmu:
                fmu.initialize()
                _run(fmu, 50)
                fmu.fmu.terminate()

        for _ in range(100):  # warm up: imports, allocator pools (about 150 cycles until the object count is flat)
            cycle()
        gc.collect()  # retained memory only: each freed instance leaves its modules as cyclic garbage
        before = _rss_bytes()
        for _ in range(100):
            cycle()
        gc.collect()
        growth = _rss_bytes() - before
        assert growth < 4 * 2**20, f"RSS grew by {growth / 2**20:.1f} MiB over 100 cycles"
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)


CRASH_SCRIPT = r"""
import gc, sys
sys.path.insert(0, sys.argv[2])
from fmpy import extract
from fmu_helpers import FMPY, logged_fmu
path = sys.argv[1]
unzipdir = extract(path)
for k in range(30):  # each failing call raises a Python exception inside the FMU
    with logged_fmu(path, "bad", unzipdir) as fmu:
        fmu.fmu.setupExperiment(startTime=0.0)
        try:
            fmu.set("M", -1.0)
        except Exception:
            pass
for k in range(150):
    with logged_fmu(path, "good", unzipdir) as fmu:
        fmu.initialize()
        for j in range(20):
            fmu.fmu.doStep(j * 1e-3, 1e-3)
        fmu.fmu.terminate()
    gc.collect()
print("survived")
"""


@pytest.mark.slow
def test_fmu_errors_do_not_corrupt_the_host_interpreter(plant_fmu, tmp_path):
    """Regression: PythonFMU 0.7.0 over-releases objects on every Python exception (see
    ``antislip_fmu.export.adapters.fmu_adapter``); without the guard this run segfaults."""
    script = tmp_path / "errors_then_runs.py"
    script.write_text(CRASH_SCRIPT)
    run = subprocess.run([sys.executable, str(script), str(plant_fmu), str(Path(__file__).parent)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, f"exit code {run.returncode}\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}"
    assert "survived" in run.stdout


BUILD_AFTER_RUN = r"""
import sys, tempfile, zipfile
if sys.argv[2] == "build-first":
    import antislip_fmu.export.build
path_before = list(sys.path)
from fmpy import simulate_fmu
simulate_fmu(sys.argv[1], stop_time=0.01)
assert sys.path == path_before, "running an FMU changed sys.path"
from antislip_fmu.export.build import build_all
paths = build_all(dest_dir=tempfile.mkdtemp())
print("binaries:", [n for n in zipfile.ZipFile(paths[0]).namelist() if n.startswith("binaries/linux64")])
"""


@pytest.mark.parametrize("order", ["build-first", "run-first"])
@pytest.mark.slow
def test_running_an_fmu_in_process_changes_nothing_a_later_build_sees(plant_fmu, tmp_path, order):
    """An FMU run in-process leaves sys.path as it was, so a build afterwards (or before) in the same
    process finds the project's own packages and writes a complete FMU."""
    script = tmp_path / "build_after_run.py"
    script.write_text(BUILD_AFTER_RUN)
    run = subprocess.run([sys.executable, str(script), str(plant_fmu), order], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    binaries = "'binaries/linux64/AntiSlipPlant.so', 'binaries/linux64/AntiSlipPlant/layer.so', " \
               "'binaries/linux64/AntiSlipPlant/runtime.so'"
    assert f"binaries: [{binaries}, " in run.stdout and "libpython" in run.stdout, run.stdout
