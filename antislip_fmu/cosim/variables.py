"""FMI 2.0 variable helpers: value kinds, typed coercion of user values, who may set what.

The master moves values by *kind*: ``"Real"``, ``"Integer"`` (FMI ``Integer`` and ``Enumeration``,
both exchanged with ``fmi2GetInteger``/``fmi2SetInteger``), ``"Boolean"`` and ``"String"``.
Everything here works on :class:`fmpy.model_description.ModelVariable` objects and plain Python
values, so it needs no loaded binary.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from ..errors import ConfigurationError

__all__ = [
    "REAL",
    "INTEGER",
    "BOOLEAN",
    "STRING",
    "kind_of",
    "coerce_value",
    "start_value",
    "can_set_before_initialization",
    "can_set_during_run",
]

REAL = "Real"
INTEGER = "Integer"
BOOLEAN = "Boolean"
STRING = "String"

_INT32_MIN = -(2**31)
_INT32_MAX = 2**31 - 1


def kind_of(variable: Any) -> str:
    """Return the exchange kind of an FMI 2.0 variable: "Real", "Integer", "Boolean" or "String".

    ``Enumeration`` variables are exchanged as ``Integer``.
    """
    if variable.type == "Enumeration":
        return INTEGER
    if variable.type in (REAL, INTEGER, BOOLEAN, STRING):
        return variable.type
    raise ConfigurationError(f"variable '{variable.name}' has unsupported FMI type '{variable.type}'")


def coerce_value(variable: Any, value: Any, where: str) -> float | int | bool | str:
    """Convert ``value`` to the Python type that matches ``variable``'s FMI type.

    Reals accept ints and floats (not booleans); Integers/Enumerations accept ints and integral
    floats within the 32-bit range; Booleans accept only ``True``/``False``; Strings accept only
    ``str``.

    Parameters:
        variable: the fmpy ``ModelVariable`` to be set.
        value: the user's value.
        where: text naming the FMU instance and variable for the error message, e.g. ``"plant.M"``.

    Raises:
        ConfigurationError: the value does not fit the variable's type.
    """
    kind = kind_of(variable)
    is_bool = isinstance(value, (bool, np.bool_))
    if kind == REAL:
        if isinstance(value, numbers.Real) and not is_bool:
            return float(value)
        raise ConfigurationError(
            f"{where} is a Real: expected a number, got {value!r} ({type(value).__name__})"
        )
    if kind == INTEGER:
        if isinstance(value, numbers.Integral) and not is_bool:
            result = int(value)
        elif isinstance(value, numbers.Real) and not is_bool and math.isfinite(value) and float(value).is_integer():
            result = int(value)
        else:
            raise ConfigurationError(
                f"{where} is an {variable.type}: expected an integer, got {value!r} ({type(value).__name__})"
            )
        if not _INT32_MIN <= result <= _INT32_MAX:
            raise ConfigurationError(f"{where} is an {variable.type}: {result} is outside the 32-bit range")
        return result
    if kind == BOOLEAN:
        if is_bool:
            return bool(value)
        raise ConfigurationError(
            f"{where} is a Boolean: expected true or false, got {value!r} ({type(value).__name__})"
        )
    if isinstance(value, str):
        return value
    raise ConfigurationError(f"{where} is a String: expected a string, got {value!r} ({type(value).__name__})")


def start_value(variable: Any) -> float | int | bool | str | None:
    """The start value of ``variable`` from its model description, in the variable's Python type
    (Real: float [the variable's unit], Integer and Enumeration: int, Boolean: bool, String: str);
    None when the model description gives none."""
    text = variable.start
    if text is None:
        return None
    kind = kind_of(variable)
    if kind == REAL:
        return float(text)
    if kind == INTEGER:
        return int(text)
    if kind == BOOLEAN:
        return str(text).strip().lower() in ("true", "1")
    return str(text)


def can_set_before_initialization(variable: Any) -> bool:
    """True if FMI 2.0 allows setting ``variable`` between instantiation and initialization.

    That is every non-constant parameter or input, and every other variable with
    ``initial="exact"`` or ``"approx"`` (start values of states, for instance).
    """
    if variable.variability == "constant":
        return False
    if variable.causality in ("parameter", "input"):
        return True
    if variable.causality in ("calculatedParameter", "independent"):
        return False
    return variable.initial in ("exact", "approx")


def can_set_during_run(variable: Any) -> bool:
    """True if ``variable`` may be changed at a communication point after initialization.

    FMI 2.0 Co-Simulation allows that for inputs and for tunable parameters only.
    """
    if variable.causality == "input":
        return True
    return variable.causality == "parameter" and variable.variability == "tunable"
