"""Evaluation of the controller modes against the physical traction limit (in-process closed loop).

One :class:`Case` is one run: a surface (or the surface-change road), a command, a controller mode and
a vehicle. :func:`run_case` runs it with :func:`~antislip_fmu.inprocess.run_closed_loop` (the same
physics and control code as the FMUs; Gauss-Seidel co-simulation equals it to 1e-12) and returns the
metrics of :func:`~antislip_fmu.metrics.compute_metrics`, including distance or stopping distance as a
percentage of :func:`~antislip_fmu.physics.limit.traction_limit`. ``bench/traction_table.py`` prints
the tables of docs/results.md from these cases; the tests check the targets on them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .control.controller import AntiSlipController
from .control.parameters import ControllerParameters, speed_sensor_of
from .inprocess import pulse_train, run_closed_loop
from .metrics import compute_metrics
from .physics.limit import traction_limit
from .physics.plant import Plant, PlantParameters
from .scenario import RoadChange

#: The road of the surface-change scenario: paper's snow, ice after 0.6 s, dry asphalt after 1.2 m.
SURFACE_CHANGE_ROAD = (RoadChange("ice", at_time=0.6), RoadChange("dry_asphalt", at_distance=1.2))
#: Initial speed of the braking cases [m/s].
BRAKING_SPEED = 2.0
#: Identification phase before a run: 0.3 V pulses on dry asphalt (grip), 1 s on, 1.5 s off, 3 times [s].
IDENTIFICATION_TIME = 7.5


@dataclass(frozen=True)
class Case:
    """One evaluation run.

    Attributes:
        surface: plant surface at the start, or ``"surface_change"`` for :data:`SURFACE_CHANGE_ROAD`.
        u_r: constant command [V]; negative: braking from :data:`BRAKING_SPEED`.
        mode: controller mode (``open_loop``, ``adaptive``, ``traction``, ...).
        M: true vehicle mass [kg] (the controller's guess M0 stays nominal).
        encoder_ppr: 0 for the paper's noisy speed signal, else an encoder without noise [pulse/rev]; the
            controller's ``speed_sensor`` follows it unless ``controller`` sets it.
        encoder_phase: the encoder's phase at the start, as a fraction of one pulse [-] (the plant's
            initial wheel angle ``theta0``).
        noise_seed: seed of the speed signal's noise (the plant's ``noise_seed``).
        identify: run :data:`IDENTIFICATION_TIME` of grip pulses on dry asphalt first (mass identified).
        stop_time: duration of the evaluated run [s].
        controller: further controller parameter overrides.
    """

    surface: str
    u_r: float
    mode: str
    M: float = 0.06
    encoder_ppr: int = 0
    encoder_phase: float = 0.0
    noise_seed: int = PlantParameters.noise_seed
    identify: bool = False
    stop_time: float = 2.0
    controller: tuple = field(default=())

    @property
    def road(self) -> tuple:
        """Surface changes of the run."""
        return SURFACE_CHANGE_ROAD if self.surface == "surface_change" else ()

    def plant_parameters(self) -> PlantParameters:
        """The true plant of the run (braking cases start rolling at :data:`BRAKING_SPEED`)."""
        surface = "paper_snow" if self.surface == "surface_change" else self.surface
        p = PlantParameters(surface=surface, M=self.M, encoder_ppr=self.encoder_ppr,
                            noise_enabled=self.encoder_ppr == 0, noise_seed=self.noise_seed,
                            theta0=2.0 * math.pi * self.encoder_phase / self.encoder_ppr if self.encoder_ppr else 0.0)
        if self.u_r < 0.0:
            p = dataclasses.replace(p, v0=BRAKING_SPEED, w0=BRAKING_SPEED / p.r)
        return p

    def controller_parameters(self) -> ControllerParameters:
        """The controller of the run."""
        values = dict(self.controller)
        values["mode"] = self.mode
        values.setdefault("speed_sensor", speed_sensor_of(self.encoder_ppr))
        if self.u_r < 0.0:
            values.setdefault("v0", BRAKING_SPEED)
        return ControllerParameters(**values)


def run_case(case: Case) -> dict[str, float]:
    """Run one case in-process and return its metrics (with those against the traction limit), plus
    ``start_M_hat`` and ``final_M_hat`` [kg] (mass estimate at the start and end of the evaluated run)
    and ``start_speed`` [m/s] (the body's speed at its start: 0 after an identification phase).

    With ``identify``, the identification phase runs first on the same plant and controller objects;
    the plant is then at rest and the evaluated run starts from there (time and distance from 0).
    """
    plant_params = case.plant_parameters()
    controller = AntiSlipController(case.controller_parameters())
    plant = Plant(dataclasses.replace(plant_params, surface="dry_asphalt" if case.identify else plant_params.surface))
    if case.identify:
        run_closed_loop(None, None, pulse_train(0.3, 2.5, 1.0), IDENTIFICATION_TIME, plant=plant,
                        controller=controller)
        plant.set_parameter("surface", plant_params.surface)
    result = run_closed_loop(None, None, case.u_r, case.stop_time, plant=plant, controller=controller,
                             road=case.road)
    result = result.data.copy()  # the structured array; distances from the start of this run
    result["plant.x"] -= result["plant.x"][0]
    limit = traction_limit(plant_params, lambda _t: case.u_r, case.stop_time, road=case.road)
    true = dataclasses.asdict(plant_params)
    metrics = compute_metrics(result, true, limit=limit)
    metrics["start_M_hat"] = float(result["controller.M_hat"][0])  # after identification, if any [kg]
    metrics["final_M_hat"] = float(result["controller.M_hat"][-1])  # [kg]
    metrics["start_speed"] = float(np.abs(result["plant.v"][0]))  # [m/s]
    return metrics
