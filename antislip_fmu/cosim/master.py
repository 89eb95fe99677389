"""The co-simulation master: fixed-step Gauss-Seidel or Jacobi stepping of FMI 2.0 CS FMUs.

Time grid
    Communication points are ``t_k = t_0 + k*h`` for integer ``k = 0 .. n`` (computed from ``k``,
    never accumulated), with ``n = round((t_stop - t_0)/h)``; a stop time that is not a whole
    number of steps (relative mismatch above 1e-9) is rejected. ``doStep(t_k, h)`` advances every
    FMU from ``t_k`` to ``t_{k+1}``.

Initialization (both algorithms)
    instantiate (with a capturing logger) -> ``setupExperiment(t_0, t_stop)`` -> parameter/start
    values, then timed events at ``t_0`` (which act as start values) -> ``enterInitializationMode``
    -> external inputs at ``t_0`` -> initial exchange -> ``exitInitializationMode``. The initial exchange reads every output
    once, then visits the FMUs in the given order, setting all of an FMU's connected inputs from
    the latest known source values and then reading its outputs, and finally re-sets the inputs
    whose source comes later in the order. Direct-feedthrough chains in the order thus see fresh
    values.

Exchange at every communication point t_k
    Gauss-Seidel (explicit order, default: FMUs in the order they were added): for each FMU in
    the order, set its connected inputs from the latest known values of their source outputs,
    then read its outputs -- so a direct-feedthrough FMU's outputs reflect inputs set at ``t_k``.
    After the pass, every input whose source was read after it was set (source later in the
    order, or the FMU itself) is set again with the value read in the pass, so every FMU steps
    with the freshest values. (Such an input is not set a second time at the start of the next
    pass: it still holds that value.) With a plant without feedthrough first and a controller
    ``u = f(state, w)`` second, this is a sampled controller without computation delay.

    Jacobi: read all outputs of all FMUs first (before any connected input is set at ``t_k``),
    then set all connected inputs from those values. Every direct-feedthrough path through a
    connection is therefore delayed by exactly one communication step; paths through states are
    unchanged. (At ``t_0`` the outputs reflect the inputs set in initialization, so the first
    sample is the initialized one.) External inputs and timed events are applied before the
    exchange under both algorithms, so they are not delayed.

    Then ``doStep(t_k, h)`` on every FMU (in the order), except at the last point ``t_n``.

Order of things at t_k
    1. timed events at ``t_k`` (k >= 1; those at ``t_0`` are applied before initialization),
    2. external inputs evaluated at ``t_k`` (k >= 1),
    3. the exchange above,
    4. the row ``t_k`` is recorded: the output values read in this exchange, i.e. exactly the
       values the connections carried (a recorded connected input shows its source's value,
       which is the value it holds when the FMU steps),
    5. threshold events are checked on those values and fire (once) before the step,
    6. ``doStep(t_k, h)`` on every FMU.

Errors
    Every FMI call's status is checked (``warning``: counted, logged, the run goes on;
    ``discard``/``error``/``fatal``: the run stops). The :class:`SimulationError` names the FMU, the
    function and ``t_k`` and quotes the FMU's log; it carries the partial result (rows ``t_0`` up
    to the last recorded point, ``complete=False``). In a ``finally`` block -- also on
    ``KeyboardInterrupt`` -- FMUs are terminated where FMI allows it (not after error/fatal) and
    freed, their libraries unloaded and the extracted files removed. Only after ``fmi2Fatal`` the
    instances of that FMU file are deliberately left allocated, because FMI 2.0 forbids any
    further call to them (and PythonFMU 0.7 would free its Python objects twice). The latest
    result (complete or partial) is also kept in :attr:`Master.last_result`.
"""

from __future__ import annotations

import fnmatch
import math
import numbers
import shutil
import time as _time
from ctypes import POINTER, addressof, c_uint, cast, sizeof
from typing import Any, Callable, Iterable, Mapping, Sequence

import fmpy
import numpy as np

