"""The typed objects a scenario file becomes (see :mod:`antislip_fmu.scenario.reader` for the file format).

They are built once, by :func:`antislip_fmu.scenario.load_scenario`, from a file whose every field has
been checked; everything after that -- preparing the run, running it, writing and plotting its
results -- takes these objects.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from ..cosim.events import ThresholdEvent, TimedEvent
from ..errors import ScenarioError
from ..pair import Pair, plant_instance
from ..pair.road import RoadChange, road_events
from ..timegrid import TimeGrid
from .signals import Command

__all__ = ["Instance", "RoadChange", "ScenarioEvent", "Scenario"]


@dataclass(frozen=True)
class Instance:
    """One FMU instance of a scenario.

    Attributes:
        name: instance name (prefix of its result columns).
        fmu: path of its ``.fmu`` file, or ``None`` for the project's built FMU of ``model``.
        model: the ``modelName`` of its FMU (read from the file's model description when the scenario
            gives one, else the project's model it runs).
        parameters: parameter values by variable name (from the table named like the instance).
    """

    name: str
    fmu: str | None
    model: str
    parameters: Mapping[str, Any] = field(default_factory=dict)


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
    evaluate_from: float = 0.0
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
    def models(self) -> dict[str, str]:
        """Instance name -> the ``modelName`` of its FMU."""
        return {i.name: i.model for i in self.instances}

    @property
    def pair(self) -> Pair | None:
        """The AntiSlip plant and controller instances, when they are the run's only instances."""
        return Pair.of(self.models)

    @property
    def plant(self) -> Instance | None:
        """The one instance that runs the AntiSlip plant (whatever its name), or None."""
        name = plant_instance(self.models)
        return self.instance(name) if name is not None else None

    def run_events(self) -> tuple[tuple[str, TimedEvent | ThresholdEvent], ...]:
        """Every event of the run with the field it comes from: the road's surface changes
        (``road[k]``), then the ``[[events]]`` (``events[k]``), in that order."""
        road = road_events(self.road, self.plant.name) if self.road else ()
        return (tuple((f"road[{k}]", event) for k, event in enumerate(road))
                + tuple((item.field, item.event) for item in self.events))

    def evaluation_grid(self) -> TimeGrid:
        """The communication points of the evaluated part of the run (from :attr:`evaluate_from`),
        counted from 0 as if that part were a run of its own."""
        return TimeGrid.checked(0.0, self.stop_time - self.evaluate_from, self.step_size)

    def fail(self, where: str, message: str) -> ScenarioError:
        """A :class:`ScenarioError` for field ``where`` of this scenario's file."""
        return ScenarioError(f"{self.source}: {where}: {message}")
