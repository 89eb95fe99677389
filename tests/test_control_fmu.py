"""The AntiSlipController FMU: fmpy validate, fmpy simulate with the shipped input file, the same
numbers as the in-process controller, direct feedthrough, and clear FMI errors."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from fmu_helpers import FMPY, logged_fmu

from antislip_fmu.control import AntiSlipController, ControllerParameters

EXAMPLE_INPUT = Path(__file__).resolve().parents[1] / "fmus" / "AntiSlipController_example_input.csv"
STATE_OUTPUTS = ("J_hat", "B_hat", "M_hat", "theta1_noslip", "theta2_noslip", "theta3_noslip", "tau_c_hat",
                 "lambda_f", "lambda_f_noslip")
FEEDTHROUGH_OUTPUTS = ("u", "tau_f_hat", "F_hat", "v_hat", "slip_hat", "slip_detect")



def test_model_description_contract(controller_fmu):
    md = read_model_description(str(controller_fmu))
    by_name = {v.name: v for v in md.modelVariables}
    assert md.modelName == "AntiSlipController"
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["i", "w", "u_r"]
    for name, unit in {"i": "A", "w": "rad/s", "u_r": "V", "u": "V", "tau_f_hat": "N.m", "v_hat": "m/s",
                       "J_hat": "kg.m2", "B_hat": "N.m.s/rad", "M_hat": "kg", "T": "s", "T1": "s", "T2": "s",
                       "T3": "s", "J0": "kg.m2", "B0": "N.m.s/rad", "M0": "kg", "Kt": "N.m/A", "D": "N.m",
                       "r": "m", "C": "N.s/m", "K_fb": "V.s/m"}.items():
        assert by_name[name].unit == unit, name
    defaults = ControllerParameters()
    for name in ("T", "T1", "T2", "T3", "K_fb", "J0", "B0", "M0", "Kt", "D", "r", "C", "lambda_f0", "mu_f", "P0"):
        assert by_name[name].causality == "parameter"
        assert float(by_name[name].start) == getattr(defaults, name), name
    assert by_name["mode"].start == "adaptive" and by_name["slip_model"].start == "friction_offset"
    assert by_name["K_fb"].variability == "tunable" and by_name["T1"].variability == "fixed"
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps["u"] == ["i", "u_r", "w"]
    assert deps["tau_f_hat"] == ["i", "w"]
    assert deps["J_hat"] == [] and deps["M_hat"] == []
    assert [u.variable.name for u in md.initialUnknowns] == [u.variable.name for u in md.outputs]


def _in_process_like_fmpy(rows):
    """What fmpy records: row 0 after initialisation, row k+1 after the k-th doStep with the inputs
    of sample k still set (fmpy applies the next inputs only before the next step)."""
    ctrl = AntiSlipController()
    records = [ctrl.output(*rows[0]).as_dict()]
    for i, w, u_r in rows[:-1]:
        ctrl.update(i, w, u_r)
        records.append(ctrl.output(i, w, u_r).as_dict())
    return records


@pytest.mark.slow
def test_fmpy_simulate_with_the_example_input_reproduces_the_in_process_controller(controller_fmu, tmp_path):
    out = tmp_path / "out.csv"
    run = subprocess.run(FMPY + ["simulate", str(controller_fmu), "--input-file", str(EXAMPLE_INPUT),
                                 "--stop-time", "1.0", "--output-file", str(out)],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    data = np.genfromtxt(out, delimiter=",", names=True)
    inputs = np.genfromtxt(EXAMPLE_INPUT, delimiter=",", names=True)
    assert len(data) == len(inputs) == 1001
    np.testing.assert_array_equal(data["time"], inputs["time"])
    expected = _in_process_like_fmpy(list(zip(inputs["i"], inputs["w"], inputs["u_r"])))
    for name in STATE_OUTPUTS + FEEDTHROUGH_OUTPUTS:
        np.testing.assert_allclose(data[name], [r[name] for r in expected], rtol=1e-12, atol=1e-15, err_msg=name)
    assert data["J_hat"][0] == 4e-5 and np.ptp(data["theta1_noslip"]) > 0  # it estimated something
    assert data["u"].min() < 0.2  # the feedback acted on the slip of the recorded start


def test_outputs_follow_the_inputs_at_the_same_instant(controller_fmu):
    """Direct feedthrough: changing w changes u before any step, by -K_fb r per rad/s (at rest)."""
    with logged_fmu(controller_fmu) as fmu:
        fmu.initialize({"K_fb": 2.0})
        fmu.set("u_r", 0.3)
        fmu.set("w", 0.0)
        (u0,) = fmu.get("u")
        fmu.set("w", 10.0)
        (u1, v_hat) = fmu.get("u", "v_hat")
        assert u0 == pytest.approx(0.3, abs=1e-12)
        assert u1 == pytest.approx(0.3 - 2.0 * (0.03 * 10.0 - v_hat), rel=1e-12)
        assert u1 < u0
        fmu.fmu.doStep(0.0, 1e-3)  # the step uses the inputs currently set
        fmu.set("w", 10.0)
        assert fmu.get("J_hat") == [4e-5]


@pytest.mark.parametrize("name,value,text", [
    ("T1", -1.0, "T1 = -1.0 must lie in [1e-06, 1] s"),
    ("T2", 0.0, "T2 = 0.0 must lie in [1e-06, 1] s"),
    ("lambda_f0", 1.5, "lambda_f0 = 1.5 must lie in (0, 1]"),
    ("lambda_f0", 0.0, "lambda_f0 = 0.0 must lie in (0, 1]"),
    ("J0", float("nan"), "J0 = nan must be a finite number"),
    ("mode", "manual", "mode = 'manual' is not allowed"),
])
def test_invalid_parameters_give_an_fmi_error_with_a_clear_message(controller_fmu, name, value, text):
    with logged_fmu(controller_fmu) as fmu:
        fmu.fmu.setupExperiment(startTime=0.0)
        with pytest.raises(FMICallException):
            fmu.set(name, value)
        assert any(text in m for m in fmu.messages), fmu.messages


def test_an_invalid_combination_fails_at_the_end_of_initialisation(controller_fmu):
    with logged_fmu(controller_fmu) as fmu:
        fmu.fmu.setupExperiment(startTime=0.0)
        fmu.set("J0", 5e-4)  # above J_max = 4e-4: allowed alone, refused as a set
        fmu.fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            fmu.fmu.exitInitializationMode()
        assert any("J0 = 0.0005 must lie in [J_min, J_max]" in m for m in fmu.messages), fmu.messages


OUTPUT_NAMES = STATE_OUTPUTS + FEEDTHROUGH_OUTPUTS


def _fmu_outputs(fmu):
    return dict(zip(OUTPUT_NAMES, fmu.get(*OUTPUT_NAMES)))


def _reference_outputs(ctrl):
    out = ctrl.outputs()
    return {name: getattr(out, name) for name in OUTPUT_NAMES}


def _set_inputs(fmu, inputs):
    for name, value in zip(("i", "w", "u_r"), inputs):
        fmu.set(name, value)


def test_a_step_short_of_a_period_by_round_off_then_its_remainder_at_the_end(controller_fmu):
    """A host's last steps T (1 - 1e-13) and T 1e-13: one sample, then none (the remainder was an FMI
    error before: not a whole multiple of T)."""
    T, ctrl = 1e-3, AntiSlipController()
    with logged_fmu(controller_fmu) as fmu:
        fmu.initialize()
        _set_inputs(fmu, (0.2, 10.0, 0.3))
        ctrl.set_inputs(0.2, 10.0, 0.3)
        fmu.fmu.doStep(0.0, T * (1 - 1e-13))
        fmu.fmu.doStep(T * (1 - 1e-13), T * 1e-13)
        ctrl.advance()
        assert _fmu_outputs(fmu) == _reference_outputs(ctrl), fmu.messages


def test_omsimulators_summed_clock_runs_to_the_stop_time(controller_fmu):
    """2000 steps of (t + T) - t with t summed (1.9999999999998905 s at the end), then the 1.09e-13 s
    left to 2 s: every sample as with steps of exactly T, and the remainder succeeds (it was an FMI
    error before), holding the outputs."""
    T, ctrl = 1e-3, AntiSlipController()
    inputs = np.genfromtxt(EXAMPLE_INPUT, delimiter=",", names=True)
    with logged_fmu(controller_fmu) as fmu:
        fmu.initialize()
        time = 0.0
        for k in range(2000):
            row = tuple(float(inputs[n][k % len(inputs)]) for n in ("i", "w", "u_r"))
            _set_inputs(fmu, row)
            ctrl.set_inputs(*row)
            fmu.fmu.doStep(time, (time + T) - time)
            ctrl.advance()
            time += T
        assert _fmu_outputs(fmu) == _reference_outputs(ctrl)
        fmu.fmu.doStep(time, 2.0 - time)
        assert _fmu_outputs(fmu) == _reference_outputs(ctrl), fmu.messages


def test_half_steps_hold_the_outputs_until_the_next_sample_instant(controller_fmu):
    """Sampled-data semantics (docs/controller.md): after T/2 the outputs hold and inputs set there wait
    for the instant T; two steps of T/2 end where one of T does. A step of T/2 was an FMI error."""
    T, ctrl = 1e-3, AntiSlipController()
    y0, y_mid = (0.2, 10.0, 0.3), (0.5, 30.0, 0.3)
    with logged_fmu(controller_fmu) as fmu:
        fmu.initialize()
        _set_inputs(fmu, y0)
        ctrl.set_inputs(*y0)
        held = _reference_outputs(ctrl)
        fmu.fmu.doStep(0.0, T / 2)
        _set_inputs(fmu, y_mid)
        assert _fmu_outputs(fmu) == held and fmu.get("w") == [30.0]
        fmu.fmu.doStep(T / 2, T / 2)
        ctrl.advance()  # instant 0's update, with the inputs of instant 0
        ctrl.set_inputs(*y_mid)
        assert _fmu_outputs(fmu) == _reference_outputs(ctrl), fmu.messages
        fmu.fmu.doStep(T, 1.5 * T)  # one sample, then the outputs of instant 2 T held
        ctrl.advance()
        assert _fmu_outputs(fmu) == _reference_outputs(ctrl)


def test_a_step_of_n_periods_runs_n_samples_with_the_inputs_held(controller_fmu):
    inputs = np.genfromtxt(EXAMPLE_INPUT, delimiter=",", names=True)[:400]
    ctrl = AntiSlipController()
    with logged_fmu(controller_fmu) as fmu:
        fmu.initialize()
        for k in range(0, 400, 4):
            i, w, u_r = float(inputs["i"][k]), float(inputs["w"][k]), float(inputs["u_r"][k])
            for name, value in (("i", i), ("w", w), ("u_r", u_r)):
                fmu.set(name, value)
            assert fmu.get("u", "J_hat", "theta1_noslip") == pytest.approx(
                [getattr(ctrl.output(i, w, u_r), n) for n in ("u", "J_hat", "theta1_noslip")], rel=1e-13)
            fmu.fmu.doStep(k * 1e-3, 4e-3)
            for _ in range(4):
                ctrl.update(i, w, u_r)


def test_open_loop_mode_through_the_fmu(controller_fmu):
    result = simulate_fmu(str(controller_fmu), stop_time=0.2, step_size=1e-3, output_interval=1e-3,
                          start_values={"mode": "open_loop", "u_r": 0.25, "w": 5.0, "i": 0.1}, output=["u"])
    np.testing.assert_array_equal(result["u"], 0.25)