from .. import __version__ as _MASTER_VERSION
from .errors import ConfigurationError, SimulationError
from .events import OPERATORS, ThresholdEvent, TimedEvent, as_event
from .inputs import ExternalInput, as_external_input
from .loading import CTYPES, FmuInstance, extract_fmus
from .recording import Recorder, Result, ResultMetadata
from .system import Connection, System, parse_reference
from .variables import (
    BOOLEAN,
    INTEGER,
    REAL,
    STRING,
    can_set_before_initialization,
    can_set_during_run,
    coerce_value,
    kind_of,
    suggest,
)

__all__ = ["Master", "simulate", "ALGORITHMS", "GAUSS_SEIDEL", "JACOBI"]

GAUSS_SEIDEL = "gauss-seidel"
JACOBI = "jacobi"
ALGORITHMS = (GAUSS_SEIDEL, JACOBI)
_ALIASES = {"gauss-seidel": GAUSS_SEIDEL, "gaussseidel": GAUSS_SEIDEL, "gs": GAUSS_SEIDEL, "jacobi": JACOBI}

_GRID_TOLERANCE = 1e-9
_PROGRESS_INTERVAL = 0.05  # seconds of wall time between progress calls (at most ~20 per second)
_EXCHANGED_KINDS = (REAL, INTEGER, BOOLEAN)


def _finite_number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ConfigurationError(f"{what} must be a finite number of seconds, got {value!r}")
    return float(value)


