"""The truth a run of the AntiSlip plant is measured against: its true parameters and its physical
traction limit.

* :func:`true_plant_parameters` -- the plant's parameters (the declared defaults with the run's
  values) and the friction peak of its surface, what the metrics compare estimates and slip with;
* :func:`physical_limit` -- the best motion the plant's motor and tyre allow under the run's command
  (:func:`antislip_fmu.physics.limit.traction_limit`), on the run's road, whose surface changes reach
  it through :class:`PlantChanges` by the same rule as the run itself;
* :class:`PhysicalLimits` -- the limits computed so far, by their exact inputs: runs that differ only
  in the controller (a study's modes) share one limit instead of simulating it again.
"""

from __future__ import annotations

import collections
import dataclasses
from functools import partial
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from ..cosim.events import EventSchedule
from ..cosim.references import parse_reference
from ..physics.limit import TractionLimit, traction_limit
from ..physics.plant import PlantParameters
from ..physics.tyre import peak
from ..timegrid import TimeGrid

__all__ = ["true_plant_parameters", "PlantChanges", "physical_limit", "PhysicalLimits"]


def true_plant_parameters(values: Mapping[str, Any]) -> dict[str, Any]:
    """The plant's parameters -- the declared defaults with ``values`` -- plus the friction peak of
    its surface: ``slip_peak`` [-] and ``mu_peak`` [-]."""
    params = PlantParameters(**values)
    true = dataclasses.asdict(params)
    true["slip_peak"], true["mu_peak"] = peak(params.magic_formula(), params.mf_form)
    return true


class PlantChanges:
    """A run's events aimed at one plant instance, as parameter changes of that plant for
    :func:`~antislip_fmu.physics.limit.traction_limit`; when each applies is the rule of
    :class:`~antislip_fmu.cosim.events.EventSchedule`.

    Args:
        events: events whose targets and conditions are variables of ``plant``.
        grid: the run's communication points.
        plant: the plant's instance name.
    """

    def __init__(self, events: Iterable[Any], grid: TimeGrid, plant: str) -> None:
        self._schedule = EventSchedule(events, grid)
        self._plant = plant

    def _parameter(self, reference: str) -> str:
        instance, name = parse_reference(reference)
        if instance != self._plant:
            raise ValueError(f"{reference!r} is not a variable of the plant instance {self._plant!r}")
        return name

    def before_outputs(self, k: int) -> list[tuple[str, Any]]:
        """``(parameter, value)`` of the timed events of point ``k``."""
        return [(self._parameter(e.target), e.value) for e in self._schedule.timed(k)]

    def after_outputs(self, value_of: Callable[[str], float]) -> list[tuple[str, Any]]:
        """``(parameter, value)`` of the threshold events that fire on the plant outputs ``value_of``."""
        fired = self._schedule.fired(lambda reference: value_of(self._parameter(reference)))
        return [(self._parameter(e.target), e.value) for e in fired]


def physical_limit(plant_values: Mapping[str, Any], command: np.ndarray, grid: TimeGrid,
                   road_events: Iterable[Any] = (), plant: str = "plant") -> TractionLimit:
    """The physical traction limit of a run of the AntiSlip plant.

    Args:
        plant_values: the plant's parameter values (the defaults for the others).
        command: the driver's command u_r [V] at each communication point of ``grid`` (held over each
            step, as the controller sees it).
        grid: the communication points [s].
        road_events: the run's surface changes, as events on ``<plant>.surface``.
        plant: the plant's instance name in those events.
    """
    samples = np.asarray(command, dtype=float)
    step = grid.step
    return traction_limit(PlantParameters(**plant_values), partial(_held, samples, step),
                          grid.n_steps * step, step, PlantChanges(road_events, grid, plant))


def _held(samples: np.ndarray, step: float, t: float) -> float:
    """The command sample of the point at time ``t`` [s]."""
    return float(samples[round(t / step)])


class PhysicalLimits:
    """The physical limits computed so far (:func:`physical_limit`), kept by their exact inputs, the
    ``maxsize`` most recently used.

    Two calls share a limit only if every input is the same: the plant's parameter values (each
    with its type: ``1`` and ``1.0`` are two keys), the command samples bit for bit, the grid
    (start, step [s] and number of steps), the road events and the plant's instance name; so a
    shared limit is the one :func:`physical_limit` would compute. Its arrays are made read-only, as
    every holder of it shares them.

    Attributes:
        computed, shared: how many limits were simulated and how many calls got a kept one.
    """

    def __init__(self, maxsize: int = 32) -> None:
        self.maxsize = maxsize
        self.computed = 0
        self.shared = 0
        self._limits: collections.OrderedDict[tuple, TractionLimit] = collections.OrderedDict()

    def limit(self, plant_values: Mapping[str, Any], command: np.ndarray, grid: TimeGrid,
              road_events: Iterable[Any] = (), plant: str = "plant") -> TractionLimit:
        """:func:`physical_limit` of these inputs (the same arguments): the kept one, or computed now."""
        samples = np.ascontiguousarray(command, dtype=float)
        events = tuple(road_events)
        key = (tuple(sorted((name, type(value).__name__, repr(value)) for name, value in plant_values.items())),
               samples.shape, samples.tobytes(), (repr(grid.start), repr(grid.step), grid.n_steps),
               tuple(repr(event) for event in events), plant)
        kept = self._limits.get(key)
        if kept is not None:
            self._limits.move_to_end(key)
            self.shared += 1
            return kept
        limit = physical_limit(plant_values, samples, grid, events, plant)
        for field in dataclasses.fields(limit):
            value = getattr(limit, field.name)
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
        self.computed += 1
        self._limits[key] = limit
        while len(self._limits) > self.maxsize:
            self._limits.popitem(last=False)
        return limit
