"""The exchange plan: every FMI call of a run's stepping loop, precomputed once after instantiation.

An exchange is a list of :class:`Stage` objects, each executed in this order:

* ``gathers`` (:class:`Gather`): copy a value read from an output into the array of an input;
* ``sets`` (:class:`FmiCall` of ``fmi2SetXxx``): set a group of inputs of one FMU and one kind;
* ``gets`` (:class:`FmiCall` of ``fmi2GetXxx``): read a group of outputs of one FMU into the read
  buffer of their kind (one contiguous block per FMU and kind).

Which stages exist follows from the algorithm (see :mod:`antislip_fmu.cosim.master`):
Gauss-Seidel has one stage per FMU in the order (forward connections, then its outputs) and a final
stage re-setting the back edges; Jacobi reads everything first, then sets every input.

The records are frozen slots dataclasses: the loop reads every field by name, at about the cost of
unpacking a plain tuple (measured: 57 against 48 ns per FMI call; unpacking a NamedTuple took 84 ns,
because CPython's fast path for unpacking is for exact tuples only).
"""

from __future__ import annotations

from ctypes import POINTER, addressof, c_uint, cast, sizeof
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .config import GAUSS_SEIDEL, RunConfig
from .events import ThresholdEvent, TimedEvent
from .loading import CTYPES, FmuInstance
from .references import OPERATORS, parse_reference
from .system import Connection
from .variables import BOOLEAN, INTEGER, REAL, kind_of

__all__ = ["ExchangePlan", "Stage", "FmiCall", "Gather", "run_exchange"]

_EXCHANGED_KINDS = (REAL, INTEGER, BOOLEAN)


@dataclass(frozen=True, slots=True)
class FmiCall:
    """One ``fmi2SetXxx``/``fmi2GetXxx`` call on a group of variables of one FMU."""

    function: Callable[..., int]  #: the raw ctypes function
    component: Any  #: the fmi2Component
    value_references: Any  #: ctypes array of value references
    count: int  #: number of variables
    values: Any  #: ctypes array (set) or pointer into the read buffer (get)
    instance: FmuInstance  #: for status checks
    label: str  #: function and variables, for error messages


@dataclass(frozen=True, slots=True)
class Gather:
    """Copy ``source[source_index]`` (a read buffer) to ``target[target_index]`` (an input array)."""

    target: Any
    target_index: int
    source: Any
    source_index: int


@dataclass(frozen=True, slots=True)
class Stage:
    """Gathers, then set calls, then get calls."""

    gathers: list[Gather]
    sets: list[FmiCall]
    gets: list[FmiCall]


@dataclass(frozen=True, slots=True)
class RecordCopy:
    """Copy read values of one kind into the record row: ``row[columns] = source[selection]``."""

    columns: Any  #: slice or index array into the row
    source: np.ndarray  #: numpy view of a read buffer
    selection: Any  #: index array into ``source``, or None for all of it


@dataclass(frozen=True, slots=True)
class Threshold:
    """A pending threshold event: fires when ``compare(buffer[index], threshold)``."""

    buffer: Any
    index: int
    compare: Callable[[Any, Any], bool]
    threshold: float
    event: ThresholdEvent
    value: Any


@dataclass(frozen=True, slots=True)
class Stepper:
    """``fmi2DoStep`` of one instance."""

    do_step: Callable[..., int]
    component: Any
    instance: FmuInstance


def run_exchange(stages: Sequence[Stage], t: float) -> None:
    """Run one exchange at simulation time ``t`` [s]; a failing call raises SimulationError."""
    for stage in stages:
        for gather in stage.gathers:
            gather.target[gather.target_index] = gather.source[gather.source_index]
        for call in stage.sets:
            status = call.function(call.component, call.value_references, call.count, call.values)
            if status:
                call.instance.check(status, call.label, t)
        for call in stage.gets:
            status = call.function(call.component, call.value_references, call.count, call.values)
            if status:
                call.instance.check(status, call.label, t)