class Master:
    """Fixed-step co-simulation of a :class:`~antislip_fmu.cosim.system.System`.

    The constructor validates the whole configuration (no FMU binary is loaded); :meth:`run`
    loads, initializes, steps, records and frees the FMUs. A master can run several times; each
    run loads the FMUs afresh. See the module docstring for the exact semantics.
    """

    def __init__(
        self,
        system: System,
        step_size: float,
        stop_time: float,
        start_time: float = 0.0,
        algorithm: str = GAUSS_SEIDEL,
        order: Sequence[str] | None = None,
        events: Iterable[Any] = (),
        external_inputs: Mapping[str, Any] | None = None,
        record: Sequence[str] | None = None,
        progress: Callable[[int, int], None] | None = None,
        fmu_logging: bool = True,
    ) -> None:
        """Configure a run.

        Parameters:
            system: the FMUs, parameters and connections (copied: later changes do not apply).
            step_size: communication step size h in seconds (> 0).
            stop_time: end time in seconds; ``(stop_time - start_time)/h`` must be a whole number.
            start_time: t_0 in seconds.
            algorithm: ``"gauss-seidel"`` (alias ``"gs"``) or ``"jacobi"``.
            order: instance names in Gauss-Seidel (and initialization) order, all of them exactly
                once; default: the order they were added to the system.
            events: :class:`~antislip_fmu.cosim.events.TimedEvent`,
                :class:`~antislip_fmu.cosim.events.ThresholdEvent`, ``(time, "fmu.var", value)`` or
                ``("fmu.x >= 5.0", "fmu.var", value)`` entries.
            external_inputs: ``{"fmu.input": u}`` with ``u`` a callable ``u(t)`` (t in seconds) or a
                table ``(times, values)``, for inputs that are not connected.
            record: variables to record as ``"fmu.var"``; entries may be shell patterns matched
                against the outputs (``"plant.*"``). Default: every non-String output of every FMU.
            progress: ``progress(k, n_steps)``, called at most about 20 times per second of wall
                time and once at the end.
            fmu_logging: instantiate with ``loggingOn`` (FMUs then also send debug messages).

        Raises:
            ConfigurationError: anything invalid, with the FMU and variable names in the message.
        """
        if not isinstance(system, System):
            raise ConfigurationError(f"system must be an antislip_fmu.cosim.System, got {type(system).__name__}")
        if not system.names:
            raise ConfigurationError("the system has no FMU instances; add some with System.add_fmu()")
        self.system = system.copy()
        self.step_size = _finite_number(step_size, "step_size")
        if self.step_size <= 0:
            raise ConfigurationError(f"step_size must be positive, got {step_size!r} s")
        self.start_time = _finite_number(start_time, "start_time")
        self.stop_time = _finite_number(stop_time, "stop_time")
        self.n_steps = self._count_steps()
        self.algorithm = self._check_algorithm(algorithm)
        self.order = self._check_order(order)
        self.external_inputs = self._check_external_inputs(external_inputs or {})
        self.events = tuple(as_event(e) for e in events)
        self._timed_steps = [self._check_event(e) for e in self.events]
        self._check_parameters_not_overridden()
        self.record = self._check_record(record)
        if progress is not None and not callable(progress):
            raise ConfigurationError(f"progress must be a callable progress(k, n_steps), got {progress!r}")
        self.progress = progress
        self.fmu_logging = bool(fmu_logging)
        self.last_result: Result | None = None

    # -- configuration checks -----------------------------------------------------------------

    def _count_steps(self) -> int:
        span = self.stop_time - self.start_time
        if span <= 0:
            raise ConfigurationError(
                f"stop_time ({self.stop_time!r} s) must be after start_time ({self.start_time!r} s)"
            )
        ratio = span / self.step_size
        n = round(ratio)
        if n < 1 or abs(self.start_time + n * self.step_size - self.stop_time) > _GRID_TOLERANCE * span:
            lower = self.start_time + max(math.floor(ratio), 1) * self.step_size
            upper = self.start_time + math.ceil(ratio) * self.step_size
            raise ConfigurationError(
                f"stop_time {self.stop_time!r} s is not a whole number of steps of {self.step_size!r} s "
                f"from start_time {self.start_time!r} s ((stop - start)/h = {ratio!r}); "
                f"use for instance {lower!r} or {upper!r}"
            )
        return n

    @staticmethod
    def _check_algorithm(algorithm: str) -> str:
        key = str(algorithm).strip().lower().replace("_", "-").replace(" ", "-")
        if key not in _ALIASES:
            key = key.replace("-", "")
        if key not in _ALIASES:
            raise ConfigurationError(f"unknown algorithm {algorithm!r}; allowed: {', '.join(ALGORITHMS)}")
        return _ALIASES[key]

    def _check_order(self, order: Sequence[str] | None) -> tuple[str, ...]:
        names = self.system.names
        if order is None:
            return names
        if isinstance(order, str):
            raise ConfigurationError(f"order must be a list of FMU instance names, got the string {order!r}")
        order = tuple(order)
        for name in order:
            if name not in names:
                raise ConfigurationError(
                    f"order names unknown FMU instance {name!r}{suggest(str(name), names)}; instances are: {', '.join(names)}"
                )
        duplicates = sorted({n for n in order if order.count(n) > 1})
        if duplicates:
            raise ConfigurationError(f"order lists {', '.join(duplicates)} more than once")
        missing = [n for n in names if n not in order]
        if missing:
            raise ConfigurationError(
                f"order must list every FMU instance once; missing: {', '.join(missing)}"
            )
        return order

    def _check_external_inputs(self, external_inputs: Mapping[str, Any]) -> dict[str, ExternalInput]:
        if not isinstance(external_inputs, Mapping):
            raise ConfigurationError("external_inputs must be a mapping {'fmu.input': callable or table}")
        checked: dict[str, ExternalInput] = {}
        for target, source in external_inputs.items():
            variable = self.system.variable(target)
            instance, _ = parse_reference(target)
            if variable.causality != "input":
                raise ConfigurationError(
                    f"external input '{target}': its causality is '{variable.causality}', not 'input'; "
                    f"inputs of '{instance}' are: {', '.join(self.system.inputs(instance)) or '(none)'}"
                )
            connection = self.system.connection_to(target)
            if connection is not None:
                raise ConfigurationError(
                    f"external input '{target}' is connected to '{connection.source}'; "
                    "a connected input cannot also be driven externally"
                )
            external = as_external_input(target, source)
            external.check_kind(kind_of(variable))
            checked[target] = external
        return checked

    def _check_event(self, event: TimedEvent | ThresholdEvent) -> int | None:
        """Validate one event; return its step index k for a timed event, None for a threshold."""
        what = event.describe()
        variable = self.system.variable(event.target)
        step: int | None = None
        if isinstance(event, TimedEvent):
            t0, h, n = self.start_time, self.step_size, self.n_steps
            event_time = _finite_number(event.time, f"time of event '{what}'")
            step = round((event_time - t0) / h)
            if not 0 <= step <= n or abs(t0 + step * h - event_time) > _GRID_TOLERANCE * h:
                k_low = math.floor((event_time - t0) / h)
                near = [repr(t0 + k * h) for k in (k_low, k_low + 1) if 0 <= k <= n]
                raise ConfigurationError(
                    f"event '{what}': t={event_time!r} s is not a communication point t0 + k*h of this run "
                    f"(t0={t0!r} s, h={h!r} s, k=0..{n})" + (f"; nearest points: {', '.join(near)}" if near else "")
                )
        else:
            observed = self.system.variable(event.variable)
            if kind_of(observed) == STRING:
                raise ConfigurationError(f"event '{what}': '{event.variable}' is a String and cannot be compared")
        at_start = step == 0
        allowed = can_set_before_initialization(variable) if at_start else can_set_during_run(variable)
        if not allowed or variable.causality not in ("input", "parameter"):
            raise ConfigurationError(
                f"event '{what}': '{event.target}' cannot be changed "
                f"{'at the start time' if at_start else 'during the run'} (causality '{variable.causality}', "
                f"variability '{variable.variability}'); events may set inputs and tunable parameters"
                + (" (fixed parameters only at the start time)" if variable.variability == "fixed" else "")
            )
        connection = self.system.connection_to(event.target)
        if connection is not None:
            raise ConfigurationError(
                f"event '{what}': '{event.target}' is connected to '{connection.source}', which would "
                "overwrite the value at the next exchange; target an unconnected input or a parameter"
            )
        if event.target in self.external_inputs:
            raise ConfigurationError(
                f"event '{what}': '{event.target}' is driven by an external input, which would overwrite the value"
            )
        coerce_value(variable, event.value, f"event '{what}': value for '{event.target}'")
        return step

    def _check_parameters_not_overridden(self) -> None:
        for spec in self.system.fmus:
            for var_name in spec.parameters:
                reference = f"{spec.name}.{var_name}"
                connection = self.system.connection_to(reference)
                if connection is not None:
                    raise ConfigurationError(
                        f"parameter '{reference}' sets an input connected to '{connection.source}'; the "
                        "connection overrides it at initialization, so remove the value"
                    )
                if reference in self.external_inputs:
                    raise ConfigurationError(
                        f"parameter '{reference}' sets an input driven by an external input, which overrides it"
                    )

    def _check_record(self, record: Sequence[str] | None) -> tuple[str, ...]:
        system = self.system
        if record is None:
            return tuple(
                f"{name}.{v.name}"
                for name in system.names
                for v in system.model_description(name).modelVariables
                if v.causality == "output" and kind_of(v) != STRING
            )
        if isinstance(record, str):
            raise ConfigurationError(f"record must be a list of 'fmu.var' names, got the string {record!r}")
        columns: list[str] = []
        for entry in record:
            instance, var_name = parse_reference(entry)
            if any(ch in var_name for ch in "*?["):
                system.fmu(instance)
                matches = [f"{instance}.{o}" for o in system.outputs(instance)
                           if fnmatch.fnmatchcase(o, var_name) and kind_of(system.variable(f"{instance}.{o}")) != STRING]
                if not matches:
                    raise ConfigurationError(
                        f"record pattern '{entry}' matches no output of '{instance}'; outputs are: "
                        f"{', '.join(system.outputs(instance)) or '(none)'}"
                    )
                candidates = matches
            else:
                if kind_of(system.variable(entry)) == STRING:
                    raise ConfigurationError(f"cannot record '{entry}': String variables have no float64 column")
                candidates = [entry]
            columns.extend(c for c in candidates if c not in columns)
        return tuple(columns)

    # -- public helpers -----------------------------------------------------------------------

    def times(self) -> np.ndarray:
        """The communication points ``t_0 + k*h`` for ``k = 0..n_steps``, in seconds."""
        return self.start_time + np.arange(self.n_steps + 1, dtype=np.float64) * self.step_size

    def _metadata(self) -> ResultMetadata:
        units: dict[str, str] = {}
        for column in self.record:
            unit = getattr(self.system.variable(column), "unit", None)
            if unit is None:
                declared = getattr(self.system.variable(column), "declaredType", None)
                unit = getattr(declared, "unit", None)
            if unit:
                units[column] = unit
        return ResultMetadata(
            algorithm=self.algorithm,
            order=self.order,
            step_size=self.step_size,
            start_time=self.start_time,
            stop_time=self.stop_time,
            n_steps=self.n_steps,
            fmpy_version=fmpy.__version__,
            master_version=_MASTER_VERSION,
            units=units,
            connections=tuple(str(c) for c in self.system.connections),
        )

    # -- running ------------------------------------------------------------------------------

    def run(self) -> Result:
        """Load, initialize, step and record the system; free everything afterwards.

        Returns:
            the complete :class:`~antislip_fmu.cosim.recording.Result`.

        Raises:
            SimulationError: an FMU failed or a callback raised; ``error.result`` is the partial
                result (also in :attr:`last_result`).
            ConfigurationError: an FMU has no binary for this platform.
        """
        started = _time.perf_counter()
        metadata = self._metadata()
        times = self.times()
        recorder = Recorder(self.record, times)
        instances: dict[str, FmuInstance] = {}
        root: str | None = None
        failure: BaseException | None = None
        cleanup_problems: list[str] = []
        try:
            root, unzipdirs = extract_fmus(spec.path for spec in self.system.fmus)
            for spec in self.system.fmus:
                instances[spec.name] = FmuInstance(spec.name, unzipdirs[spec.path], self.system.model_description(spec.name))
            plan = _Plan(self, instances, recorder, metadata)
            plan.initialize()
            plan.step_all()
        except BaseException as exc:  # noqa: BLE001 - cleanup and partial result on every path
            failure = exc
        finally:
            cleanup_problems = self._cleanup(instances, root)
        metadata.wall_time = _time.perf_counter() - started
        metadata.warnings = sum(inst.warnings for inst in instances.values())
        if failure is None and cleanup_problems:
            metadata.error = "; ".join(cleanup_problems)
            result = recorder.result(metadata)
            self.last_result = result
            raise SimulationError(f"the run completed but cleanup failed: {metadata.error}", result=result)
        if failure is None:
            metadata.complete = recorder.rows == self.n_steps + 1
            result = recorder.result(metadata)
            self.last_result = result
            return result
        metadata.error = str(failure) or type(failure).__name__
        result = recorder.result(metadata)
        self.last_result = result
        if isinstance(failure, SimulationError):
            failure.result = result
        raise failure

    def _cleanup(self, instances: Mapping[str, FmuInstance], root: str | None) -> list[str]:
        """Terminate (where allowed) and free every instance, then remove the extracted files.

        Instances of an FMU file of which an instance returned fmi2Fatal get no further FMI call
        (FMI 2.0: "it is not possible to call any other function for any of the FMU instances").
        """
        problems: list[str] = []
        fatal_paths = {self.system.fmu(name).path for name, inst in instances.items() if inst.state == "fatal"}
        for name in reversed(list(instances)):
            untouchable = self.system.fmu(name).path in fatal_paths
            problems.extend(instances[name].close(free=not untouchable))
        if root is not None:
            shutil.rmtree(root, ignore_errors=True)
        return problems


