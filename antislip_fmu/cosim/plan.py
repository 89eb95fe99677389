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
instance and label, for status checks, warnings and the profile).
"""

from __future__ import annotations

from ctypes import POINTER, addressof, c_uint, cast, sizeof
from typing import Any, Mapping, Sequence

import numpy as np

from ..timegrid import TimeGrid
from .config import GAUSS_SEIDEL, RunConfig
from .events import ThresholdEvent, TimedEvent
from .inputs import sampling_of
from .kernel import Call, CallSite, Copy, SteppingKernel
from .loading import CTYPES, FmuInstance
from .references import parse_reference
from .system import Connection
from .variables import BOOLEAN, INTEGER, REAL, kind_of

__all__ = ["ExchangePlan", "ExternalSamples"]

_EXCHANGED_KINDS = (REAL, INTEGER, BOOLEAN)
#: Communication points sampled at a time for the external tables and signals (8 bytes each).
SAMPLE_WINDOW = 4096


class ExchangePlan:
    """Buffers, calls and operations of one run, for instantiated FMUs.

    Attributes:
        sites: every :class:`~antislip_fmu.cosim.kernel.CallSite` of the run.
        init_exchange, exchange: the operations in initialization mode and at every communication
            point.
        columns: ``(read buffer, index, is_real, row column)`` per recorded column.
        timed: step index -> [(event, value)] of the timed events.
        thresholds: ``(event, value)`` per threshold event, in the order of ``threshold_checks``.
        threshold_checks: ``(read buffer, index, is_real, operator, threshold)`` per threshold event.
        samples: the tables and signals of the external inputs (:class:`ExternalSamples`).
        external_functions: ``(values array, index, function, target, kind)`` per callable one.
        external_sets: the ``fmi2SetXxx`` calls of the external inputs.
        steppers: ``(fmi2DoStep, component, site)`` per instance, in the order.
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
        self.steppers = [(instances[n].do_step_function, instances[n].component,
                          self._site(instances[n], "doStep", "fmi2DoStep")) for n in config.order]

    def kernel(self, rows: np.ndarray) -> SteppingKernel:
        """The C stepping loop of this plan, recording into ``rows`` (the recorder's buffer)."""
        return SteppingKernel(self.sites, self.exchange, self.steppers, self.columns, self.threshold_checks,
                              self.samples, self.external_sets, self.config.grid, rows)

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
        self.read_index: dict[str, tuple[str, int]] = {}
        layout: dict[str, list[tuple[str, Any]]] = {kind: [] for kind in _EXCHANGED_KINDS}
        for name in system.names:
            for var_name in needed[name]:
                variable = system.variable(f"{name}.{var_name}")
                kind = kind_of(variable)
                self.read_index[f"{name}.{var_name}"] = (kind, len(layout[kind]))
                layout[kind].append((name, variable))
        self.buffers = {kind: (CTYPES[kind] * max(len(layout[kind]), 1))() for kind in _EXCHANGED_KINDS}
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

    def _set_call(self, name: str, kind: str, variables: Sequence[Any]) -> tuple[Any, Call]:
        """A values array and the ``fmi2Set<kind>`` call of FMU ``name`` that sends it to ``variables``
        (model variables of that kind, in the array's order)."""
        instance = self.instances[name]
        values = (CTYPES[kind] * len(variables))()
        vrs = (c_uint * len(variables))(*[v.valueReference for v in variables])
        label = f"fmi2Set{kind}({', '.join(v.name for v in variables)})"
        return values, self._call(instance, instance.set_functions[kind], vrs, values, "set", label)

    def _sets(self, connections: Sequence[Connection]) -> list[Copy | Call]:
        """Gathers and set calls for ``connections``, grouped per target FMU and kind."""
        groups: dict[tuple[str, str], list[Connection]] = {}
        for connection in connections:
            kind = kind_of(self.system.variable(connection.target))
            groups.setdefault((connection.target_fmu, kind), []).append(connection)
        gathers: list[Copy | Call] = []
        sets: list[Copy | Call] = []
        for (name, kind), members in groups.items():
            values, call = self._set_call(name, kind, [self.system.variable(c.target) for c in members])
            for j, connection in enumerate(members):
                src_kind, i = self.read_index[connection.source]
                gathers.append(Copy(values, j, self.buffers[src_kind], i, kind == REAL))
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
        self.columns: list[tuple[Any, int, bool, int]] = []
        for column, reference in enumerate(self.record_sources, start=1):
            kind, i = self.read_index[reference]
            self.columns.append((self.buffers[kind], i, kind == REAL, column))

    def _build_external_inputs(self) -> None:
        sampled: list[tuple[Any, int, Any, str, bool]] = []
        self.external_functions: list[tuple[Any, int, Any, str, str]] = []
        self.external_sets: list[Call] = []
        groups: dict[tuple[str, str], list[tuple[str, Any]]] = {}
        for target, external in self.config.external_inputs.items():
            kind = kind_of(self.system.variable(target))
            groups.setdefault((parse_reference(target)[0], kind), []).append((target, external))
        for (name, kind), members in groups.items():
            variables = [self.system.variable(t) for t, _ in members]
            values, call = self._set_call(name, kind, variables)
            for j, ((target, external), variable) in enumerate(zip(members, variables)):
                if external.function is None:
                    sampled.append((values, j, external, *sampling_of(variable)))
                else:
                    self.external_functions.append((values, j, external.function, target, kind))
            self.external_sets.append(call)
        self.samples = ExternalSamples(sampled, bool(self.external_functions), self.config.grid)

    def _build_events(self) -> None:
        self.timed: dict[int, list[tuple[TimedEvent, Any]]] = {}
        self.thresholds: list[tuple[ThresholdEvent, Any]] = []
        self.threshold_checks: list[tuple[Any, int, bool, str, float]] = []
        for scheduled in self.config.events:
            event = scheduled.event
            if isinstance(event, TimedEvent):
                self.timed.setdefault(scheduled.step, []).append((event, scheduled.value))
            else:
                kind, i = self.read_index[event.variable]
                condition = event.condition
                self.thresholds.append((event, scheduled.value))
                self.threshold_checks.append((self.buffers[kind], i, kind == REAL, condition.operator,
                                              float(condition.threshold)))


