"""A run's configuration checked against the system once, before any FMU binary is loaded.

:class:`RunConfig` takes the master's arguments (time grid, algorithm, order, events, external
inputs, recorded variables) and checks each against the FMUs' model descriptions. Every problem
raises :class:`~antislip_fmu.errors.ConfigurationError` naming the FMU instance and variable,
suggesting the closest name, and telling which argument was wrong (``error.argument``, e.g.
``("events", 3)``), so a caller that built the arguments from a file can name the file's field.
The result is plain, already validated data that the exchange plan compiles.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

from ..errors import ConfigurationError, closest_name
from ..timegrid import TimeGrid
from .events import ThresholdEvent, TimedEvent, as_event
from .inputs import ExternalInput, as_external_input
from .references import parse_reference
from .system import System
from .variables import STRING, can_set_before_initialization, can_set_during_run, coerce_value, kind_of

__all__ = ["RunConfig", "default_record", "ALGORITHMS", "GAUSS_SEIDEL", "JACOBI", "ScheduledEvent"]

GAUSS_SEIDEL = "gauss-seidel"
JACOBI = "jacobi"
ALGORITHMS = (GAUSS_SEIDEL, JACOBI)


@dataclass(frozen=True)
class ScheduledEvent:
    """A checked event: its step index ``k`` (timed events; ``None`` for threshold events) and the
    target value already converted to the variable's type."""

    event: TimedEvent | ThresholdEvent
    step: int | None
    value: Any


def default_record(system: System) -> tuple[str, ...]:
    """What a run records by default: every output of every instance that is not a String."""
    return tuple(f"{name}.{v.name}" for name in system.names for v in system.model_description(name).modelVariables
                 if v.causality == "output" and kind_of(v) != STRING)