def simulate(system: System, step_size: float, stop_time: float, **options: Any) -> Result:
    """Run ``system`` once: ``Master(system, step_size, stop_time, **options).run()``.

    ``step_size`` and ``stop_time`` are in seconds; see :class:`Master` for the options.
    """
    return Master(system, step_size, stop_time, **options).run()


# -- the compiled exchange plan ---------------------------------------------------------------

# An exchange is a list of stages; a stage is (gathers, sets, gets), executed in that order:
#   gathers: (dst_values, dst_index, src_buffer, src_index) -- copy a read output to an input array
#   sets:    (fmi2SetXxx, component, vr_array, n, values, instance, name)
#   gets:    (fmi2GetXxx, component, vr_array, n, buffer_pointer, instance, name)
_Stage = tuple[list[tuple], list[tuple], list[tuple]]


def _exchange(stages: Sequence[_Stage], t: float) -> None:
    """Run one exchange (see the comment above) at simulation time ``t`` (seconds)."""
    for gathers, sets, gets in stages:
        for dst, j, src, i in gathers:
            dst[j] = src[i]
        for function, component, vr, n, values, instance, name in sets:
            status = function(component, vr, n, values)
            if status:
                instance.check(status, name, t)
        for function, component, vr, n, pointer, instance, name in gets:
            status = function(component, vr, n, pointer)
            if status:
                instance.check(status, name, t)


