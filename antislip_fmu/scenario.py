"""Scenario files (TOML): schema, loading and validation with one clear error per problem.

A scenario describes one closed-loop run of the plant and controller FMUs::

    [scenario]
    name = "paper-adaptive"          # default: the file name
    description = "..."
    stop_time = 2.0                  # s, > 0, a whole number of steps
    step_size = 1e-3                 # s, > 0 (communication step)
    algorithm = "gauss-seidel"       # or "jacobi"
    order = ["plant", "controller"]  # Gauss-Seidel order: all instances, once each

    [command]                        # the command u_r [V] fed to controller.u_r
    type = "pulse"                   # constant | step | pulse | ramp | table
    amplitude = 0.3                  # step, pulse: value after the edge [V]
    start = 0.0                      # step, pulse, ramp: time of the edge / ramp start [s]
    width = 1.0                      # pulse: duration [s]
    initial = 0.0                    # step, pulse, ramp: value before [V] (default 0)
    # ramp: end [s], final [V]; constant: value [V];
    # table: times [s], values [V], interpolation = "linear" | "hold"

    [plant]                          # parameter overrides of AntiSlipPlant
    M = 0.09
    [controller]                     # parameter overrides of AntiSlipController
    mode = "adaptive"

    [[road]]                         # surface changes (road profile), in order
    at_time = 0.5                    # s (a communication point) ... or
    at_distance = 1.0                # m travelled (plant.x), checked at every communication point
    surface = "ice"

    [[events]]                       # set any variable, like libcosim's scenario files
    time = 1.0                       # s ... or
    when = "plant.v >= 1.5"          # a condition on a variable
    set = "plant.N"
    value = 0.8

    [[connections]]                  # optional: replace the default closed loop
    from = "plant.w"
    to = "controller.w"

    [fmus]                           # optional FMU paths (default: the built ones in fmus/)
    plant = "fmus/AntiSlipPlant.fmu"

    [output]
    variables = ["plant.*", "controller.u"]   # default: every output

Relative FMU paths are taken from the scenario file's folder. :func:`load_scenario` accepts a path
or a mapping; every problem raises :class:`ScenarioError` naming the file, the field and what is
allowed. No FMU is loaded here (connection targets are checked against the model descriptions by
:func:`check_against_fmus` when the FMUs are known).
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .cosim.errors import ConfigurationError
from .cosim.events import ThresholdEvent
from .parameters import ParameterError, check_value, describe
from .physics.plant import SURFACE_CHOICES, PlantParameters

ALGORITHMS = ("gauss-seidel", "jacobi")
INSTANCES = ("plant", "controller")
COMMAND_TYPES = ("constant", "step", "pulse", "ramp", "table")

#: The closed loop of SPEC.md: measured current and (noisy) speed to the controller, u back.
DEFAULT_CONNECTIONS = (("plant.i", "controller.i"), ("plant.w_meas", "controller.w"), ("controller.u", "plant.u"))

_COMMAND_FIELDS = {
    "constant": {"value"},
    "step": {"amplitude", "start", "initial"},
    "pulse": {"amplitude", "start", "width", "initial"},
    "ramp": {"start", "end", "initial", "final"},
    "table": {"times", "values", "interpolation"},
}
_TOP_LEVEL = {"scenario", "command", "plant", "controller", "road", "events", "connections", "fmus", "output"}
_SCENARIO_FIELDS = {"name", "description", "stop_time", "step_size", "algorithm", "order"}


class ScenarioError(ValueError):
    """A scenario that cannot run: the message names the file, the field and what is allowed."""


@dataclass(frozen=True)
class Command:
    """The command signal u_r(t) [V] (see the module docstring for the fields of each type)."""

    type: str
    settings: dict

    def sample(self, times: np.ndarray) -> np.ndarray:
        """u_r [V] at the communication points ``times`` [s]."""
        s = self.settings
        t = np.asarray(times, dtype=float)
        tiny = 1e-9  # an edge on a communication point takes effect there
        if self.type == "constant":
            return np.full_like(t, s["value"])
        initial = s.get("initial", 0.0)
        if self.type == "step":
            return np.where(t >= s.get("start", 0.0) - tiny, s["amplitude"], initial)
        if self.type == "pulse":
            start = s.get("start", 0.0)
            on = (t >= start - tiny) & (t < start + s["width"] - tiny)
            return np.where(on, s["amplitude"], initial)
        if self.type == "ramp":
            fraction = np.clip((t - s["start"]) / (s["end"] - s["start"]), 0.0, 1.0)
            return initial + fraction * (s["final"] - initial)
        times_table, values = np.asarray(s["times"], float), np.asarray(s["values"], float)
        if s.get("interpolation", "linear") == "linear":
            return np.interp(t, times_table, values)
        index = np.clip(np.searchsorted(times_table, t + tiny, side="right") - 1, 0, len(values) - 1)
        return values[index]


@dataclass(frozen=True)
class RoadChange:
    """A change of the plant's surface at a time [s] or a travelled distance [m]."""

    surface: str
    at_time: float | None = None
    at_distance: float | None = None