class RunConfig:
    """The validated configuration of one run (see :class:`~antislip_fmu.cosim.master.Master`).

    Attributes:
        system: a private copy of the system.
        grid: the communication points.
        algorithm, order: the stepping algorithm and the (Gauss-Seidel and initialization) order.
        events: :class:`ScheduledEvent` objects, in the given order.
        external_inputs: target -> :class:`~antislip_fmu.cosim.inputs.ExternalInput`.
        record: the recorded columns ``"<instance>.<variable>"`` (patterns expanded).
    """

    def __init__(self, system: System, step_size: float, stop_time: float, start_time: float = 0.0,
                 algorithm: str = GAUSS_SEIDEL, order: Sequence[str] | None = None, events: Iterable[Any] = (),
                 external_inputs: Mapping[str, Any] | None = None, record: Sequence[str] | None = None) -> None:
        """Check every argument (see :class:`~antislip_fmu.cosim.master.Master` for their meaning).

        Raises:
            ConfigurationError: the first problem found.
        """
        if not isinstance(system, System):
            raise ConfigurationError(f"system must be an antislip_fmu.cosim.System, got {type(system).__name__}")
        if not system.names:
            raise ConfigurationError("the system has no FMU instances; add some with System.add_fmu()")
        self.system = system.copy()
        try:
            self.grid = TimeGrid.checked(start_time, stop_time, step_size)
        except ValueError as exc:
            raise ConfigurationError(f"stop_time: {exc}", ("stop_time", None)) from None
        if algorithm not in ALGORITHMS:
            raise ConfigurationError(f"unknown algorithm {algorithm!r}{closest_name(algorithm, ALGORITHMS)}; "
                                     f"allowed: {', '.join(ALGORITHMS)}", ("algorithm", None))
        self.algorithm = algorithm
        self.order = self._checked_order(order)
        self.external_inputs = self._checked_external_inputs(external_inputs or {})
        self.events = tuple(self._checked_event(k, item) for k, item in enumerate(events))
        self._check_parameters_not_overridden()
        self.record = self._checked_record(record)

    # -- checks -------------------------------------------------------------------------------

    def _checked_order(self, order: Sequence[str] | None) -> tuple[str, ...]:
        names = self.system.names
        if order is None:
            return names
        where = ("order", None)
        if isinstance(order, str):
            raise ConfigurationError(f"order must be a list of FMU instance names, got the string {order!r}", where)
        order = tuple(order)
        for name in order:
            if name not in names:
                raise ConfigurationError(f"order names unknown FMU instance {name!r}{closest_name(name, names)}; "
                                         f"instances are: {', '.join(names)}", where)
        repeated = sorted({n for n in order if order.count(n) > 1})
        missing = [n for n in names if n not in order]
        if repeated or missing:
            raise ConfigurationError(f"order must list every FMU instance ({', '.join(names)}) exactly once"
                                     + (f"; repeated: {', '.join(repeated)}" if repeated else "")
                                     + (f"; missing: {', '.join(missing)}" if missing else ""), where)
        return order

    def _checked_external_inputs(self, external_inputs: Mapping[str, Any]) -> dict[str, ExternalInput]:
        if not isinstance(external_inputs, Mapping):
            raise ConfigurationError("external_inputs must be a mapping {'fmu.input': callable or table}")
        checked: dict[str, ExternalInput] = {}
        for target, source in external_inputs.items():
            where = ("external_inputs", target)
            variable = self.system.variable_with(target, ("input",), where)
            connection = self.system.connection_to(target)
            if connection is not None:
                raise ConfigurationError(f"external input '{target}' is connected to '{connection.source}'; "
                                         "a connected input cannot also be driven externally", where)
            try:
                external = as_external_input(target, source)
                external.check_kind(kind_of(variable))
            except ConfigurationError as exc:
                raise ConfigurationError(str(exc), where) from None
            checked[target] = external
        return checked

    def _checked_event(self, k: int, item: Any) -> ScheduledEvent:
        where = ("events", k)
        try:
            event = as_event(item)
        except ConfigurationError as exc:
            raise ConfigurationError(str(exc), where) from None
        what = f"event '{event.describe()}'"
        variable = (self.system.variable(event.target) if self.system.has_variable(event.target)
                    else self.system.variable_with(event.target, ("input", "parameter"), where))
        step: int | None = None
        if isinstance(event, TimedEvent):
            try:
                step = self.grid.index(event.time)
            except ValueError as exc:
                raise ConfigurationError(f"{what}: {exc}", where) from None
        elif kind_of(self.system.readable_variable(event.variable, where)) == STRING:
            raise ConfigurationError(f"{what}: '{event.variable}' is a String and cannot be compared", where)
        at_start = step == 0
        allowed = can_set_before_initialization(variable) if at_start else can_set_during_run(variable)
        if not allowed or variable.causality not in ("input", "parameter"):
            raise ConfigurationError(
                f"{what}: '{event.target}' cannot be changed {'at the start time' if at_start else 'during the run'} "
                f"(causality '{variable.causality}', variability '{variable.variability}'); events may set inputs "
                "and tunable parameters" + (" (fixed parameters only at the start time)"
                                            if variable.variability == "fixed" else ""), where)
        connection = self.system.connection_to(event.target)
        if connection is not None:
            raise ConfigurationError(f"{what}: '{event.target}' is connected to '{connection.source}', which would "
                                     "overwrite the value at the next exchange; target an unconnected input or a "
                                     "parameter", where)
        if event.target in self.external_inputs:
            raise ConfigurationError(f"{what}: '{event.target}' is driven by an external input, which would "
                                     "overwrite the value", where)
        try:
            value = coerce_value(variable, event.value, f"{what}: value for '{event.target}'")
        except ConfigurationError as exc:
            raise ConfigurationError(str(exc), where) from None
        return ScheduledEvent(event, step, value)

    def _check_parameters_not_overridden(self) -> None:
        for spec in self.system.fmus:
            for var_name in spec.parameters:
                reference = f"{spec.name}.{var_name}"
                where = ("parameters", reference)
                connection = self.system.connection_to(reference)
                if connection is not None:
                    raise ConfigurationError(f"parameter '{reference}' sets an input connected to "
                                             f"'{connection.source}'; the connection overrides it at "
                                             "initialization, so remove the value", where)
                if reference in self.external_inputs:
                    raise ConfigurationError(f"parameter '{reference}' sets an input driven by an external "
                                             "input, which overrides it", where)

    def _checked_record(self, record: Sequence[str] | None) -> tuple[str, ...]:
        system = self.system
        if record is None:
            return default_record(system)
        if isinstance(record, str):
            raise ConfigurationError(f"record must be a list of 'fmu.var' names, got the string {record!r}",
                                     ("record", None))
        columns: list[str] = []
        for k, entry in enumerate(record):
            where = ("record", k)
            try:
                instance, var_name = parse_reference(entry)
                system.fmu(instance)
            except ConfigurationError as exc:
                raise ConfigurationError(str(exc), where) from None
            if any(ch in var_name for ch in "*?["):
                outputs = system.outputs(instance)
                matches = [f"{instance}.{o}" for o in outputs if fnmatch.fnmatchcase(o, var_name)
                           and kind_of(system.variable(f"{instance}.{o}")) != STRING]
                if not matches:
                    raise ConfigurationError(f"record pattern '{entry}' matches no output of '{instance}'; "
                                             f"outputs are: {', '.join(outputs) or '(none)'}", where)
            else:
                if kind_of(system.readable_variable(entry, where)) == STRING:
                    raise ConfigurationError(f"cannot record '{entry}': String variables have no float64 column",
                                             where)
                matches = [entry]
            columns.extend(c for c in matches if c not in columns)
        return tuple(columns)

    # -- derived ------------------------------------------------------------------------------

    def variables_set(self, instance: str) -> frozenset[str]:
        """The variables of ``instance`` (names without the instance) that a run of this
        configuration may set: its parameter and start values, its connected and external inputs
        and the targets of events."""
        targets = [c.target for c in self.system.connections] + list(self.external_inputs)
        targets += [scheduled.event.target for scheduled in self.events]
        names = {parse_reference(target)[1] for target in targets if parse_reference(target)[0] == instance}
        return frozenset(names | set(self.system.fmu(instance).parameters))

    def units(self) -> dict[str, str]:
        """Unit of each recorded column, from the model descriptions, where declared."""
        units: dict[str, str] = {}
        for column in self.record:
            variable = self.system.variable(column)
            unit = getattr(variable, "unit", None) or getattr(getattr(variable, "declaredType", None), "unit", None)
            if unit:
                units[column] = unit
        return units

    def threshold_variables(self) -> list[str]:
        """The variables observed by threshold events."""
        return [s.event.variable for s in self.events if isinstance(s.event, ThresholdEvent)]
