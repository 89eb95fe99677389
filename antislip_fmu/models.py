"""What the project knows about its own two FMUs, for scenarios that use them.

A scenario without an ``[fmus]`` table runs the AntiSlip pair: instance ``plant`` of the
``AntiSlipPlant`` FMU and instance ``controller`` of the ``AntiSlipController`` FMU, closed by
:data:`DEFAULT_CONNECTIONS`, the command feeding :data:`DEFAULT_COMMAND_TARGET`. For an instance of
either model (by default, or found by its model name in an ``[fmus]`` file) the parameter values are
checked against the model's own parameter declarations -- names, types, constraints, the relations
between them and the communication step the controller can run at -- before any FMU is loaded.
"""

from __future__ import annotations

from typing import Any, Mapping

from .errors import ParameterError, closest_name, type_name
from .parameters import check_value, describe

__all__ = ["DEFAULT_INSTANCES", "DEFAULT_CONNECTIONS", "DEFAULT_COMMAND_TARGET", "parameter_type",
           "check_parameter", "check_parameter_set", "check_step"]

#: Default instance name -> model name of the FMU it runs.
DEFAULT_INSTANCES = {"plant": "AntiSlipPlant", "controller": "AntiSlipController"}

#: The closed loop: measured current and (noisy) speed to the controller, its voltage command u back.
DEFAULT_CONNECTIONS = (("plant.i", "controller.i"), ("plant.w_meas", "controller.w"), ("controller.u", "plant.u"))

#: The input the ``[command]`` feeds unless it names a ``target``.
DEFAULT_COMMAND_TARGET = "controller.u_r"


def parameter_type(model: str | None) -> type | None:
    """The parameter dataclass of one of the project's models, or None for any other model."""
    if model == "AntiSlipPlant":
        from .physics.plant import PlantParameters

        return PlantParameters
    if model == "AntiSlipController":
        from .control.parameters import ControllerParameters

        return ControllerParameters
    return None


def check_parameter(params_type: type, owner: str, name: str, value: Any) -> Any:
    """Check one value against its declaration; returns it (an int for a float parameter as float).

    Raises:
        ParameterError: unknown name (with the closest one), wrong type, or constraint violated.
    """
    declared = {n: (default, meta) for n, default, meta in describe(params_type)}
    if name not in declared:
        raise ParameterError(f"unknown parameter{closest_name(name, declared)}; parameters of {owner}: "
                             f"{', '.join(declared)}")
    default, meta = declared[name]
    expected = type(default)
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if type(value) is not expected:
        raise ParameterError(f"must be a {type_name(default)}, got {type_name(value)} {value!r}")
    return check_value(name, value, meta["constraint"], f"{owner} parameter", meta["unit"])


def check_parameter_set(params_type: type, values: Mapping[str, Any]) -> Any:
    """Check the values together (relations between parameters); return the parameters object.

    Raises:
        ParameterError: naming the parameters and what is allowed.
    """
    params = params_type(**values)
    validate = getattr(params, "validate", None)
    if validate is not None:
        validate()
    return params


def check_step(params: Any, step_size: float) -> None:
    """For parameters of a sampled model (the controller), check that the communication step
    ``step_size`` [s] is a whole number of its sampling periods.

    Raises:
        ParameterError: it is not; the message names the period.
    """
    samples_per_step = getattr(params, "samples_per_step", None)
    if samples_per_step is not None:
        samples_per_step(step_size)
