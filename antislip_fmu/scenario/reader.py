"""Scenario files (TOML): the shape of the file checked once, typed objects built once.

A scenario describes one co-simulation run::

    [scenario]
    name = "paper-adaptive"          # default: the file name
    description = "..."
    stop_time = 2.0                  # s, > 0, a whole number of steps
    step_size = 1e-3                 # s, > 0 (communication step)
    algorithm = "gauss-seidel"       # or "jacobi"
    order = ["plant", "controller"]  # Gauss-Seidel order: all instances, once each
    evaluate_from = 7.5              # s, a communication point: where the metrics start (default 0)

    [command]                        # the command signal fed to an input (see antislip_fmu.scenario.signals)
    type = "pulse"                   # constant | step | pulse | ramp | table
    target = "controller.u_r"        # default for the AntiSlip pair
    amplitude = 0.3
    width = 1.0

    [plant]                          # parameter values of an instance: a table named like it
    M = 0.09
    [controller]
    mode = "adaptive"

    [[road]]                         # surface changes of the AntiSlip plant, in order
    at_time = 0.5                    # s (a communication point) ... or
    at_distance = 1.0                # m travelled (plant.x), checked at every communication point
    surface = "ice"

    [[events]]                       # set an input or a tunable parameter
    time = 1.0                       # s ... or
    when = "plant.v >= 1.5"          # a condition, spaces optional
    set = "plant.N"
    value = 0.8

    [[connections]]                  # default for the AntiSlip pair: its closed loop
    from = "plant.w"
    to = "controller.w"

    [fmus]                           # FMU files by instance name (relative to this file's folder)
    plant = "fmus/AntiSlipPlant.fmu"

    [output]
    variables = ["plant.*", "controller.u"]   # default: every output

Instances: without ``[fmus]`` the run has the instances ``plant`` and ``controller`` of the project's
built FMUs. An ``[fmus]`` table that names only those instances, with files of the models they run,
replaces some of their files; otherwise it lists every instance of the run, each an FMI 2.0
Co-Simulation FMU of any origin.
What an instance runs is its FMU's ``modelName`` (read from the file's model description here), never
its name: when the instances are one AntiSlipPlant and one AntiSlipController (whatever they are
called) they are the AntiSlip pair, whose closed loop, command target and sensor rule are the
defaults (:mod:`antislip_fmu.pair`); otherwise the connections and the command's target come from
the file. The parameter values of an instance of the project's models are checked against that
model's declarations; those of any other FMU against its own model description.

``evaluate_from`` [s] (default 0) starts the evaluated part of the run: its metrics count time and
distance from there, against the physical limit of the plant starting from rest there (for a run
that identifies the vehicle first).

:func:`load_scenario` accepts a path or a mapping; every problem raises :class:`ScenarioError` as
one line ``<file>: <field>: <what is wrong; what is allowed>`` with the closest allowed name. Field
names and values are checked here; names of FMU variables are checked against the FMUs, once, when
the run is prepared (:mod:`antislip_fmu.running.preparation`), with the same kind of message.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

from ..cosim.config import ALGORITHMS
from ..cosim.events import ThresholdEvent, TimedEvent
from ..cosim.references import INSTANCE_NAME, parse_condition, parse_reference
from ..cosim.system import read_model_description
from ..errors import ConfigurationError, ParameterError, ScenarioError, closest_name, type_name
from ..files.tomlfiles import read_toml
from ..pair import CONTROLLER_MODEL, DEFAULT_INSTANCES, PLANT_MODEL, Pair, plant_instance
from ..pair.checks import check_parameter, check_parameter_set, check_step, parameter_type
from ..pair.road import RoadChange, road_fields
from ..timegrid import TimeGrid
from .fields import FieldPathError, apply_overrides
from .objects import Instance, Scenario, ScenarioEvent
from .signals import COMMAND_TYPES, Command, command_fields

__all__ = ["Scenario", "Instance", "ScenarioEvent", "RoadChange", "ScenarioError", "load_scenario",
           "load_scenario_file", "check_model_parameters", "check_fmu_file"]

_SECTIONS = ("scenario", "command", "road", "events", "connections", "fmus", "output")
_HEAD_FIELDS = ("name", "description", "stop_time", "step_size", "algorithm", "order", "evaluate_from")
_MAX_DEPTH = 20  # deeper nesting than any scenario needs: refused as such, not by a RecursionError


def load_scenario(source: str | os.PathLike | Mapping[str, Any], name: str | None = None) -> Scenario:
    """Load and validate a scenario from a TOML file path or an already parsed mapping.

    Raises:
        ScenarioError: the file cannot be read or parsed, or any field is wrong.
    """
    if isinstance(source, Mapping):
        return _Reader("<mapping>", None).scenario(source, name or "scenario")
    return load_scenario_file(source, name)[0]


def load_scenario_file(path: str | os.PathLike, name: str | None = None,
                       overrides: Mapping[str, Any] | None = None) -> tuple[Scenario, dict[str, Any]]:
    """Load and validate a scenario file; also return the document it was read from (the parsed TOML,
    for callers that derive other scenarios from it).

    Args:
        path: the scenario file.
        name: the scenario's name unless the file gives one (default: the file name).
        overrides: field path -> value (``{"plant.M": 0.09}``, see :mod:`.fields`) set in the document
            before it is read, as if the file said so: the same checks, and messages that name the
            file with what was set (``<file> (with plant.M = 0.09)``, also the scenario's ``source``)
            and the field. The returned document has them set.

    Raises:
        ScenarioError: the file cannot be read or parsed, a field path is malformed or does not fit
            the document, or any field is wrong.
    """
    path = Path(path)
    data = read_toml(path, ScenarioError, "scenario")
    label = str(path)
    if overrides:
        label += f" (with {', '.join(f'{field} = {json.dumps(value)}' for field, value in overrides.items())})"
        try:
            data = apply_overrides(data, overrides)
        except FieldPathError as exc:
            raise ScenarioError(f"{label}: {exc}") from None
    return _Reader(label, path.parent).scenario(data, name or path.stem), data


def check_model_parameters(scenario: Scenario, instance: Instance, model: str) -> None:
    """Check an instance's parameter values (and event values aimed at them) against its model's
    declarations, if ``model`` is one of the project's models; nothing for any other model.

    Raises:
        ScenarioError: naming the field (``plant.M``, ``events[2].value``, ``controller``,
            ``scenario.step_size``) and what is allowed.
    """
    params_type = parameter_type(model)
    if params_type is None:
        return
    values = {}
    for name, value in instance.parameters.items():
        try:
            values[name] = check_parameter(params_type, instance.name, name, value)
        except ParameterError as exc:
            raise scenario.fail(f"{instance.name}.{name}", str(exc)) from None
    for item in scenario.events:
        target, variable = parse_reference(item.event.target)
        if target == instance.name and variable in params_type.__dataclass_fields__:
            try:
                value = check_parameter(params_type, instance.name, variable, item.event.value)
            except ParameterError as exc:
                raise scenario.fail(f"{item.field}.value", str(exc)) from None
            if isinstance(item.event, TimedEvent) and item.event.time == 0.0:
                values[variable] = value  # acts as a start value
    try:
        params = check_parameter_set(params_type, values)
    except ParameterError as exc:
        raise scenario.fail(instance.name, str(exc)) from None
    try:
        check_step(params, scenario.step_size)
    except ParameterError as exc:
        raise scenario.fail("scenario.step_size", str(exc)) from None


def check_fmu_file(fail, where: str, path: str | os.PathLike | None) -> Path:
    """An FMU file of a scenario, checked: it exists, is a file (an ``.fmu`` archive, not a folder)
    and can be read. ``fail(where, message)`` makes the error (naming the scenario file).

    Raises:
        ScenarioError: from ``fail``, for the field ``where`` (``fmus.<instance>``).
    """
    if path is None or not os.path.lexists(path):
        raise fail(where, f"FMU file {str(path)!r} does not exist")
    path = Path(path)
    if path.is_dir():
        raise fail(where, f"{str(path)!r} is a folder; give the FMU file (a .fmu zip archive), "
                          "not a folder or an extracted FMU")
    if not path.is_file():
        raise fail(where, f"{str(path)!r} is not a file (a broken link or a special file); give the "
                          "FMU file (a .fmu zip archive)")
    if not os.access(path, os.R_OK):
        raise fail(where, f"FMU file {str(path)!r} cannot be read (permission denied)")
    return path


def _depth(value: Any, limit: int) -> int:
    """Nesting depth of tables and arrays, counted up to ``limit`` (no recursion)."""
    level, current = 0, [value]
    while current and level <= limit:
        nested = [v for item in current for v in (item.values() if isinstance(item, Mapping) else
                                                  item if isinstance(item, list) else ())
                  if isinstance(v, (Mapping, list))]
        level, current = level + 1, nested
    return level


class _Reader:
    """Reads one scenario document; every error names the file and the field."""

    def __init__(self, label: str, folder: Path | None):
        self.label = label
        self.folder = folder

    def fail(self, where: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.label}: {where}: {message}" if where else f"{self.label}: {message}")

    def table(self, value: Any, where: str, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> dict:
        if not isinstance(value, Mapping):
            raise self.fail(where, f"must be a table, got {type_name(value)}")
        for key in value:
            if not isinstance(key, str) or key not in allowed:
                raise self.fail(f"{where}.{key}" if where else str(key),
                                f"unknown field{closest_name(key, allowed)}; allowed: {', '.join(sorted(allowed))}")
        for key in required:
            if key not in value:
                raise self.fail(f"{where}.{key}" if where else key, "is required")
        return dict(value)

    def number(self, value: Any, where: str, check: str = "finite") -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(where, f"must be a number, got {type_name(value)} {value!r}")
        if not math.isfinite(value):
            raise self.fail(where, f"must be finite, got {value!r}")
        if check == "positive" and not value > 0:
            raise self.fail(where, f"must be > 0, got {value!r}")
        if check == "nonnegative" and not value >= 0:
            raise self.fail(where, f"must be >= 0, got {value!r}")
        return float(value)

    def string(self, value: Any, where: str, choices: tuple[str, ...] | None = None) -> str:
        if not isinstance(value, str):
            raise self.fail(where, f"must be a string, got {type_name(value)} {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(where, f"{value!r} is not allowed{closest_name(value, choices)}; "
                                   f"allowed: {', '.join(choices)}")
        return value

    def reference(self, value: Any, where: str, instances: tuple[str, ...]) -> str:
        text = self.string(value, where)
        try:
            instance, _ = parse_reference(text)
        except ConfigurationError as exc:
            raise self.fail(where, str(exc)) from None
        if instance not in instances:
            raise self.fail(where, f"{text!r}: no instance {instance!r}{closest_name(instance, instances)}; "
                                   f"instance one of {', '.join(instances)}")
        return text

    def scenario(self, data: Mapping[str, Any], default_name: str) -> Scenario:
        if not isinstance(data, Mapping):
            raise self.fail("", f"must be a table, got {type_name(data)}")
        if _depth(data, _MAX_DEPTH) > _MAX_DEPTH:
            raise self.fail("", f"nested too deeply to be a scenario (tables and arrays nest at most "
                                f"{_MAX_DEPTH} levels)")
        instances = self.instances(data.get("fmus", {}))
        names = tuple(i.name for i in instances)
        doc = self.table(data, "", _SECTIONS + names, ("scenario",))
        head = self.table(doc["scenario"], "scenario", _HEAD_FIELDS, ("stop_time", "step_size"))
        stop_time = self.number(head["stop_time"], "scenario.stop_time", "positive")
        step_size = self.number(head["step_size"], "scenario.step_size", "positive")
        try:
            grid = TimeGrid.checked(0.0, stop_time, step_size)
        except ValueError as exc:
            raise self.fail("scenario.stop_time", str(exc)) from None
        order = head.get("order", list(names))
        if not isinstance(order, list) or sorted(map(str, order)) != sorted(names) or len(set(order)) != len(order):
            raise self.fail("scenario.order", f"must list each of {', '.join(names)} exactly once, got {order!r}")
        instances = tuple(Instance(i.name, i.fmu, i.model, self.parameters(doc.get(i.name, {}), i.name))
                          for i in instances)
        pair = Pair.of({i.name: i.model for i in instances})
        if pair is not None:
            values = Pair.controller_values(doc.get(pair.plant, {}), doc.get(pair.controller, {}))
            instances = tuple(dataclasses.replace(i, parameters=values) if i.name == pair.controller else i
                              for i in instances)
        command, target = self.command(doc.get("command"), names, pair)
        scenario = Scenario(
            name=self.string(head.get("name", default_name), "scenario.name"),
            description=self.string(head.get("description", ""), "scenario.description"),
            stop_time=stop_time, step_size=step_size, instances=instances, command=command, command_target=target,
            algorithm=self.string(head.get("algorithm", "gauss-seidel"), "scenario.algorithm", ALGORITHMS),
            order=tuple(order),
            road=self.road(doc.get("road", []), grid, instances, "evaluate_from" in head),
            events=self.events(doc.get("events", []), grid, names),
            connections=self.connections(doc["connections"], names) if "connections" in doc else
            (pair.connections() if pair is not None else ()),
            output=self.output(doc.get("output", {}), names),
            evaluate_from=self.evaluation_start(head.get("evaluate_from", 0.0), grid),
            source=self.label,
        )
        for item in scenario.events:
            if item.event.target == target:
                raise self.fail(f"{item.field}.set", f"{target!r} is fed by the command ([command]) at every step, "
                                                     "which would overwrite the value; change the command instead, "
                                                     "or set another input or a tunable parameter")
        if not scenario.connections and len(instances) > 1:
            models = ", ".join(f"{i.name} runs {i.model}" for i in instances)
            raise self.fail("connections", f"are required: the instances ({models}) are not the AntiSlip pair "
                                           f"(one {PLANT_MODEL} and one {CONTROLLER_MODEL} FMU), whose closed "
                                           "loop is the default")
        for instance in scenario.instances:
            check_model_parameters(scenario, instance, instance.model)
        return scenario

    def instances(self, value: Any) -> tuple[Instance, ...]:
        if not isinstance(value, Mapping):
            raise self.fail("fmus", f"must be a table of instance = 'file.fmu', got {type_name(value)}")
        paths: dict[str, str] = {}
        for name, item in value.items():
            where = f"fmus.{name}"
            if not isinstance(name, str) or not INSTANCE_NAME.match(name) or name in _SECTIONS:
                raise self.fail(where, "an instance name is letters, digits and underscores, not starting with a "
                                       f"digit, and none of {', '.join(_SECTIONS)}")
            path = Path(self.string(item, where))
            if not path.is_absolute() and self.folder is not None:
                path = self.folder / path
            if path.suffix != ".fmu":
                raise self.fail(where, f"{str(path)!r} must be an .fmu file")
            paths[name] = str(check_fmu_file(self.fail, where, path))
        models = {name: self.model_name(path, f"fmus.{name}") for name, path in paths.items()}
        if set(paths) <= set(DEFAULT_INSTANCES) and all(models[n] == DEFAULT_INSTANCES[n] for n in paths):
            # some files of the default instances given, each running its model: the others stay built
            return tuple(Instance(name, paths.get(name), models.get(name, model))
                         for name, model in DEFAULT_INSTANCES.items())
        return tuple(Instance(name, path, models[name]) for name, path in paths.items())

    def model_name(self, path: str, where: str) -> str:
        """The ``modelName`` of an FMU file, from its model description."""
        try:
            return read_model_description(path).modelName
        except ConfigurationError as exc:
            raise self.fail(where, str(exc)) from None

    def parameters(self, value: Any, instance: str) -> dict[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(instance, f"must be a table of parameter values, got {type_name(value)}")
        for name, item in value.items():
            if isinstance(item, (list, Mapping)):
                raise self.fail(f"{instance}.{name}", f"must be a number, boolean or string, got {type_name(item)}")
        return dict(value)

    def command(self, value: Any, names: tuple[str, ...], pair: Pair | None) -> tuple[Command | None, str | None]:
        if value is None:
            return None, None
        kinds = tuple(COMMAND_TYPES)
        if not isinstance(value, Mapping):
            raise self.fail("command", f"must be a table, got {type_name(value)}")
        kind = self.string(value.get("type"), "command.type", kinds) if "type" in value else None
        if kind is None:
            raise self.fail("command.type", f"is required; allowed: {', '.join(kinds)}")
        declared = command_fields(COMMAND_TYPES[kind])
        entry = self.table(value, "command", ("type", "target", *declared),
                           tuple(n for n, (required, _c) in declared.items() if required))
        if "target" in entry or pair is None:
            target = self.reference(entry.get("target"), "command.target", names) if "target" in entry else None
            if target is None:
                raise self.fail("command.target", "is required when the instances are not the AntiSlip pair")
        else:
            target = pair.command_target()
        command = COMMAND_TYPES[kind](**self.declared_values(entry, declared, "command", None))
        problem = command.relation_error()
        if problem is not None:
            raise self.fail(f"command.{problem[0]}", problem[1])
        return command, target

    def declared_values(self, entry: Mapping[str, Any], declared: Mapping[str, tuple[bool, Any]], where: str,
                        grid: TimeGrid | None) -> dict[str, Any]:
        """The values of a table's fields, each checked by the check its declaration names (``declared``:
        field -> ``(required, check)``): the allowed strings, ``"numbers"`` (a non-empty array),
        ``"time"`` (a communication point of ``grid``), or a number check."""
        values: dict[str, Any] = {}
        for key, (_required, check) in declared.items():
            if key not in entry:
                continue
            field = f"{where}.{key}"
            if isinstance(check, tuple):
                values[key] = self.string(entry[key], field, check)
            elif check == "numbers":
                if not isinstance(entry[key], list) or not entry[key]:
                    raise self.fail(field, f"must be a non-empty array of numbers, got {type_name(entry[key])}")
                values[key] = tuple(self.number(x, f"{field}[{j}]") for j, x in enumerate(entry[key]))
            elif check == "time":
                values[key] = self.time_in_run(entry[key], field, grid)
            else:
                values[key] = self.number(entry[key], field, check)
        return values

    def time_in_run(self, value: Any, where: str, grid: TimeGrid) -> float:
        """A time [s] of an event: a communication point of the run."""
        t = self.number(value, where, "nonnegative")
        try:
            grid.index(t)
        except ValueError as exc:
            raise self.fail(where, str(exc)) from None
        return t

    def evaluation_start(self, value: Any, grid: TimeGrid) -> float:
        """``scenario.evaluate_from`` [s]: a communication point before the stop time."""
        start = self.time_in_run(value, "scenario.evaluate_from", grid)
        if grid.index(start) >= grid.n_steps:
            raise self.fail("scenario.evaluate_from", f"must be before scenario.stop_time, got {start!r}")
        return start

    def road(self, value: Any, grid: TimeGrid, instances: tuple[Instance, ...],
             evaluated_part: bool) -> tuple[RoadChange, ...]:
        if not isinstance(value, list):
            raise self.fail("road", f"must be an array of tables ([[road]]), got {type_name(value)}")
        if value and plant_instance({i.name: i.model for i in instances}) is None:
            raise self.fail("road", f"changes the surface of the AntiSlip plant, but not exactly one instance "
                                    f"runs {PLANT_MODEL}")
        declared = road_fields()
        changes = []
        for k, item in enumerate(value):
            where = f"road[{k}]"
            entry = self.table(item, where, tuple(declared), tuple(n for n, (required, _c) in declared.items() if required))
            change = RoadChange(**self.declared_values(entry, declared, where, grid))
            problem = change.relation_error()
            if problem is not None:
                raise self.fail(f"{where}.{problem[0]}" if problem[0] else where, problem[1])
            if evaluated_part and change.at_distance is not None:
                raise self.fail(f"{where}.at_distance", "cannot be combined with scenario.evaluate_from: the "
                                                        "traction limit of the evaluated part starts from rest "
                                                        "at distance 0; give the change at a time (at_time)")
            changes.append(change)
        return tuple(changes)

    def events(self, value: Any, grid: TimeGrid, names: tuple[str, ...]) -> tuple[ScenarioEvent, ...]:
        if not isinstance(value, list):
            raise self.fail("events", f"must be an array of tables ([[events]]), got {type_name(value)}")
        events = []
        for k, item in enumerate(value):
            where = f"events[{k}]"
            entry = self.table(item, where, ("time", "when", "set", "value"), ("set", "value"))
            target = self.reference(entry["set"], f"{where}.set", names)
            item_value = entry["value"]
            if isinstance(item_value, (list, dict)):
                raise self.fail(f"{where}.value", f"must be a number, boolean or string, got {type_name(item_value)}")
            if ("time" in entry) == ("when" in entry):
                raise self.fail(where, "needs exactly one of time [s] or when (a condition such as 'plant.x >= 5')")
            if "time" in entry:
                event: TimedEvent | ThresholdEvent = TimedEvent(self.time_in_run(entry["time"], f"{where}.time", grid),
                                                                target, item_value)
            else:
                text = self.string(entry["when"], f"{where}.when")
                try:
                    condition = parse_condition(text)
                except ConfigurationError as exc:
                    raise self.fail(f"{where}.when", str(exc)) from None
                self.reference(condition.variable, f"{where}.when", names)
                event = ThresholdEvent(condition, target, item_value)
            events.append(ScenarioEvent(where, event))
        return tuple(events)

    def connections(self, value: Any, names: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
        if not isinstance(value, list) or not value:
            raise self.fail("connections", f"must be a non-empty array of tables ([[connections]]), "
                                           f"got {type_name(value)}")
        pairs = []
        for k, item in enumerate(value):
            entry = self.table(item, f"connections[{k}]", ("from", "to"), ("from", "to"))
            pairs.append((self.reference(entry["from"], f"connections[{k}].from", names),
                          self.reference(entry["to"], f"connections[{k}].to", names)))
        return tuple(pairs)

    def output(self, value: Any, names: tuple[str, ...]) -> tuple[str, ...] | None:
        entry = self.table(value, "output", ("variables",))
        if "variables" not in entry:
            return None
        variables = entry["variables"]
        if not isinstance(variables, list) or not variables:
            raise self.fail("output.variables", f"must be a non-empty array of 'instance.variable' names, "
                                                f"got {variables!r}")
        return tuple(self.reference(v, f"output.variables[{k}]", names) for k, v in enumerate(variables))