class ExternalSamples:
    """The external tables and signals sampled on a window of communication points.

    The C loop reads the values at point ``k`` from ``arrays[i][k - base]`` and sets the external
    inputs at the points whose ``changes[k - base]`` flag is set: where any value differs from the
    previous point's (always at ``t_0``; with a callable input, which Python evaluates per point, at
    every point), since an FMU holds its inputs between two set calls. :meth:`load` samples the next
    window when the run reaches it, so memory does not grow with the run's length.

    Args:
        entries: ``(values array, index, external input, kind, hold)`` per table or signal, where
            ``values[index]`` is the element the set call sends and ``hold`` marks a discrete Real
            input (its table is held, not interpolated).
        every_point: a callable input exists (the inputs are set at every point).
        grid: the run's communication points.

    A window holds :data:`SAMPLE_WINDOW` points (at least 2, so that it always spans one grid step).
    """

    def __init__(self, entries: Sequence[tuple[Any, int, Any, str, bool]], every_point: bool, grid: TimeGrid) -> None:
        self.entries = list(entries)
        self.every_point = every_point
        self.grid = grid
        self.length = max(2, min(SAMPLE_WINDOW, grid.n_steps + 1))
        self.arrays = [np.zeros(self.length, dtype=np.float64 if kind == REAL else np.intc)
                       for _v, _j, _e, kind, _h in self.entries]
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
        for array, (_values, _j, external, kind, hold) in zip(self.arrays, self.entries):
            sampled = np.asarray(external.sample(times, kind, hold=hold), dtype=array.dtype)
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
