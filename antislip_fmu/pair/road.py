"""The road of a scenario: surface changes of the AntiSlip plant, as events of the run.

A ``[[road]]`` entry changes the plant's ``surface`` parameter at a time [s] (a communication point)
or once the plant has travelled a distance [m] (``<plant>.x >= at_distance``, checked at every
communication point). This module is the one place that says what a road change means: it becomes a
:class:`~antislip_fmu.cosim.events.TimedEvent` or a :class:`~antislip_fmu.cosim.events.ThresholdEvent`
on ``<plant>.surface``, and every executor of a scenario (the co-simulation master, the in-process
loop, the physical traction limit) applies those events by the one rule of
:mod:`antislip_fmu.cosim.events`.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..cosim.events import ThresholdEvent, TimedEvent
from ..cosim.references import Condition

__all__ = ["RoadChange", "road_events"]


@dataclass(frozen=True)
class RoadChange:
    """A change of the AntiSlip plant's surface at a time [s] or at a travelled distance [m].

    Attributes:
        surface: the surface from then on (one of the plant's ``surface`` choices).
        at_time: time of the change [s] (a communication point), or None.
        at_distance: distance travelled [m] from which the change applies, or None (exactly one of the
            two is given).
    """

    surface: str
    at_time: float | None = None
    at_distance: float | None = None

    def event(self, plant: str) -> TimedEvent | ThresholdEvent:
        """The run's event for this change of the instance ``plant``: ``<plant>.surface`` set at
        ``at_time``, or when ``<plant>.x >= at_distance``."""
        if self.at_time is not None:
            return TimedEvent(self.at_time, f"{plant}.surface", self.surface)
        return ThresholdEvent(Condition(f"{plant}.x", ">=", self.at_distance), f"{plant}.surface", self.surface)


def road_events(road: tuple[RoadChange, ...], plant: str) -> tuple[TimedEvent | ThresholdEvent, ...]:
    """The events of a road, in its order, for the plant instance ``plant``."""
    return tuple(change.event(plant) for change in road)
