"""Events: set a variable at a given communication point, or once when a condition first holds.

* :class:`TimedEvent` ``(time, "fmu.var", value)``: the variable is set exactly at the
  communication point ``t_k`` equal to ``time`` (which must be one, within the grid's tolerance),
  before the exchange of that point, so the exchange, the recorded row ``t_k`` and the step from
  ``t_k`` all see the new value. An event at the start time is applied right after the
  parameter values, before initialization mode, so it acts as a start value (and may also change
  a ``fixed`` parameter).
* :class:`ThresholdEvent` ``(Condition, "fmu.var", value)``: evaluated at every communication
  point on the values read in that point's exchange; the first time the condition holds, the
  variable is set (once) right after the row ``t_k`` is recorded and before ``doStep(t_k, h)``. The
  row ``t_k`` therefore still shows the outputs from before the event; the step from ``t_k`` uses the
  new value.

Targets must be inputs that are neither connected nor driven by an external input (a connection
would overwrite the value at the next exchange) or tunable parameters. The master checks all of
this before it loads any FMU.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from ..errors import ConfigurationError
from ..timegrid import TimeGrid
from .references import Condition, parse_condition

__all__ = ["TimedEvent", "ThresholdEvent", "as_event", "EventSchedule"]


@dataclass(frozen=True)
class TimedEvent:
    """Set ``target`` (``"<instance>.<variable>"``) to ``value`` at ``time`` (seconds).

    ``time`` must be a communication point ``t0 + k*h`` of the run.
    """

    time: float
    target: str
    value: Any

    def describe(self) -> str:
        """A one-line description, e.g. ``"at t=0.5 s set plant.M = 0.1"``."""
        return f"at t={self.time:g} s set {self.target} = {self.value!r}"


@dataclass(frozen=True)
class ThresholdEvent:
    """Set ``target`` to ``value`` once, at the first communication point where ``condition`` holds.

    The condition's variable is a Real, Integer or Boolean variable (usually an output); it need
    not be among the recorded columns.
    """

    condition: Condition
    target: str
    value: Any

    @classmethod
    def from_condition(cls, condition: str, target: str, value: Any) -> "ThresholdEvent":
        """Build from a condition string such as ``"plant.x >= 5.0"``.

        Raises:
            ConfigurationError: the condition is not ``<instance>.<variable> <op> <number>``.
        """
        return cls(parse_condition(condition), target, value)

    @property
    def variable(self) -> str:
        """The observed variable, ``"<instance>.<variable>"``."""
        return self.condition.variable

    def describe(self) -> str:
        """A one-line description, e.g. ``"when plant.x >= 5 set controller.k = 0"``."""
        return f"when {self.condition} set {self.target} = {self.value!r}"


def as_event(item: Any) -> TimedEvent | ThresholdEvent:
    """Normalise one entry of ``Master(events=...)``.

    Accepted: a :class:`TimedEvent` or :class:`ThresholdEvent`; a tuple ``(time, target, value)``
    with a numeric time (timed event); a tuple ``(condition, target, value)`` with a condition
    string such as ``"plant.x >= 5.0"`` (threshold event).

    Raises:
        ConfigurationError: anything else.
    """
    if isinstance(item, (TimedEvent, ThresholdEvent)):
        return item
    if isinstance(item, (tuple, list)) and len(item) == 3:
        when, target, value = item
        if isinstance(when, numbers.Real) and not isinstance(when, bool):
            return TimedEvent(float(when), target, value)
        if isinstance(when, str):
            return ThresholdEvent.from_condition(when, target, value)
    raise ConfigurationError(
        f"event {item!r} must be (time, 'fmu.var', value), ('fmu.x >= 5.0', 'fmu.var', value), "
        "a TimedEvent or a ThresholdEvent"
    )


class EventSchedule:
    """A run's events in the order the master applies them (see the module docstring), for an
    executor that steps its models itself: the in-process closed loop, the physical traction limit.

    At each communication point ``t_k`` the executor

    1. applies :meth:`timed` ``(k)`` before it reads the outputs of ``t_k``;
    2. records the row ``t_k``, then applies :meth:`fired` on the values of that row, before the step
       from ``t_k``: the threshold events whose condition holds for the first time, each once, in
       their order.

    Args:
        events: the run's events (anything :func:`as_event` takes).
        grid: the run's communication points; each timed event's time must be one of them.

    Raises:
        ConfigurationError: an entry is not an event.
        ValueError: a timed event's time is not a communication point.
    """

    def __init__(self, events: Iterable[Any], grid: TimeGrid) -> None:
        self._timed: dict[int, list[TimedEvent]] = {}
        self._pending: list[ThresholdEvent] = []
        for item in events:
            event = as_event(item)
            if isinstance(event, TimedEvent):
                self._timed.setdefault(grid.index(event.time), []).append(event)
            else:
                self._pending.append(event)

    def timed(self, k: int) -> list[TimedEvent]:
        """The timed events of the communication point ``t_k``, in their order."""
        return self._timed.get(k, [])

    def fired(self, value_of: Callable[[str], float]) -> list[ThresholdEvent]:
        """The threshold events not fired before whose condition holds now; ``value_of(variable)``
        gives the recorded value of an ``"<instance>.<variable>"``. They are fired by this call."""
        if not self._pending:
            return []
        fired = [event for event in self._pending if event.condition.holds(value_of(event.variable))]
        if fired:
            self._pending = [event for event in self._pending if all(event is not f for f in fired)]
        return fired
