"""The exchange plan: every FMI call of a run's stepping loop, precomputed once after instantiation.

An exchange is a list of operations, run in order by the C stepping loop
(:mod:`antislip_fmu.cosim.kernel`):

* :class:`~antislip_fmu.cosim.kernel.Copy`: copy a value read from an output into the array of an
  input (a gather);
* :class:`~antislip_fmu.cosim.kernel.Call`: one ``fmi2SetXxx`` call setting a group of inputs of one
  FMU and one kind, or one ``fmi2GetXxx`` call reading a group of outputs of one FMU into the read
  buffer of their kind (one contiguous block per FMU and kind).

Which operations exist follows from the algorithm (see :mod:`antislip_fmu.cosim.master`):
Gauss-Seidel has, per FMU in the order, the gathers and sets of its forward connections, then the
gets of its outputs, and finally the gathers and sets of the back edges; Jacobi reads everything
first, then sets every input. Every call is a :class:`~antislip_fmu.cosim.kernel.CallSite` (its
instance and label, for status checks, warnings and the profile). :meth:`ExchangePlan.kernel` hands
all of it to the C loop as one :class:`~antislip_fmu.cosim.kernel.LoopPlan`.
"""

from __future__ import annotations

from ctypes import POINTER, addressof, c_uint, cast, sizeof
from typing import Any, Callable, Collection, Mapping, NamedTuple, Sequence

import numpy as np

from ..timegrid import TimeGrid
from .config import GAUSS_SEIDEL, RunConfig, ScheduledEvent
from .events import TimedEvent
from .inputs import ExternalInput, sampling_of
from .kernel import Call, CallSite, Copy, LoopPlan, RecordedColumn, Stepper, SteppingKernel, ThresholdCheck, ValueSlot
from .loading import CTYPES, FmuInstance
from .references import parse_reference
from .system import Connection
from .variables import BOOLEAN, INTEGER, REAL, kind_of

__all__ = ["ExchangePlan", "ExternalSamples", "SampledInput", "CallableInput"]

_EXCHANGED_KINDS = (REAL, INTEGER, BOOLEAN)
#: Communication points sampled at a time for the external tables and signals (8 bytes each).
SAMPLE_WINDOW = 4096


