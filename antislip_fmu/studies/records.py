"""The flat records of a study's result table (a row's field and metric columns): selecting them and
reading their values, for the summary figures and tables."""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping


def distinct(values: Iterable[Any]) -> list[Any]:
    """The distinct values in order of first appearance."""
    seen: list[Any] = []
    for value in values:
        if value not in seen:
            seen.append(value)
    return seen


def matches(record: Mapping[str, Any], where: Mapping[str, Any]) -> bool:
    """True when the record has, for every field of ``where``, its value (or one of a list of values)."""
    for name, wanted in where.items():
        allowed = wanted if isinstance(wanted, list) else [wanted]
        if record.get(name) not in allowed:
            return False
    return True


def number(value: Any) -> float:
    """A metric's value as a float; NaN for a missing or non-numeric one."""
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan


def value_text(value: Any) -> str:
    """A field's value as a table or heading shows it: ``0.3``, ``1``, ``ice``."""
    return f"{value:g}" if isinstance(value, float) else str(value)


def describe_selection(where: Mapping[str, Any]) -> str:
    """The runs a ``where`` selects, for a heading: ``command.amplitude = 0.3, plant.M in 0.03 | 0.06``."""
    return ", ".join(f"{name} in {' | '.join(value_text(v) for v in wanted)}" if isinstance(wanted, list)
                     else f"{name} = {value_text(wanted)}" for name, wanted in where.items())