@dataclass(frozen=True)
class ScenarioEvent:
    """Set ``target`` to ``value`` at ``time`` [s] or when ``condition`` first holds."""

    target: str
    value: Any
    time: float | None = None
    condition: str | None = None


@dataclass
class Scenario:
    """A validated scenario (see the module docstring for the file format)."""

    name: str
    stop_time: float
    step_size: float
    command: Command
    description: str = ""
    algorithm: str = "gauss-seidel"
    order: tuple[str, ...] = INSTANCES
    plant: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)
    road: tuple[RoadChange, ...] = ()
    events: tuple[ScenarioEvent, ...] = ()
    connections: tuple[tuple[str, str], ...] = DEFAULT_CONNECTIONS
    fmus: dict = field(default_factory=dict)
    output: tuple[str, ...] | None = None
    source: str = "<mapping>"

    @property
    def n_steps(self) -> int:
        """Number of communication steps."""
        return int(round(self.stop_time / self.step_size))


# -- loading --------------------------------------------------------------------------------------

def load_scenario(source: str | os.PathLike | Mapping[str, Any], name: str | None = None) -> Scenario:
    """Load and validate a scenario from a TOML file path or an already parsed mapping.

    Raises:
        ScenarioError: the file cannot be read or parsed, or any field is wrong.
    """
    if isinstance(source, Mapping):
        return _Validator("<mapping>", None).scenario(source, name or "scenario")
    path = Path(source)
    label = str(path)
    if not path.is_file():
        raise ScenarioError(f"{label}: no such scenario file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{label}: cannot read the file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{label}: not valid TOML ({exc})") from None
    return _Validator(label, path.parent).scenario(data, name or path.stem)


def _type_name(value: Any) -> str:
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