class ExchangePlan:
    """Buffers, calls and operations of one run, for instantiated FMUs.

    Attributes:
        sites: every :class:`~antislip_fmu.cosim.kernel.CallSite` of the run.
        init_exchange, exchange: the operations in initialization mode and at every communication
            point.
        read_slots: ``"<instance>.<variable>"`` -> where the exchange reads its value
            (:class:`~antislip_fmu.cosim.kernel.ValueSlot`), for every output read.
        columns: the recorded columns (:class:`~antislip_fmu.cosim.kernel.RecordedColumn`).
        timed: step index -> the timed events (:class:`~antislip_fmu.cosim.config.ScheduledEvent`) at it.
        thresholds: the threshold events (:class:`~antislip_fmu.cosim.config.ScheduledEvent`), in
            the order of ``threshold_checks``.
        threshold_checks: their conditions (:class:`~antislip_fmu.cosim.kernel.ThresholdCheck`).
        samples: the tables and signals of the external inputs (:class:`ExternalSamples`).
        external_functions: the callable external inputs (:class:`CallableInput`).
        external_sets: the ``fmi2SetXxx`` calls of the external inputs.
        steppers: ``fmi2DoStep`` of every instance, in the order (:class:`~antislip_fmu.cosim.kernel.Stepper`).
    """

    def __init__(self, config: RunConfig, instances: Mapping[str, FmuInstance]) -> None:
        """Compile the plan (the instances must be instantiated: their components are used)."""
        self.config = config
        self.system = config.system
        self.instances = instances
        self.position = {name: i for i, name in enumerate(config.order)}
        self.sites: list[CallSite] = []
        self._build_read_buffers()
        self._build_exchanges()
        self._build_recording()
        self._build_external_inputs()
        self._build_events()
        self.fired: list[dict[str, Any]] = []  # events applied so far: {"time", "kind", "event"}
        self.steppers = [Stepper(instances[n].do_step_function, instances[n].component,
                                 self._site(instances[n], "doStep", "fmi2DoStep")) for n in config.order]

    def kernel(self, rows: np.ndarray) -> SteppingKernel:
        """The C stepping loop of this plan, recording into ``rows`` (the recorder's buffer)."""
        return SteppingKernel(LoopPlan(sites=self.sites, exchange=self.exchange, steppers=self.steppers,
                                       columns=self.columns, thresholds=self.threshold_checks, samples=self.samples,
                                       external_sets=self.external_sets, grid=self.config.grid), rows)

    def without_sets_to(self, operations: Sequence[Copy | Call], names: Collection[str]) -> list[Copy | Call]:
        """``operations`` without the ``fmi2SetXxx`` calls to the instances ``names`` (FMUs that ended
        the simulation: FMI 2.0 allows no set call in the state a discarded step leaves them in)."""
        return [op for op in operations if not (isinstance(op, Call) and self.sites[op.site].category == "set"
                                                and self.sites[op.site].instance.name in names)]

    def stepper_after(self, site: int) -> int:
        """Index in :attr:`steppers` of the stepper after the one of call site ``site``."""
        return [stepper.site for stepper in self.steppers].index(site) + 1

    def _site(self, instance: FmuInstance, category: str, label: str) -> int:
        self.sites.append(CallSite(instance, category, label))
        return len(self.sites) - 1

    def _call(self, instance: FmuInstance, function: Any, vrs: Any, values: Any, category: str, label: str) -> Call:
        return Call(self._site(instance, category, label), function, instance.component, vrs, values)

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
        layout: dict[str, list[tuple[str, Any]]] = {kind: [] for kind in _EXCHANGED_KINDS}
        for name in system.names:
            for var_name in needed[name]:
                variable = system.variable(f"{name}.{var_name}")
                layout[kind_of(variable)].append((name, variable))
        self.buffers = {kind: (CTYPES[kind] * max(len(layout[kind]), 1))() for kind in _EXCHANGED_KINDS}
        self.read_slots: dict[str, ValueSlot] = {
            f"{name}.{variable.name}": ValueSlot(self.buffers[kind], i, kind == REAL)
            for kind in _EXCHANGED_KINDS for i, (name, variable) in enumerate(layout[kind])}
        self.gets: dict[str, list[Call]] = {name: [] for name in system.names}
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
                label = f"fmi2Get{kind}({', '.join(v.name for _, v in entries[start:stop])})"
                self.gets[name].append(self._call(instance, instance.get_functions[kind], vrs, pointer, "get", label))
                start = stop

    def _set_call(self, name: str, kind: str, variables: Sequence[Any]) -> Call:
        """The ``fmi2Set<kind>`` call of FMU ``name`` that sends its values array (``call.values``,
        new, zeros) to ``variables`` (model variables of that kind, in the array's order)."""
        instance = self.instances[name]
        values = (CTYPES[kind] * len(variables))()
        vrs = (c_uint * len(variables))(*[v.valueReference for v in variables])
        label = f"fmi2Set{kind}({', '.join(v.name for v in variables)})"
        return self._call(instance, instance.set_functions[kind], vrs, values, "set", label)

    def _sets(self, connections: Sequence[Connection]) -> list[Copy | Call]:
        """Gathers and set calls for ``connections``, grouped per target FMU and kind."""
        groups: dict[tuple[str, str], list[Connection]] = {}
        for connection in connections:
            kind = kind_of(self.system.variable(connection.target))
            groups.setdefault((connection.target_fmu, kind), []).append(connection)
        gathers: list[Copy | Call] = []
        sets: list[Copy | Call] = []
        for (name, kind), members in groups.items():
            call = self._set_call(name, kind, [self.system.variable(c.target) for c in members])
            for j, connection in enumerate(members):
                source = self.read_slots[connection.source]
                gathers.append(Copy(call.values, j, source.buffer, source.index, kind == REAL))
            sets.append(call)
        return gathers + sets

    def _build_exchanges(self) -> None:
        order, position = self.config.order, self.position
        connections = self.system.connections
        back = [c for c in connections if position[c.source_fmu] >= position[c.target_fmu]]
        all_gets = [g for name in order for g in self.gets[name]]
        # initialization: read everything, then an ordered pass setting all inputs, then back edges
        self.init_exchange = list(all_gets)
        for name in order:
            self.init_exchange += self._sets([c for c in connections if c.target_fmu == name]) + self.gets[name]
        self.init_exchange += self._sets(back)
        if self.config.algorithm == GAUSS_SEIDEL:
            self.exchange = []
            for name in order:
                self.exchange += self._sets([c for c in connections if c.target_fmu == name
                                             and position[c.source_fmu] < position[name]]) + self.gets[name]
            self.exchange += self._sets(back)
        else:
            self.exchange = all_gets + self._sets(connections)

    def _build_recording(self) -> None:
        self.columns = [RecordedColumn(self.read_slots[reference], column)
                        for column, reference in enumerate(self.record_sources, start=1)]

    def _build_external_inputs(self) -> None:
        sampled: list[SampledInput] = []
        self.external_functions: list[CallableInput] = []
        self.external_sets: list[Call] = []
        groups: dict[tuple[str, str], list[tuple[str, Any]]] = {}
        for target, external in self.config.external_inputs.items():
            kind = kind_of(self.system.variable(target))
            groups.setdefault((parse_reference(target)[0], kind), []).append((target, external))
        for (name, kind), members in groups.items():
            variables = [self.system.variable(t) for t, _ in members]
            call = self._set_call(name, kind, variables)
            for j, ((target, external), variable) in enumerate(zip(members, variables)):
                if external.function is None:
                    sampled.append(SampledInput(call.values, j, external, *sampling_of(variable)))
                else:
                    self.external_functions.append(CallableInput(call.values, j, external.function, target, kind))
            self.external_sets.append(call)
        self.samples = ExternalSamples(sampled, bool(self.external_functions), self.config.grid)

    def _build_events(self) -> None:
        self.timed: dict[int, list[ScheduledEvent]] = {}
        self.thresholds: list[ScheduledEvent] = []
        self.threshold_checks: list[ThresholdCheck] = []
        for scheduled in self.config.events:
            event = scheduled.event
            if isinstance(event, TimedEvent):
                self.timed.setdefault(scheduled.step, []).append(scheduled)
            else:
                condition = event.condition
                self.thresholds.append(scheduled)
                self.threshold_checks.append(ThresholdCheck(self.read_slots[event.variable], condition.operator,
                                                            float(condition.threshold)))


