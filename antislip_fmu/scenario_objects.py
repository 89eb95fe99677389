"""The typed objects a scenario file becomes (see :mod:`antislip_fmu.scenario` for the file format).

They are built once, by :func:`antislip_fmu.scenario.load_scenario`, from a file whose every field has
been checked; everything after that -- preparing the run, running it, writing and plotting its
results -- takes these objects.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from .commands import Command
from .cosim.events import ThresholdEvent, TimedEvent
from .cosim.references import Condition
from .errors import ScenarioError
from .timegrid import TimeGrid

__all__ = ["Instance", "RoadChange", "ScenarioEvent", "Scenario"]


@dataclass(frozen=True)
class Instance:
    """One FMU instance of a scenario.

    Attributes:
        name: instance name (prefix of its result columns).
        fmu: path of its ``.fmu`` file, or ``None`` for the project's built FMU of ``model``.
        model: model name when known before reading the file (the AntiSlip pair), else ``None``.
        parameters: parameter values by variable name (from the table named like the instance).
    """

    name: str
    fmu: str | None
    model: str | None
    parameters: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RoadChange:
    """A change of the AntiSlip plant's surface at a time [s] or a travelled distance [m]."""

    surface: str
    at_time: float | None = None
    at_distance: float | None = None

    def event(self) -> TimedEvent | ThresholdEvent:
        """The master's event for this change (``plant.surface``; ``plant.x >= at_distance``)."""
        if self.at_time is not None:
            return TimedEvent(self.at_time, "plant.surface", self.surface)
        return ThresholdEvent(Condition("plant.x", ">=", self.at_distance), "plant.surface", self.surface)


@dataclass(frozen=True)
class ScenarioEvent:
    """An ``[[events]]`` entry: the master's event and the field it came from (``events[k]``)."""

    field: str
    event: TimedEvent | ThresholdEvent


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring for the file format)."""

    name: str
    stop_time: float
    step_size: float
    instances: tuple[Instance, ...]
    command: Command | None = None
    command_target: str | None = None
    description: str = ""
    algorithm: str = "gauss-seidel"
    order: tuple[str, ...] = ()
    road: tuple[RoadChange, ...] = ()
    events: tuple[ScenarioEvent, ...] = ()
    connections: tuple[tuple[str, str], ...] = ()
    output: tuple[str, ...] | None = None
    source: str = "<mapping>"

    @property
    def grid(self) -> TimeGrid:
        """The communication points."""
        return TimeGrid.checked(0.0, self.stop_time, self.step_size)

    @property
    def n_steps(self) -> int:
        """Number of communication steps."""
        return self.grid.n_steps

    def instance(self, name: str) -> Instance | None:
        """The instance ``name``, or None."""
        return next((i for i in self.instances if i.name == name), None)

    @property
    def plant(self) -> Mapping[str, Any]:
        """Parameter values of the ``plant`` instance (empty if there is none)."""
        instance = self.instance("plant")
        return instance.parameters if instance is not None else {}

    @property
    def controller(self) -> Mapping[str, Any]:
        """Parameter values of the ``controller`` instance (empty if there is none)."""
        instance = self.instance("controller")
        return instance.parameters if instance is not None else {}

    def fail(self, where: str, message: str) -> ScenarioError:
        """A :class:`ScenarioError` for field ``where`` of this scenario's file."""
        return ScenarioError(f"{self.source}: {where}: {message}")
