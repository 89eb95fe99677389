"""The closed loop plant + controller in one process, without FMI (the reference for the FMU master).

At each communication point ``t_k = k T`` (k = 0 .. N, ``N = round(stop_time / T)``):

1. read the plant outputs at ``t_k``;
2. ``out = controller.output(i, w_meas, u_r(t_k))`` (the controller sees this sample's measurement:
   Gauss-Seidel order plant -> controller, no computation delay);
3. record the plant outputs and the controller outputs of ``t_k``;
4. unless k = N: ``controller.update(...)`` with the same inputs, then ``plant.step(out.u, T)``.

The result is a numpy structured array with a ``time`` column and ``plant.<name>`` /
``controller.<name>`` columns (the convention of the project's result files).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Sequence

import numpy as np

from .control.controller import OUTPUT_NAMES, AntiSlipController
from .control.parameters import ControllerParameters
from .physics.plant import Plant, PlantParameters

#: Plant outputs recorded by :func:`run_closed_loop`.
PLANT_OUTPUTS = ("e_i", "i", "w", "w_meas", "v", "v_w", "slip", "mu", "F", "tau_f", "x", "mu_peak")


def result_dtype() -> np.dtype:
    """dtype of the structured array returned by :func:`run_closed_loop`."""
    names = ["time"] + [f"plant.{n}" for n in PLANT_OUTPUTS] + ["controller.u_r"]
    names += [f"controller.{n}" for n in OUTPUT_NAMES]
    return np.dtype([(n, np.float64) for n in names])


def run_closed_loop(plant_params: PlantParameters | None, controller_params: ControllerParameters | None,
                    u_r_of_t: Callable[[float], float] | float, stop_time: float, T: float | None = None,
                    *, plant: Plant | None = None, controller: AntiSlipController | None = None,
                    road: Sequence = ()) -> np.ndarray:
    """Simulate the closed loop in-process and return every communication point.

    Args:
        plant_params: plant parameters (ignored when ``plant`` is given).
        controller_params: controller parameters (ignored when ``controller`` is given).
        u_r_of_t: command [V] as a function of time [s], or a constant.
        stop_time: end time [s]; the loop runs ``N = round(stop_time / T)`` periods.
        T: communication step = controller sampling period [s] (default: the controller's ``T``).
        plant, controller: existing objects to continue from their current state instead of fresh ones
            (time in the result then starts at 0 again; the objects are not reset).
        road: surface changes, each applied once, in order: objects with ``surface`` and ``at_time`` [s]
            or ``at_distance`` [m] (the scenario's road). As in the FMU master, a change at a time
            applies before the outputs of that point are read; a change at a distance fires on the
            recorded ``x`` of a point and acts from the step after it.

    Returns:
        structured array of ``N + 1`` rows, dtype :func:`result_dtype`.

    Raises:
        ValueError: ``T`` differs from the controller's sampling period, or the times are not positive.
    """
    ctrl = controller if controller is not None else AntiSlipController(controller_params or ControllerParameters())
    # a copy: road changes set the plant's surface, and must not change the caller's parameters
    plant = plant if plant is not None else Plant(dataclasses.replace(plant_params or PlantParameters()))
    T = ctrl.params.T if T is None else T
    if not (T > 0.0 and math.isfinite(T)):
        raise ValueError(f"communication step T = {T!r} must be a positive number")
    if abs(T - ctrl.params.T) > 1e-12 * T:
        raise ValueError(f"communication step T = {T!r} s differs from the controller's sampling period "
                         f"T = {ctrl.params.T!r} s")
    if not (stop_time > 0.0 and math.isfinite(stop_time)):
        raise ValueError(f"stop_time = {stop_time!r} must be a positive number")
    n = int(round(stop_time / T))
    command = u_r_of_t if callable(u_r_of_t) else (lambda _t, c=float(u_r_of_t): c)
    rows = np.zeros(n + 1, dtype=result_dtype())
    plant_cols = [rows[f"plant.{name}"] for name in PLANT_OUTPUTS]
    ctrl_cols = [rows[f"controller.{name}"] for name in OUTPUT_NAMES]
    time_col, ur_col = rows["time"], rows["controller.u_r"]
    timed = [c for c in road if getattr(c, "at_time", None) is not None]
    by_distance = [c for c in road if getattr(c, "at_time", None) is None]
    for k in range(n + 1):
        t = k * T
        while timed and t >= timed[0].at_time - 1e-9 * T:
            plant.set_parameter("surface", timed.pop(0).surface)
        u_r = float(command(t))
        out = ctrl.output(plant.i, plant.w_meas, u_r)
        time_col[k] = t
        ur_col[k] = u_r
        for col, name in zip(plant_cols, PLANT_OUTPUTS):
            col[k] = getattr(plant, name)
        for col, name in zip(ctrl_cols, OUTPUT_NAMES):
            col[k] = getattr(out, name)
        while by_distance and plant.x >= by_distance[0].at_distance:
            plant.set_parameter("surface", by_distance.pop(0).surface)
        if k < n:
            ctrl.update(plant.i, plant.w_meas, u_r)
            plant.step(out.u, T)
    return rows


def pulse(amplitude: float = 0.3, start: float = 0.0, duration: float = math.inf) -> Callable[[float], float]:
    """The paper's command: ``amplitude`` [V] from ``start`` [s] for ``duration`` [s], else 0."""
    def u_r(t: float) -> float:
        return amplitude if start <= t < start + duration else 0.0
    return u_r


def pulse_train(amplitude: float, period: float, on_time: float) -> Callable[[float], float]:
    """Repeated pulses: ``amplitude`` [V] during the first ``on_time`` [s] of every ``period`` [s]."""
    if not (0.0 < on_time <= period):
        raise ValueError(f"pulse train needs 0 < on_time <= period, got on_time={on_time!r}, period={period!r}")

    def u_r(t: float) -> float:
        return amplitude if (t - period * math.floor(t / period + 1e-12)) < on_time - 1e-12 else 0.0
    return u_r
