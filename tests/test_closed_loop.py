"""The closed loop through the FMU master: equal to the in-process loop, Jacobi's delay, the paper's claims.

The FMUs are built once per session (``built_fmus`` fixture).
"""

from __future__ import annotations

import dataclasses
import numpy as np
import pytest

from antislip_fmu.control.controller import OUTPUT_NAMES, AntiSlipController
from antislip_fmu.control.parameters import ControllerParameters
from antislip_fmu.running.inprocess import run_closed_loop
from antislip_fmu.physics.plant import Plant, PlantParameters
from antislip_fmu.running.runner import run_scenario
from antislip_fmu.scenario import load_scenario
from antislip_fmu.running.demo import SCENARIO_DIR


def scenario(name: str, **changes):
    """A shipped scenario, loaded, with top-level fields replaced."""
    return dataclasses.replace(load_scenario(SCENARIO_DIR / f"{name}.toml"), **changes)


@pytest.fixture(scope="module")
def adaptive_run(fmu_dir):
    return run_scenario(scenario("paper_adaptive"), fmu_dir=fmu_dir)


@pytest.fixture(scope="module")
def open_loop_run(fmu_dir):
    return run_scenario(scenario("paper_open_loop"), fmu_dir=fmu_dir)


def assert_columns_equal(cosim, reference, atol=1e-12, at_least=15):
    common = [n for n in reference.dtype.names if n in cosim.names and n != "time"]
    assert len(common) >= at_least
    np.testing.assert_array_equal(cosim["time"], reference["time"])
    for name in common:
        a, b = np.asarray(cosim[name]), np.asarray(reference[name])
        scale = max(1.0, float(np.max(np.abs(b))))
        assert np.max(np.abs(a - b)) <= atol * scale, (name, float(np.max(np.abs(a - b))))


@pytest.mark.parametrize("mode", ["adaptive", "open_loop"])
@pytest.mark.slow
def test_gauss_seidel_cosimulation_equals_the_in_process_loop(fmu_dir, mode, adaptive_run, open_loop_run):
    """Item 1: the master adds no error of its own (same model objects, same sampling)."""
    cosim = adaptive_run if mode == "adaptive" else open_loop_run
    reference = run_closed_loop(PlantParameters(), ControllerParameters(mode=mode), 0.3, 2.0, 1e-3)
    assert_columns_equal(cosim, reference)


def jacobi_in_process(stop_time, T=1e-3, u_r=0.3):
    """The loop with Jacobi's semantics: the controller's output at t_k uses the measurement of
    t_{k-1} (its feedthrough path is one sample late), its state update the one of t_k."""
    plant, ctrl = Plant(PlantParameters()), AntiSlipController(ControllerParameters())
    n = int(round(stop_time / T))
    rows = {"time": [], "plant.w": [], "plant.slip": [], **{f"controller.{o}": [] for o in OUTPUT_NAMES}}
    previous = (plant.i, plant.w_meas)
    for k in range(n + 1):
        out = ctrl.output(previous[0], previous[1], u_r)
        rows["time"].append(k * T)
        rows["plant.w"].append(plant.w)
        rows["plant.slip"].append(plant.slip)
        for o in OUTPUT_NAMES:
            rows[f"controller.{o}"].append(getattr(out, o))
        if k < n:
            previous = (plant.i, plant.w_meas)
            ctrl.update(plant.i, plant.w_meas, u_r)
            plant.step(out.u, T, k * T)
    return np.rec.fromarrays([np.array(v) for v in rows.values()], names=list(rows))


def test_jacobi_delays_the_feedthrough_path_by_exactly_one_sample(fmu_dir, adaptive_run):
    cosim = run_scenario(scenario("paper_adaptive", algorithm="jacobi", stop_time=1.0), fmu_dir=fmu_dir)
    assert cosim.metadata.algorithm == "jacobi"
    assert_columns_equal(cosim, jacobi_in_process(1.0))
    # and it is a different trajectory from Gauss-Seidel's
    n = len(cosim)
    assert np.max(np.abs(cosim["controller.u"] - adaptive_run["controller.u"][:n])) > 1e-3


def test_open_loop_slip_is_not_controlled(open_loop_run):
    """Claim 1 (Figs. 6-7): peak slip above 0.3 during the acceleration."""
    slip = open_loop_run["plant.slip"]
    assert np.max(slip) > 0.3
    assert np.max(slip[open_loop_run["time"] >= 0.1]) > 0.3  # and not only at the start


def test_adaptive_control_keeps_the_slip_small_from_0_1_s(adaptive_run):
    """Claim 2 (Figs. 10-11): slip at most 0.1 from 0.1 s on."""
    late = adaptive_run["time"] >= 0.1
    assert np.max(np.abs(adaptive_run["plant.slip"][late])) <= 0.1


def test_vehicle_speed_estimate_tracks_the_vehicle_speed(adaptive_run):
    """Claim 3 (Fig. 10): |v_hat - v| <= 0.05 m/s from 0.1 s on and within 5 % from 0.5 s on."""
    t, v, v_hat = adaptive_run["time"], adaptive_run["plant.v"], adaptive_run["controller.v_hat"]
    error = np.abs(v_hat - v)
    assert np.max(error[t >= 0.1]) <= 0.05
    assert np.max(error[t >= 0.5] / v[t >= 0.5]) <= 0.05


def test_observer_estimate_follows_the_disturbance(adaptive_run):
    """Claim 3 (Fig. 9): tau_f_hat follows tau_f (the observer is a first-order lag T2 = 10 ms)."""
    t, tau, tau_hat = adaptive_run["time"], adaptive_run["plant.tau_f"], adaptive_run["controller.tau_f_hat"]
    late = t >= 0.1
    rms_error = np.sqrt(np.mean((tau_hat[late] - tau[late]) ** 2))
    assert rms_error <= 0.05 * np.sqrt(np.mean(tau[late] ** 2))
    assert np.corrcoef(tau_hat[late], tau[late])[0, 1] > 0.9
