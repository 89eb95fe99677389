"""The one grammar for variable references and conditions, parsed once into objects.

* A reference ``"<instance>.<variable>"`` names a variable of an FMU instance: the instance name is
  the text before the first dot (letters, digits, underscores), the rest is the FMI variable name
  (which may itself contain dots), e.g. ``"plant.w"``.
* A condition ``"<reference> <operator> <number>"`` with ``operator`` one of ``>=``, ``>``, ``<=``,
  ``<``, with or without spaces: ``"plant.x >= 5"``, ``"plant.x>=0.0001"``.

Everything else (scenario files, the system, the master, events) takes the parsed objects.
"""

from __future__ import annotations

import math
import operator
import re
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigurationError

__all__ = ["OPERATORS", "Condition", "parse_reference", "parse_condition", "INSTANCE_NAME"]

#: Comparison operators of conditions, longest first (so ``>=`` is not read as ``>``); the stepping
#: loop compares in C by the index in this tuple.
OPERATORS = (">=", "<=", ">", "<")

#: The comparison of each operator, as the stepping loop makes it (on the value as a double).
_COMPARISONS = {">=": operator.ge, "<=": operator.le, ">": operator.gt, "<": operator.lt}

#: Pattern of an instance name.
INSTANCE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

_CONDITION = re.compile(r"^\s*(?P<var>[^\s<>=]+)\s*(?P<op>" + "|".join(map(re.escape, OPERATORS))
                        + r")\s*(?P<value>\S+)\s*$")


def parse_reference(reference: Any) -> tuple[str, str]:
    """Split ``"<instance>.<variable>"`` at its first dot into ``(instance, variable)``.

    Raises:
        ConfigurationError: ``reference`` is not a string of that form.
    """
    if isinstance(reference, str):
        instance, dot, variable = reference.partition(".")
        if dot and variable and INSTANCE_NAME.match(instance):
            return instance, variable
    raise ConfigurationError(
        f"{reference!r} must have the form '<instance>.<variable>', e.g. 'plant.w'"
    )


@dataclass(frozen=True)
class Condition:
    """``variable operator threshold``, e.g. ``plant.x >= 5.0``.

    Attributes:
        variable: the observed variable, ``"<instance>.<variable>"``.
        operator: one of :data:`OPERATORS`.
        threshold: a finite number (in the variable's unit).
    """

    variable: str
    operator: str
    threshold: float

    def __str__(self) -> str:
        return f"{self.variable} {self.operator} {self.threshold:g}"

    def holds(self, value: float) -> bool:
        """Whether ``value`` of :attr:`variable` (in its unit) satisfies the condition."""
        return _COMPARISONS[self.operator](float(value), self.threshold)


def parse_condition(text: Any) -> Condition:
    """Parse ``"<instance>.<variable> <op> <number>"`` (spaces optional) into a :class:`Condition`.

    Raises:
        ConfigurationError: anything else; the message shows the expected form.
    """
    match = _CONDITION.match(text) if isinstance(text, str) else None
    if match is None:
        raise ConfigurationError(f"condition {text!r} must look like 'plant.x >= 5.0' "
                                 f"(operators: {', '.join(OPERATORS)})")
    try:
        threshold = float(match["value"])
    except ValueError:
        raise ConfigurationError(f"condition {text!r}: {match['value']!r} is not a number") from None
    if not math.isfinite(threshold):
        raise ConfigurationError(f"condition {text!r}: the threshold must be a finite number")
    parse_reference(match["var"])
    return Condition(match["var"], match["op"], threshold)
