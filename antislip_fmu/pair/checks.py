"""Parameter values of the project's models checked against the models' own declarations.

For an instance that runs the AntiSlip plant or controller, the scenario's values are checked before
any FMU is loaded: names, types, constraints, the relations between them and the communication step
the controller can run at. The declarations are the parameter dataclasses of the models
(:class:`~antislip_fmu.physics.plant.PlantParameters`,
:class:`~antislip_fmu.control.parameters.ControllerParameters`), the same ones the FMUs register.
"""

from __future__ import annotations

from typing import Any, Mapping

from ..declarations import check_value, describe
from ..errors import ParameterError, closest_name, type_name
from . import CONTROLLER_MODEL, PLANT_MODEL

__all__ = ["parameter_type", "check_parameter", "check_parameter_set", "check_step"]


def parameter_type(model: str | None) -> type | None:
    """The parameter dataclass of one of the project's models, or None for any other model."""
    if model == PLANT_MODEL:
        from ..physics.plant import PlantParameters

        return PlantParameters
    if model == CONTROLLER_MODEL:
        from ..control.parameters import ControllerParameters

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
