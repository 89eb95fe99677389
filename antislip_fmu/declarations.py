"""Typed, self-describing model parameters shared by the plant and the controller.

A parameter set is a plain dataclass whose fields are declared with :func:`parameter`. Each field
carries its SI unit, a description, a constraint (``"positive"``, ``"nonnegative"``,
``"finite"``, ``"fraction"`` for values in (0, 1], a :class:`Range` of allowed numbers, or a tuple of
allowed strings) and its
variability (``fixed`` or ``tunable``: declared with :func:`tunable`). The same metadata serves
three purposes:

* :func:`validate` rejects values that make no physical sense with one clear message;
* the FMU adapters register every field as an FMI parameter without repeating names;
* the FMU build writes the units and descriptions into ``modelDescription.xml``.

No FMI code lives here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterator

from .errors import ParameterError

#: Constraint names understood by :func:`check_value` (besides a :class:`Range` and a tuple of strings).
CONSTRAINTS = ("positive", "nonnegative", "finite", "fraction", "any")


@dataclasses.dataclass(frozen=True)
class Range:
    """The closed interval ``[low, high]`` a number must lie in, in the unit of the value it bounds.

    Used as a parameter's constraint where a value that is positive and finite can still ask for
    unbounded work or overflow (an internal step of 1e-12 s, a sampling period of 5e-324 s), and for
    the bounds of the models' inputs. The build writes it as ``min`` and ``max`` into the model
    description.
    """

    low: float
    high: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low <= self.high):
            raise ValueError(f"a Range needs finite bounds low <= high, got [{self.low!r}, {self.high!r}]")

    def __str__(self) -> str:
        return f"[{self.low:g}, {self.high:g}]"

#: Variabilities of a parameter (FMI 2.0 terms).
VARIABILITIES = ("fixed", "tunable")


def parameter(default: Any, unit: str = "", description: str = "", constraint: Any = "finite",
              variability: str = "fixed"):
    """Declare a dataclass field as a model parameter.

    Args:
        default: start value (float, int, bool or str).
        unit: SI unit symbol as written in the FMI modelDescription (``""`` for dimensionless).
        description: one-line human description.
        constraint: one of :data:`CONSTRAINTS`, a :class:`Range`, or a tuple of allowed strings for a
            string parameter.
        variability: ``"fixed"`` (set before the run only) or ``"tunable"`` (may change between
            steps; the model takes it into use without a restart). Declare tunable ones with
            :func:`tunable`.

    Returns:
        a :func:`dataclasses.field` with the metadata attached.
    """
    if not isinstance(constraint, (tuple, Range)) and constraint not in CONSTRAINTS:
        raise ValueError(f"unknown constraint {constraint!r}; allowed: {CONSTRAINTS}, a Range or a tuple of strings")
    if variability not in VARIABILITIES:
        raise ValueError(f"unknown variability {variability!r}; allowed: {', '.join(VARIABILITIES)}")
    return dataclasses.field(
        default=default,
        metadata={"unit": unit, "description": description, "constraint": constraint, "variability": variability},
    )


def tunable(default: Any, unit: str = "", description: str = "", constraint: Any = "finite"):
    """Declare a tunable model parameter (see :func:`parameter`): it may change during a run."""
    return parameter(default, unit, description, constraint, variability="tunable")


def tunable_names(params_type) -> tuple[str, ...]:
    """Names of the tunable parameters of a parameter dataclass type."""
    return tuple(name for name, _default, meta in describe(params_type) if meta["variability"] == "tunable")


def describe(params_type) -> Iterator[tuple[str, Any, dict]]:
    """Yield ``(name, default, metadata)`` for every declared parameter of a dataclass type."""
    for field in dataclasses.fields(params_type):
        yield field.name, field.default, dict(field.metadata)


def check_value(name: str, value: Any, constraint: Any, owner: str = "parameter", unit: str = "") -> Any:
    """Check one parameter value against its constraint and return it (converted where needed);
    ``unit`` (the parameter's) is named with the bounds of a :class:`Range`.

    Raises:
        ParameterError: naming the parameter, the value and what is allowed.
    """
    if isinstance(constraint, tuple):
        if value not in constraint:
            allowed = ", ".join(repr(c) for c in constraint)
            raise ParameterError(f"{owner} {name} = {value!r} is not allowed; allowed values: {allowed}")
        return value
    if isinstance(value, bool) or constraint == "any":
        return value
    if not isinstance(value, (int, float)):
        raise ParameterError(f"{owner} {name} = {value!r} must be a number")
    if not math.isfinite(value):
        raise ParameterError(f"{owner} {name} = {value!r} must be a finite number")
    if constraint == "positive" and not value > 0:
        raise ParameterError(f"{owner} {name} = {value!r} must be > 0")
    if constraint == "nonnegative" and not value >= 0:
        raise ParameterError(f"{owner} {name} = {value!r} must be >= 0")
    if constraint == "fraction" and not 0 < value <= 1:
        raise ParameterError(f"{owner} {name} = {value!r} must lie in (0, 1]")
    if isinstance(constraint, Range) and not constraint.low <= value <= constraint.high:
        raise ParameterError(f"{owner} {name} = {value!r} must lie in {constraint}" + (f" {unit}" if unit else ""))
    return value


def validate(params, owner: str | None = None) -> None:
    """Check every field of a parameter dataclass instance against its declared constraint.

    Raises:
        ParameterError: for the first field that violates its constraint.
    """
    owner = owner or type(params).__name__
    for name, _default, meta in describe(type(params)):
        check_value(name, getattr(params, name), meta["constraint"], owner, meta["unit"])