class _Validator:
    """Checks one scenario document; every error names the file and the field."""

    def __init__(self, label: str, folder: Path | None):
        self.label = label
        self.folder = folder

    def fail(self, where: str, message: str):
        raise ScenarioError(f"{self.label}: {where}: {message}")

    def table(self, value: Any, where: str, allowed: set[str], required: set[str] = frozenset()) -> dict:
        if not isinstance(value, Mapping):
            self.fail(where, f"must be a table, got {_type_name(value)}")
        for key in value:
            if not isinstance(key, str) or key not in allowed:
                self.fail(f"{where}.{key}" if where else str(key),
                          f"unknown field; allowed: {', '.join(sorted(allowed))}")
        for key in sorted(required):
            if key not in value:
                self.fail(f"{where}.{key}" if where else key, "is required")
        return dict(value)

    def number(self, value: Any, where: str, positive: bool = False, nonnegative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(where, f"must be a number, got {_type_name(value)} {value!r}")
        if not math.isfinite(value):
            self.fail(where, f"must be finite, got {value!r}")
        if positive and not value > 0:
            self.fail(where, f"must be > 0, got {value!r}")
        if nonnegative and not value >= 0:
            self.fail(where, f"must be >= 0, got {value!r}")
        return float(value)

    def string(self, value: Any, where: str, choices: tuple[str, ...] | None = None) -> str:
        if not isinstance(value, str):
            self.fail(where, f"must be a string, got {_type_name(value)} {value!r}")
        if choices is not None and value not in choices:
            self.fail(where, f"{value!r} is not allowed; allowed: {', '.join(choices)}")
        return value

    def reference(self, value: Any, where: str) -> str:
        text = self.string(value, where)
        instance, _, variable = text.partition(".")
        if instance not in INSTANCES or not variable:
            self.fail(where, f"{text!r} must be '<instance>.<variable>' with instance one of {', '.join(INSTANCES)}")
        return text

    def scenario(self, data: Mapping[str, Any], default_name: str) -> Scenario:
        doc = self.table(data, "", _TOP_LEVEL, {"scenario", "command"})
        head = self.table(doc["scenario"], "scenario", _SCENARIO_FIELDS, {"stop_time", "step_size"})
        stop_time = self.number(head["stop_time"], "scenario.stop_time", positive=True)
        step_size = self.number(head["step_size"], "scenario.step_size", positive=True)
        steps = stop_time / step_size
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
            self.fail("scenario.stop_time", f"{stop_time!r} s is not a whole number of steps of {step_size!r} s")
        algorithm = self.string(head.get("algorithm", "gauss-seidel"), "scenario.algorithm", ALGORITHMS)
        order = tuple(self.order(head.get("order", list(INSTANCES))))
        scenario = Scenario(
            name=self.string(head.get("name", default_name), "scenario.name"),
            description=self.string(head.get("description", ""), "scenario.description"),
            stop_time=stop_time, step_size=step_size, algorithm=algorithm, order=order,
            command=self.command(doc["command"]),
            plant=self.parameters(doc.get("plant", {}), "plant", lambda: PlantParameters),
            controller=self.parameters(doc.get("controller", {}), "controller", _controller_parameters_type),
            road=tuple(self.road(doc.get("road", []), stop_time)),
            events=tuple(self.events(doc.get("events", []), stop_time)),
            connections=tuple(self.connections(doc["connections"])) if "connections" in doc else DEFAULT_CONNECTIONS,
            fmus=self.fmus(doc.get("fmus", {})),
            output=self.output(doc.get("output", {})),
            source=self.label,
        )
        return scenario

    def order(self, value: Any) -> list[str]:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value) \
                or sorted(value) != sorted(INSTANCES):
            self.fail("scenario.order", f"must list each of {', '.join(INSTANCES)} exactly once, got {value!r}")
        return value

    def command(self, value: Any) -> Command:
        head = self.table(value, "command", {"type"} | set().union(*_COMMAND_FIELDS.values()), {"type"})
        kind = self.string(head["type"], "command.type", COMMAND_TYPES)
        required = {"constant": {"value"}, "step": {"amplitude"}, "pulse": {"amplitude", "width"},
                    "ramp": {"start", "end", "final"}, "table": {"times", "values"}}[kind]
        settings = self.table({k: v for k, v in head.items() if k != "type"}, "command", _COMMAND_FIELDS[kind], required)
        checked: dict[str, Any] = {}
        for key, item in settings.items():
            where = f"command.{key}"
            if key == "interpolation":
                checked[key] = self.string(item, where, ("linear", "hold"))
            elif key in ("times", "values"):
                if not isinstance(item, list) or not item:
                    self.fail(where, f"must be a non-empty array of numbers, got {_type_name(item)}")
                checked[key] = [self.number(x, f"{where}[{j}]") for j, x in enumerate(item)]
            else:
                checked[key] = self.number(item, where, positive=key == "width", nonnegative=key in ("start", "end"))
        if kind == "ramp" and not checked["end"] > checked["start"]:
            self.fail("command.end", f"must be after command.start ({checked['start']!r} s)")
        if kind == "table":
            if len(checked["times"]) != len(checked["values"]):
                self.fail("command.values", f"needs as many entries as command.times ({len(checked['times'])})")
            if any(b <= a for a, b in zip(checked["times"], checked["times"][1:])):
                self.fail("command.times", "must be strictly increasing")
        return Command(kind, checked)

    def parameters(self, value: Any, instance: str, params_type: Callable[[], type]) -> dict:
        """Check overrides against the parameter dataclass returned by ``params_type()``."""
        if not isinstance(value, Mapping):
            self.fail(instance, f"must be a table of parameter values, got {_type_name(value)}")
        if not value:
            return {}
        known = {name: (default, meta) for name, default, meta in describe(params_type())}
        checked = {}
        for name, item in value.items():
            where = f"{instance}.{name}"
            if name not in known:
                self.fail(where, f"unknown parameter; parameters of {instance}: {', '.join(known)}")
            default, meta = known[name]
            expected = type(default)
            if expected is float and isinstance(item, int) and not isinstance(item, bool):
                item = float(item)
            if type(item) is not expected:
                self.fail(where, f"must be a {_type_name(default)}, got {_type_name(item)} {item!r}")
            try:
                checked[name] = check_value(name, item, meta["constraint"], f"{instance} parameter")
            except ParameterError as exc:
                self.fail(where, str(exc))
        return checked

    def time_in_run(self, value: Any, where: str, stop_time: float) -> float:
        """A time [s] of an event: a number in [0, stop_time]."""
        t = self.number(value, where, nonnegative=True)
        if t > stop_time:
            self.fail(where, f"{t!r} s is after scenario.stop_time ({stop_time!r} s)")
        return t

    def road(self, value: Any, stop_time: float) -> list[RoadChange]:
        if not isinstance(value, list):
            self.fail("road", f"must be an array of tables ([[road]]), got {_type_name(value)}")
        changes = []
        for k, item in enumerate(value):
            where = f"road[{k}]"
            entry = self.table(item, where, {"surface", "at_time", "at_distance"}, {"surface"})
            surface = self.string(entry["surface"], f"{where}.surface", SURFACE_CHOICES)
            if ("at_time" in entry) == ("at_distance" in entry):
                self.fail(where, "needs exactly one of at_time [s] or at_distance [m]")
            if "at_time" in entry:
                changes.append(RoadChange(surface, at_time=self.time_in_run(entry["at_time"], f"{where}.at_time",
                                                                            stop_time)))
            else:
                changes.append(RoadChange(surface, at_distance=self.number(entry["at_distance"], f"{where}.at_distance",
                                                                          nonnegative=True)))
        return changes

    def events(self, value: Any, stop_time: float) -> list[ScenarioEvent]:
        if not isinstance(value, list):
            self.fail("events", f"must be an array of tables ([[events]]), got {_type_name(value)}")
        events = []
        for k, item in enumerate(value):
            where = f"events[{k}]"
            entry = self.table(item, where, {"time", "when", "set", "value"}, {"set", "value"})
            target = self.reference(entry["set"], f"{where}.set")
            item_value = entry["value"]
            if isinstance(item_value, (list, dict)):
                self.fail(f"{where}.value", f"must be a number, boolean or string, got {_type_name(item_value)}")
            if ("time" in entry) == ("when" in entry):
                self.fail(where, "needs exactly one of time [s] or when (a condition such as 'plant.x >= 5')")
            instance, _, name = target.partition(".")
            params_type = (lambda: PlantParameters) if instance == "plant" else _controller_parameters_type
            if name in {n for n, _d, _m in describe(params_type())}:  # a parameter: check it like an override
                item_value = self.parameters({name: item_value}, instance, params_type)[name]
            if "time" in entry:
                events.append(ScenarioEvent(target, item_value,
                                            time=self.time_in_run(entry["time"], f"{where}.time", stop_time)))
            else:
                condition = self.string(entry["when"], f"{where}.when")
                try:  # the master's own parser of conditions, so both accept the same language
                    parsed = ThresholdEvent.from_condition(condition, target, item_value)
                except ConfigurationError as exc:
                    self.fail(f"{where}.when", str(exc))
                self.reference(parsed.variable, f"{where}.when")
                events.append(ScenarioEvent(target, item_value, condition=condition))
        return events

    def connections(self, value: Any) -> list[tuple[str, str]]:
        if not isinstance(value, list) or not value:
            self.fail("connections", f"must be a non-empty array of tables ([[connections]]), got {_type_name(value)}")
        pairs = []
        for k, item in enumerate(value):
            entry = self.table(item, f"connections[{k}]", {"from", "to"}, {"from", "to"})
            pairs.append((self.reference(entry["from"], f"connections[{k}].from"),
                          self.reference(entry["to"], f"connections[{k}].to")))
        return pairs

    def fmus(self, value: Any) -> dict:
        entry = self.table(value, "fmus", set(INSTANCES))
        paths = {}
        for instance, item in entry.items():
            path = Path(self.string(item, f"fmus.{instance}"))
            if not path.is_absolute() and self.folder is not None:
                path = self.folder / path
            if path.suffix != ".fmu":
                self.fail(f"fmus.{instance}", f"{str(path)!r} must be an .fmu file")
            paths[instance] = str(path)
        return paths

    def output(self, value: Any) -> tuple[str, ...] | None:
        entry = self.table(value, "output", {"variables"})
        if "variables" not in entry:
            return None
        variables = entry["variables"]
        if not isinstance(variables, list) or not variables:
            self.fail("output.variables", f"must be a non-empty array of 'instance.variable' names, got {variables!r}")
        return tuple(self.reference(v, f"output.variables[{k}]") for k, v in enumerate(variables))