class _Plan:
    """Everything precomputed for one run: buffers, value-reference arrays, exchange stages."""

    def __init__(self, master: Master, instances: Mapping[str, FmuInstance], recorder: Recorder,
                 metadata: ResultMetadata) -> None:
        self.master = master
        self.system = master.system
        self.instances = instances
        self.recorder = recorder
        self.metadata = metadata
        self.times = master.times().tolist()
        self.position = {name: i for i, name in enumerate(master.order)}
        self._build_read_buffers()
        self._build_exchanges()
        self._build_recording()
        self._build_external_inputs()
        self._build_events()
        self.steppers = [(instances[n].do_step_function, None, instances[n]) for n in master.order]

    # read buffers: one ctypes array per kind; each FMU's outputs to read are one contiguous block
    def _build_read_buffers(self) -> None:
        master, system = self.master, self.system
        needed: dict[str, list[str]] = {name: [] for name in system.names}
        # a recorded connected input is recorded from its source: after the exchange it holds
        # exactly the source value read in this exchange, while reading the FMU in its stage could
        # precede the Gauss-Seidel re-set
        self.record_sources = []
        for reference in master.record:
            connection = system.connection_to(reference)
            self.record_sources.append(reference if connection is None else connection.source)
        extra = [c.source for c in system.connections]
        extra += [e.variable for e in master.events if isinstance(e, ThresholdEvent)]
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
        self.gets: dict[str, list[tuple]] = {name: [] for name in system.names}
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
                function = instance.get_functions[kind]
                label = f"fmi2Get{kind}"
                self.gets[name].append((function, None, vrs, stop - start, pointer, instance, label))
                start = stop

    def _set_ops(self, connections: Sequence[Connection]) -> tuple[list[tuple], list[tuple]]:
        """Gathers and set calls for ``connections``, grouped per target FMU and kind."""
        groups: dict[tuple[str, str], list[Connection]] = {}
        for connection in connections:
            kind = kind_of(self.system.variable(connection.target))
            groups.setdefault((connection.target_fmu, kind), []).append(connection)
        gathers: list[tuple] = []
        sets: list[tuple] = []
        for (name, kind), members in groups.items():
            instance = self.instances[name]
            values = (CTYPES[kind] * len(members))()
            vrs = (c_uint * len(members))(*[self.system.variable(c.target).valueReference for c in members])
            for j, connection in enumerate(members):
                src_kind, i = self.read_index[connection.source]
                gathers.append((values, j, self.buffers[src_kind], i))
            label = f"fmi2Set{kind}({', '.join(c.target_variable for c in members)})"
            sets.append((instance.set_functions[kind], None, vrs, len(members), values, instance, label))
        return gathers, sets

    def _build_exchanges(self) -> None:
        order, position = self.master.order, self.position
        connections = self.system.connections
        back = [c for c in connections if position[c.source_fmu] >= position[c.target_fmu]]
        back_stage = self._set_ops(back) + ([],)
        all_gets = [g for name in order for g in self.gets[name]]
        # initialization: read everything, then an ordered pass setting all inputs, then back edges
        self.init_stages: list[_Stage] = [([], [], all_gets)]
        for name in order:
            into = [c for c in connections if c.target_fmu == name]
            self.init_stages.append(self._set_ops(into) + (self.gets[name],))
        self.init_stages.append(back_stage)
        if self.master.algorithm == GAUSS_SEIDEL:
            stages: list[_Stage] = []
            for name in order:
                forward = [c for c in connections if c.target_fmu == name and position[c.source_fmu] < position[name]]
                stages.append(self._set_ops(forward) + (self.gets[name],))
            stages.append(back_stage)
        else:
            stages = [([], [], all_gets), self._set_ops(connections) + ([],)]
        self.stages = [s for s in stages if any(s)]
        self.init_stages = [s for s in self.init_stages if any(s)]

    def _build_recording(self) -> None:
        """Copy operations from the read buffers to a record row: (columns, source, selection)."""
        self.record_ops: list[tuple[Any, np.ndarray, Any]] = []
        for kind in _EXCHANGED_KINDS:
            pairs = [(c + 1, self.read_index[ref][1]) for c, ref in enumerate(self.record_sources)
                     if self.read_index[ref][0] == kind]
            if not pairs:
                continue
            source = np.ctypeslib.as_array(self.buffers[kind])
            cols = [c for c, _ in pairs]
            idx = [i for _, i in pairs]
            contiguous_cols = cols == list(range(cols[0], cols[0] + len(cols)))
            columns: Any = slice(cols[0], cols[0] + len(cols)) if contiguous_cols else np.array(cols)
            if idx == list(range(len(idx))) and len(idx) == len(source):
                selection = None
            else:
                selection = np.array(idx)
            self.record_ops.append((columns, source, selection))

    def _build_external_inputs(self) -> None:
        self.external_tables: list[tuple[Any, int, list[Any]]] = []
        self.external_functions: list[tuple[Any, int, Callable[[float], Any], str, str]] = []
        self.external_sets: list[tuple] = []
        groups: dict[tuple[str, str], list[tuple[str, ExternalInput]]] = {}
        for target, external in self.master.external_inputs.items():
            kind = kind_of(self.system.variable(target))
            groups.setdefault((parse_reference(target)[0], kind), []).append((target, external))
        times = self.master.times()
        for (name, kind), members in groups.items():
            instance = self.instances[name]
            values = (CTYPES[kind] * len(members))()
            vrs = (c_uint * len(members))(*[self.system.variable(t).valueReference for t, _ in members])
            for j, (target, external) in enumerate(members):
                if external.function is None:
                    self.external_tables.append((values, j, external.sample(times, kind)))
                else:
                    self.external_functions.append((values, j, external.function, target, kind))
            label = f"fmi2Set{kind}({', '.join(parse_reference(t)[1] for t, _ in members)})"
            self.external_sets.append((instance.set_functions[kind], None, vrs, len(members), values, instance, label))

    def _build_events(self) -> None:
        self.timed: dict[int, list[TimedEvent]] = {}
        self.thresholds: list[tuple[Any, int, Callable[[Any, Any], bool], float, ThresholdEvent]] = []
        for event, step in zip(self.master.events, self.master._timed_steps):
            if isinstance(event, TimedEvent):
                self.timed.setdefault(step, []).append(event)
            else:
                kind, i = self.read_index[event.variable]
                self.thresholds.append((self.buffers[kind], i, OPERATORS[event.operator], event.threshold, event))

    # -- phases -------------------------------------------------------------------------------

    def _bind_components(self) -> None:
        """Put the component pointers (known after instantiation) into the call tuples."""

        def bind(ops: list[tuple]) -> list[tuple]:
            return [(op[0], op[5].component) + op[2:] for op in ops]

        def bind_stages(stages: list[_Stage]) -> list[_Stage]:
            return [(gathers, bind(sets), bind(gets)) for gathers, sets, gets in stages]

        self.stages = bind_stages(self.stages)
        self.init_stages = bind_stages(self.init_stages)
        self.external_sets = bind(self.external_sets)
        self.steppers = [(f, inst.component, inst) for f, _, inst in self.steppers]

    def _apply_event(self, event: TimedEvent | ThresholdEvent, t: float, kind: str) -> None:
        instance_name, _ = parse_reference(event.target)
        variable = self.system.variable(event.target)
        value = coerce_value(variable, event.value, f"value for '{event.target}'")
        self.instances[instance_name].set_values([(variable, value)], t)
        self.metadata.events.append({"time": t, "kind": kind, "event": event.describe()})

    def _apply_external_inputs(self, k: int, t: float) -> None:
        for values, j, table in self.external_tables:
            values[j] = table[k]
        for values, j, function, target, kind in self.external_functions:
            try:
                value = function(t)
                values[j] = float(value) if kind == REAL else (1 if value else 0) if kind == BOOLEAN else int(value)
            except Exception as exc:
                raise SimulationError(
                    f"external input '{target}' failed at t = {t!r} s: {type(exc).__name__}: {exc}", time=t
                ) from exc
        for function, component, vr, n, values, instance, name in self.external_sets:
            status = function(component, vr, n, values)
            if status:
                instance.check(status, name, t)

    def initialize(self) -> None:
        """Instantiate, set up, set parameters, and exchange initial values in initialization mode."""
        master = self.master
        t0 = self.times[0]
        stop = max(master.stop_time, self.times[-2] + master.step_size)
        for name in self.system.names:
            self.instances[name].instantiate(logging_on=master.fmu_logging)
        self._bind_components()
        for spec in self.system.fmus:
            instance = self.instances[spec.name]
            instance.setup_experiment(t0, stop)
            items = [(self.system.variable(f"{spec.name}.{var}"), value) for var, value in spec.parameters.items()]
            instance.set_values(items, t0)
        for event in self.timed.pop(0, []):
            self._apply_event(event, t0, "timed")
        for name in master.order:
            self.instances[name].enter_initialization_mode(t0)
        self._apply_external_inputs(0, t0)
        _exchange(self.init_stages, t0)
        for name in master.order:
            self.instances[name].exit_initialization_mode(t0)

    def step_all(self) -> None:
        """The stepping loop over all communication points (see the module docstring)."""
        master, recorder = self.master, self.recorder
        times, h, n = self.times, master.step_size, master.n_steps
        stages, steppers = self.stages, self.steppers
        timed, thresholds = self.timed, self.thresholds
        has_external = bool(self.external_tables or self.external_functions)
        record_ops, rows = self.record_ops, recorder.buffer
        progress = master.progress
        next_progress = 0.0
        perf_counter = _time.perf_counter
        for k in range(n + 1):
            t = times[k]
            if k:
                if timed and k in timed:
                    for event in timed[k]:
                        self._apply_event(event, t, "timed")
                if has_external:
                    self._apply_external_inputs(k, t)
            _exchange(stages, t)
            row = rows[k]
            for columns, source, selection in record_ops:
                row[columns] = source if selection is None else source[selection]
            recorder.rows = k + 1
            if thresholds:
                for entry in list(thresholds):
                    buffer, i, compare, threshold, event = entry
                    if compare(buffer[i], threshold):
                        thresholds.remove(entry)
                        self._apply_event(event, t, "threshold")
            if progress is not None:
                now = perf_counter()
                if now >= next_progress or k == n:
                    progress(k, n)
                    next_progress = now + _PROGRESS_INTERVAL
            if k == n:
                break
            for do_step, component, instance in steppers:
                status = do_step(component, t, h, 1)
                if status:
                    instance.check(status, "fmi2DoStep", t)
