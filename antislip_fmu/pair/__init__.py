"""What the project knows about its own two FMUs, the AntiSlip plant and controller, as a pair.

An instance of a scenario runs one of the project's models when its FMU's ``modelName`` is
:data:`PLANT_MODEL` or :data:`CONTROLLER_MODEL`: read from the FMU's model description when the
scenario gives a file, known when it runs the project's built FMU. The instance's name never decides
it: an instance called ``plant`` that runs another FMU is checked against that FMU's own model
description only.

A scenario whose instances are exactly one AntiSlip plant and one AntiSlip controller runs *the pair*
(:class:`Pair`), and gets the pair's defaults: the closed loop (:meth:`Pair.connections`), the command
fed to the controller's ``u_r`` (:meth:`Pair.command_target`), and the controller's speed sensor
following the plant's (:meth:`Pair.controller_values`). A scenario without an ``[fmus]`` table runs
:data:`DEFAULT_INSTANCES`.

The modules:

* :mod:`.checks` -- parameter values checked against the models' own declarations;
* :mod:`.road` -- the ``[[road]]`` of a scenario: surface changes of the plant, as master events;
* :mod:`.truth` -- the true plant of a run, with its friction peak, and its physical traction limit;
* :mod:`.cases` -- the evaluation cases of the project's result tables, as scenario documents.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

__all__ = ["PLANT_MODEL", "CONTROLLER_MODEL", "MODEL_NAMES", "DEFAULT_INSTANCES", "Pair", "plant_instance"]

#: ``modelName`` of the plant FMU (and the stem of its adapter script, ``fmus/AntiSlipPlant.py``).
PLANT_MODEL = "AntiSlipPlant"
#: ``modelName`` of the controller FMU.
CONTROLLER_MODEL = "AntiSlipController"
#: The project's models, in build order.
MODEL_NAMES = (PLANT_MODEL, CONTROLLER_MODEL)
#: Instance name -> model name of a scenario that names no FMU files.
DEFAULT_INSTANCES = {"plant": PLANT_MODEL, "controller": CONTROLLER_MODEL}


@dataclass(frozen=True)
class Pair:
    """The instances of a scenario that run the AntiSlip plant and controller, and nothing else.

    Attributes:
        plant: instance name of the ``AntiSlipPlant`` FMU.
        controller: instance name of the ``AntiSlipController`` FMU.
    """

    plant: str
    controller: str

    @classmethod
    def of(cls, models: Mapping[str, str | None]) -> "Pair | None":
        """The pair among a scenario's instances (instance name -> model name), or None unless they
        are exactly one plant and one controller."""
        by_model = {model: name for name, model in models.items()}
        if len(models) == 2 and set(by_model) == set(MODEL_NAMES):
            return cls(by_model[PLANT_MODEL], by_model[CONTROLLER_MODEL])
        return None

    def connections(self) -> tuple[tuple[str, str], ...]:
        """The closed loop: measured current and (noisy or encoder) speed to the controller, its
        voltage command ``u`` back to the plant."""
        return ((f"{self.plant}.i", f"{self.controller}.i"), (f"{self.plant}.w_meas", f"{self.controller}.w"),
                (f"{self.controller}.u", f"{self.plant}.u"))

    def command_target(self) -> str:
        """The input a scenario's ``[command]`` feeds unless it names a ``target``: the driver's
        command ``u_r`` [V] of the controller."""
        return f"{self.controller}.u_r"

    @staticmethod
    def controller_values(plant_values: Mapping[str, Any], controller_values: Mapping[str, Any]) -> dict[str, Any]:
        """The controller's parameter values, with its ``speed_sensor`` following the plant's
        ``encoder_ppr`` [pulse/rev] unless they set it: an encoder selects the controller's encoder
        tuning, so the sensor is stated once. A wrong ``encoder_ppr`` is left for the parameter
        check to report."""
        from ..control.parameters import speed_sensor_of

        ppr = plant_values.get("encoder_ppr", 0)
        values = dict(controller_values)
        if ("speed_sensor" in values or isinstance(ppr, bool) or not isinstance(ppr, int)
                or speed_sensor_of(ppr) == "speed_signal"):
            return values
        values["speed_sensor"] = speed_sensor_of(ppr)
        return values


def plant_instance(models: Mapping[str, str | None]) -> str | None:
    """The name of the one instance that runs the AntiSlip plant (instance name -> model name), or
    None when there is none or more than one."""
    plants = [name for name, model in models.items() if model == PLANT_MODEL]
    return plants[0] if len(plants) == 1 else None
