"""The closed loop plant + controller in one process, without FMI (the reference for the FMU master).

At each communication point ``t_k = k T`` (k = 0 .. N, ``N = round(stop_time / T)``):

1. read the plant outputs at ``t_k``;
2. ``out = controller.output(i, w_meas, u_r(t_k))`` (the controller sees this sample's measurement:
   Gauss-Seidel order plant -> controller, no computation delay);
3. record the plant outputs and the controller outputs of ``t_k``;
4. unless k = N: ``controller.update(...)`` with the same inputs, then ``plant.step(out.u, T)``.

The result is the same :class:`~antislip_fmu.cosim.Result` type as a co-simulated run: a
structured array with a ``time`` column and ``plant.<name>`` / ``controller.<name>`` columns (every
output the FMUs declare, and the command ``controller.u_r``) and its metadata (Gauss-Seidel, order
plant then controller).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Sequence

import numpy as np

from . import __version__
from .control.controller import OUTPUT_NAMES, AntiSlipController
from .control.parameters import ControllerParameters
from .cosim.recording import Recorder, Result, ResultMetadata
from .physics.plant import PLANT_OUTPUTS, Plant, PlantParameters
from .timegrid import TIME_TOLERANCE

#: Plant outputs recorded by :func:`run_closed_loop` (the FMU's outputs).
PLANT_NAMES = tuple(name for name, _unit, _text in PLANT_OUTPUTS)

#: Recorded columns after ``time``.
COLUMNS = tuple(f"plant.{n}" for n in PLANT_NAMES) + ("controller.u_r",) + tuple(f"controller.{n}" for n in OUTPUT_NAMES)


def run_closed_loop(plant_params: PlantParameters | None, controller_params: ControllerParameters | None,
                    u_r_of_t: Callable[[float], float] | float, stop_time: float, T: float | None = None,
                    *, plant: Plant | None = None, controller: AntiSlipController | None = None,
                    road: Sequence = ()) -> Result:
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
        the :class:`~antislip_fmu.cosim.Result` of ``N + 1`` rows (columns :data:`COLUMNS`).

    Raises:
        ValueError: ``T`` differs from the controller's sampling period, or the times are not positive.
    """
    ctrl = controller if controller is not None else AntiSlipController(controller_params or ControllerParameters())
    # a copy: road changes set the plant's surface, and must not change the caller's parameters
    plant = plant if plant is not None else Plant(dataclasses.replace(plant_params or PlantParameters()))
    T = ctrl.params.T if T is None else T
    if not (T > 0.0 and math.isfinite(T)):
        raise ValueError(f"communication step T = {T!r} must be a positive number")
    if ctrl.params.samples_per_step(T) != 1:
        raise ValueError(f"communication step T = {T!r} s differs from the controller's sampling period "
                         f"T = {ctrl.params.T!r} s")
    if not (stop_time > 0.0 and math.isfinite(stop_time)):
        raise ValueError(f"stop_time = {stop_time!r} must be a positive number")
    n = int(round(stop_time / T))
    command = u_r_of_t if callable(u_r_of_t) else (lambda _t, c=float(u_r_of_t): c)
    started = time.perf_counter()
    recorder = Recorder(COLUMNS, np.arange(n + 1) * T)
    rows = recorder.buffer
    timed = [c for c in road if getattr(c, "at_time", None) is not None]
    by_distance = [c for c in road if getattr(c, "at_time", None) is None]
    for k in range(n + 1):
        t = k * T
        while timed and t >= timed[0].at_time - TIME_TOLERANCE * T:
            plant.set_parameter("surface", timed.pop(0).surface)
        u_r = float(command(t))
        out = ctrl.output(plant.i, plant.w_meas, u_r)
        row = rows[k]
        row[1:] = [getattr(plant, name) for name in PLANT_NAMES] + [u_r] + [getattr(out, name) for name in OUTPUT_NAMES]
        while by_distance and plant.x >= by_distance[0].at_distance:
            plant.set_parameter("surface", by_distance.pop(0).surface)
        if k < n:
            ctrl.update(plant.i, plant.w_meas, u_r)
            plant.step(out.u, T)
    recorder.rows = n + 1
    metadata = ResultMetadata(algorithm="gauss-seidel", order=("plant", "controller"), step_size=T, start_time=0.0,
                              stop_time=n * T, n_steps=n, complete=True, end_reason="stop time",
                              master_version=__version__, wall_time=time.perf_counter() - started)
    return recorder.result(metadata)


def pulse_train(amplitude: float, period: float, on_time: float) -> Callable[[float], float]:
    """Repeated pulses: ``amplitude`` [V] during the first ``on_time`` [s] of every ``period`` [s]."""
    if not (0.0 < on_time <= period):
        raise ValueError(f"pulse train needs 0 < on_time <= period, got on_time={on_time!r}, period={period!r}")

    def u_r(t: float) -> float:
        phase = t - period * math.floor(t / period + TIME_TOLERANCE)
        return amplitude if phase < on_time - TIME_TOLERANCE * period else 0.0
    return u_r