def _controller_parameters_type():
    """The controller's parameter dataclass (imported late: the control package is optional here)."""
    from .control.controller import ControllerParameters

    return ControllerParameters


def check_against_fmus(scenario: Scenario, model_descriptions: Mapping[str, Any]) -> None:
    """Check connections, events and outputs against the FMUs' model descriptions.

    Args:
        model_descriptions: instance name -> ``fmpy.read_model_description`` result.

    Raises:
        ScenarioError: a named variable does not exist or has the wrong causality.
    """
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in model_descriptions.items()}

    def lookup(reference: str, where: str, causalities: tuple[str, ...] | None = None):
        instance, _, name = reference.partition(".")
        var = variables[instance].get(name)
        if var is None or (causalities and var.causality not in causalities):
            wanted = [n for n, v in variables[instance].items() if not causalities or v.causality in causalities]
            kind = "an " + " or ".join(causalities) if causalities else "a variable"
            raise ScenarioError(f"{scenario.source}: {where}: {reference!r} is not {kind} of {instance}; "
                                f"{instance} has: {', '.join(wanted)}")
        return var

    for k, (source, target) in enumerate(scenario.connections):
        lookup(source, f"connections[{k}].from", ("output",))
        lookup(target, f"connections[{k}].to", ("input",))
    for k, event in enumerate(scenario.events):
        lookup(event.target, f"events[{k}].set", ("input", "parameter"))
        if event.condition:
            lookup(event.condition.split()[0], f"events[{k}].when")
    for k, pattern in enumerate(scenario.output or ()):
        if "*" not in pattern and "?" not in pattern:
            lookup(pattern, f"output.variables[{k}]")