class SampledInput(NamedTuple):
    """An external table or signal: sampled a window of points at a time (:class:`ExternalSamples`)
    and copied by the C loop into the values array of its set call."""

    values: Any  #: ctypes values array of its ``fmi2SetXxx`` call
    index: int  #: its element in ``values``
    external: ExternalInput  #: the table or signal
    kind: str  #: REAL, INTEGER or BOOLEAN (the FMI type of the input)
    hold: bool  #: a discrete Real input: its table is held, not interpolated


class CallableInput(NamedTuple):
    """An external input given as a callable ``u(t)``: Python evaluates it at every communication
    point and writes the value into the values array of its set call."""

    values: Any  #: ctypes values array of its ``fmi2SetXxx`` call
    index: int  #: its element in ``values``
    function: Callable[[float], Any]  #: ``u(t)``, ``t`` in seconds
    target: str  #: the input, ``"<instance>.<variable>"``
    kind: str  #: REAL, INTEGER or BOOLEAN (the FMI type of the input)


class ExternalSamples:
    """The external tables and signals sampled on a window of communication points.

    The C loop reads the values at point ``k`` from ``arrays[i][k - base]`` and sets the external
    inputs at the points whose ``changes[k - base]`` flag is set: where any value differs from the
    previous point's (always at ``t_0``; with a callable input, which Python evaluates per point, at
    every point), since an FMU holds its inputs between two set calls. :meth:`load` samples the next
    window when the run reaches it, so memory does not grow with the run's length.

    Args:
        entries: the tables and signals (:class:`SampledInput`).
        every_point: a callable input exists (the inputs are set at every point).
        grid: the run's communication points.

    A window holds :data:`SAMPLE_WINDOW` points (at least 2, so that it always spans one grid step).
    """

    def __init__(self, entries: Sequence[SampledInput], every_point: bool, grid: TimeGrid) -> None:
        self.entries = list(entries)
        self.every_point = every_point
        self.grid = grid
        self.length = max(2, min(SAMPLE_WINDOW, grid.n_steps + 1))
        self.arrays = [np.zeros(self.length, dtype=np.float64 if entry.kind == REAL else np.intc)
                       for entry in self.entries]
        self.changes = np.zeros(self.length, dtype=np.uint8)
        self.base = self.end = 0

    def load(self, k: int) -> None:
        """Sample the window that starts at point ``k`` (or ends at the last point ``n``, if the
        run is that close to its end), with the change flags; sets :attr:`base` and :attr:`end`."""
        n = self.grid.n_steps
        base = max(0, min(k, n + 1 - self.length))
        first = max(base - 1, 0)  # one point before the window: the change flag at its first point
        times = self.grid.points(first, base + self.length - first)
        changed = np.zeros(self.length, dtype=bool)
        for array, entry in zip(self.arrays, self.entries):
            sampled = np.asarray(entry.external.sample(times, entry.kind, hold=entry.hold), dtype=array.dtype)
            current = sampled[base - first:]
            previous = sampled[:-1] if base > 0 else np.concatenate((sampled[:1], sampled[:-1]))
            changed |= current != previous
            array[:] = current
        if self.every_point:
            changed[:] = True
        if base == 0:
            changed[0] = True
        self.changes[:] = changed
        self.base, self.end = base, base + self.length