class ExchangePlan:
    """Buffers, calls and stages of one run, for instantiated FMUs.

    Attributes:
        init_stages, stages: the exchange in initialization mode and at every communication point.
        record_copies: :class:`RecordCopy` per kind.
        timed: step index -> [(event, value)] of the timed events.
        thresholds: pending :class:`Threshold` events.
        external_tables, external_functions, external_sets: the external inputs.
        steppers: :class:`Stepper` per instance, in the order.
    """

    def __init__(self, config: RunConfig, instances: Mapping[str, FmuInstance]) -> None:
        """Compile the plan (the instances must be instantiated: their components are used)."""
        self.config = config
        self.system = config.system
        self.instances = instances
        self.position = {name: i for i, name in enumerate(config.order)}
        self._build_read_buffers()
        self._build_exchanges()
        self._build_recording()
        self._build_external_inputs()
        self._build_events()
        self.fired: list[dict[str, Any]] = []  # events applied so far: {"time", "kind", "event"}
        self.steppers = [Stepper(instances[n].do_step_function, instances[n].component, instances[n])
                         for n in config.order]

    def _call(self, instance: FmuInstance, function: Callable[..., int], vrs: Any, n: int, values: Any,
              label: str) -> FmiCall:
        return FmiCall(function, instance.component, vrs, n, values, instance, label)

    def _build_read_buffers(self) -> None:
        """One ctypes array per kind; each FMU's outputs to read are one contiguous block."""
        config, system = self.config, self.system
        needed: dict[str, list[str]] = {name: [] for name in system.names}
        # a recorded connected input is recorded from its source: after the exchange it holds exactly
        # the source value read in this exchange, while reading the FMU in its stage could precede the
        # Gauss-Seidel re-set
        self.record_sources = []
        for reference in config.record:
            connection = system.connection_to(reference)
            self.record_sources.append(reference if connection is None else connection.source)
        extra = [c.source for c in system.connections] + config.threshold_variables()
        for reference in self.record_sources + extra:
            instance, var_name = parse_reference(reference)
            if var_name not in needed[instance]:
                needed[instance].append(var_name)
        self.read_index: dict[str, tuple[str, int]] = {}
        layout: dict[str, list[tuple[str, Any]]] = {kind: [] for kind in _EXCHANGED_KINDS}
        for name in system.names:
            for var_name in needed[name]:
                variable = system.variable(f"{name}.{var_name}")
                kind = kind_of(variable)
                self.read_index[f"{name}.{var_name}"] = (kind, len(layout[kind]))
                layout[kind].append((name, variable))
        self.buffers = {kind: (CTYPES[kind] * max(len(layout[kind]), 1))() for kind in _EXCHANGED_KINDS}
        self.gets: dict[str, list[FmiCall]] = {name: [] for name in system.names}
        for kind in _EXCHANGED_KINDS:
            entries = layout[kind]
            element = sizeof(CTYPES[kind])
            start = 0
            while start < len(entries):
                name = entries[start][0]
                stop = start
                while stop < len(entries) and entries[stop][0] == name:
                    stop += 1
                instance = self.instances[name]
                vrs = (c_uint * (stop - start))(*[v.valueReference for _, v in entries[start:stop]])
                pointer = cast(addressof(self.buffers[kind]) + start * element, POINTER(CTYPES[kind]))
                self.gets[name].append(self._call(instance, instance.get_functions[kind], vrs, stop - start,
                                                  pointer, f"fmi2Get{kind}"))
                start = stop

    def _set_stage(self, connections: Sequence[Connection], gets: list[FmiCall]) -> Stage:
        """A stage setting ``connections`` (grouped per target FMU and kind), then calling ``gets``."""
        groups: dict[tuple[str, str], list[Connection]] = {}
        for connection in connections:
            kind = kind_of(self.system.variable(connection.target))
            groups.setdefault((connection.target_fmu, kind), []).append(connection)
        gathers: list[Gather] = []
        sets: list[FmiCall] = []
        for (name, kind), members in groups.items():
            instance = self.instances[name]
            values = (CTYPES[kind] * len(members))()
            vrs = (c_uint * len(members))(*[self.system.variable(c.target).valueReference for c in members])
            for j, connection in enumerate(members):
                src_kind, i = self.read_index[connection.source]
                gathers.append(Gather(values, j, self.buffers[src_kind], i))
            label = f"fmi2Set{kind}({', '.join(c.target_variable for c in members)})"
            sets.append(self._call(instance, instance.set_functions[kind], vrs, len(members), values, label))
        return Stage(gathers, sets, gets)

    def _build_exchanges(self) -> None:
        order, position = self.config.order, self.position
        connections = self.system.connections
        back = [c for c in connections if position[c.source_fmu] >= position[c.target_fmu]]
        all_gets = [g for name in order for g in self.gets[name]]
        # initialization: read everything, then an ordered pass setting all inputs, then back edges
        init_stages = [Stage([], [], all_gets)]
        init_stages += [self._set_stage([c for c in connections if c.target_fmu == name], self.gets[name])
                        for name in order]
        init_stages.append(self._set_stage(back, []))
        if self.config.algorithm == GAUSS_SEIDEL:
            stages = [self._set_stage([c for c in connections if c.target_fmu == name
                                       and position[c.source_fmu] < position[name]], self.gets[name])
                      for name in order]
            stages.append(self._set_stage(back, []))
        else:
            stages = [Stage([], [], all_gets), self._set_stage(connections, [])]
        self.stages = [s for s in stages if s.gathers or s.sets or s.gets]
        self.init_stages = [s for s in init_stages if s.gathers or s.sets or s.gets]

    def _build_recording(self) -> None:
        self.record_copies: list[RecordCopy] = []
        for kind in _EXCHANGED_KINDS:
            pairs = [(c + 1, self.read_index[ref][1]) for c, ref in enumerate(self.record_sources)
                     if self.read_index[ref][0] == kind]
            if not pairs:
                continue
            source = np.ctypeslib.as_array(self.buffers[kind])
            cols = [c for c, _ in pairs]
            idx = [i for _, i in pairs]
            contiguous = cols == list(range(cols[0], cols[0] + len(cols)))
            columns: Any = slice(cols[0], cols[0] + len(cols)) if contiguous else np.array(cols)
            whole = idx == list(range(len(idx))) and len(idx) == len(source)
            self.record_copies.append(RecordCopy(columns, source, None if whole else np.array(idx)))

    def _build_external_inputs(self) -> None:
        self.external_tables: list[tuple[Any, int, list[Any]]] = []
        self.external_functions: list[tuple[Any, int, Callable[[float], Any], str, str]] = []
        self.external_sets: list[FmiCall] = []
        groups: dict[tuple[str, str], list[tuple[str, Any]]] = {}
        for target, external in self.config.external_inputs.items():
            kind = kind_of(self.system.variable(target))
            groups.setdefault((parse_reference(target)[0], kind), []).append((target, external))
        times = self.config.grid.times()
        for (name, kind), members in groups.items():
            instance = self.instances[name]
            values = (CTYPES[kind] * len(members))()
            variables = [self.system.variable(t) for t, _ in members]
            vrs = (c_uint * len(members))(*[v.valueReference for v in variables])
            for j, ((target, external), variable) in enumerate(zip(members, variables)):
                if external.function is None:
                    held = variable.variability == "discrete"
                    self.external_tables.append((values, j, external.sample(times, kind, hold=held)))
                else:
                    self.external_functions.append((values, j, external.function, target, kind))
            label = f"fmi2Set{kind}({', '.join(parse_reference(t)[1] for t, _ in members)})"
            self.external_sets.append(self._call(instance, instance.set_functions[kind], vrs, len(members), values,
                                                 label))

    def _build_events(self) -> None:
        self.timed: dict[int, list[tuple[TimedEvent, Any]]] = {}
        self.thresholds: list[Threshold] = []
        for scheduled in self.config.events:
            event = scheduled.event
            if isinstance(event, TimedEvent):
                self.timed.setdefault(scheduled.step, []).append((event, scheduled.value))
            else:
                kind, i = self.read_index[event.variable]
                condition = event.condition
                self.thresholds.append(Threshold(self.buffers[kind], i, OPERATORS[condition.operator],
                                                 condition.threshold, event, scheduled.value))
