"""The co-simulation master: fixed-step Gauss-Seidel or Jacobi stepping of FMI 2.0 CS FMUs.

Time grid
    Communication points are ``t_k = t_0 + k*h`` for integer ``k = 0 .. n`` (computed from ``k``,
    never accumulated); a stop time that is not a whole number of steps is rejected
    (:class:`~antislip_fmu.timegrid.TimeGrid`). ``doStep(t_k, h)`` advances every FMU from ``t_k``
    to ``t_{k+1}``.

Initialization (both algorithms)
    instantiate (with a capturing logger) -> ``setupExperiment(t_0, t_stop)`` -> parameter/start
    values, then timed events at ``t_0`` (which act as start values) -> ``enterInitializationMode``
    -> external inputs at ``t_0`` -> initial exchange -> ``exitInitializationMode``. The initial
    exchange reads every output once, then visits the FMUs in the given order, setting all of an
    FMU's connected inputs from the latest known source values and then reading its outputs, and
    finally re-sets the inputs whose source comes later in the order. Direct-feedthrough chains in
    the order thus see fresh values.

Exchange at every communication point t_k
    Gauss-Seidel (explicit order, default: FMUs in the order they were added): for each FMU in
    the order, set its connected inputs from the latest known values of their source outputs,
    then read its outputs -- so a direct-feedthrough FMU's outputs reflect inputs set at ``t_k``.
    After the pass, every input whose source was read after it was set (source later in the
    order, or the FMU itself) is set again with the value read in the pass, so every FMU steps
    with the freshest values. With a plant without feedthrough first and a controller
    ``u = f(state, w)`` second, this is a sampled controller without computation delay.

    Jacobi: read all outputs of all FMUs first, then set all connected inputs from those values.
    Every direct-feedthrough path through a connection is therefore delayed by exactly one
    communication step; paths through states are unchanged. External inputs and timed events are
    applied before the exchange under both algorithms, so they are not delayed.

Order of things at t_k
    1. timed events at ``t_k`` (k >= 1; those at ``t_0`` are applied before initialization),
    2. external inputs evaluated at ``t_k`` (k >= 1),
    3. the exchange above (:mod:`antislip_fmu.cosim.plan`),
    4. the row ``t_k`` is recorded: the output values read in this exchange, i.e. exactly the
       values the connections carried,
    5. threshold events are checked on those values and fire (once) before the step,
    6. ``doStep(t_k, h)`` on every FMU (in the order), except at the last point ``t_n``.
    Steps 2 (tables and signals) to 6 run in C (:mod:`antislip_fmu.cosim.kernel`) for a chunk of
    points at a time; Python applies timed events, evaluates callable inputs and applies fired
    threshold events between chunks. A pending Ctrl-C ends the run after the chunk it arrives in
    (about 20 ms of wall time at most): ``RunInterrupted``, the partial result ends at the last
    recorded point.

How a run ends
    At the stop time; or cleanly when an FMU asks to end the simulation (``fmi2DoStep`` returns
    ``fmi2Discard`` and ``fmi2GetBooleanStatus(fmi2Terminated)`` is true): the result then ends at the
    last completed communication point and ``metadata.end_reason`` names the FMU. If the FMU
    completed that step (``fmi2LastSuccessfulTime`` is its end ``t_{k+1}``), the FMUs after it in the
    order take the step too and ``t_{k+1}`` is recorded as the last point (its timed events,
    external inputs and exchange, without setting any value on the FMU that ended the simulation, no
    threshold checked); if it stopped inside the step, the last row is ``t_k`` (see
    :meth:`Master._end_step` for the FMI 2.0 sections). Or with an error:
    every FMI call's status is checked (``warning``: counted, logged, the run goes on; other
    ``discard``, ``error``, ``fatal``: the run stops with a
    :class:`~antislip_fmu.errors.SimulationError` naming the FMU, the function and ``t_k``, quoting
    the FMU's log, carrying the partial result). In every case the FMUs are terminated where FMI
    allows it and freed, their libraries unloaded and the extracted files removed (those of a killed
    run by the next run: :mod:`antislip_fmu.files.scratch`) -- unless the run was given an
    :class:`~antislip_fmu.cosim.instances.InstanceStore` that reuses instances: it keeps the
    terminated instances of a clean run for ``fmi2Reset`` by the next run, and frees those of a
    failed or interrupted one. Only after
    ``fmi2Fatal`` the instances of that FMU file are deliberately left allocated, because FMI 2.0
    forbids any further call to them. The latest result is also kept in :attr:`Master.last_result`.
"""

from __future__ import annotations

import os
import time as _time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import fmpy

from .. import __version__ as _MASTER_VERSION
from ..errors import ConfigurationError, RunInterrupted, SimulationError
from .config import ALGORITHMS, GAUSS_SEIDEL, JACOBI, RunConfig, ScheduledEvent
from .interrupts import InterruptFlag, deferred_interrupts
from .kernel import DONE, FAILED, SteppingKernel
from .instances import InstanceStore
from .loading import FMU_LOGGER, FmuInstance
from .plan import ExchangePlan
from .profiling import profile_report
from .recording import Recorder, Result, ResultMetadata
from .references import parse_reference
from .streaming import DEFAULT_CHUNK_ROWS, StreamingRecorder
from .system import System
from ..timegrid import TIME_TOLERANCE

__all__ = ["Master", "ALGORITHMS", "GAUSS_SEIDEL", "JACOBI"]

_PROGRESS_INTERVAL = 0.05  # seconds of wall time between progress calls (at most ~20 per second)
_CHUNK_SECONDS = 0.02  # wall time the C loop runs before Python looks at progress and Ctrl-C
_MAX_CHUNK = 4096  # communication points per call of the C loop, at most


class Master:
    """Fixed-step co-simulation of a :class:`~antislip_fmu.cosim.system.System`.

    The constructor validates the whole configuration (:class:`~antislip_fmu.cosim.config.RunConfig`;
    no FMU binary is loaded); :meth:`run` loads, initializes, steps, records and frees the FMUs. A
    master can run several times; each run loads the FMUs afresh, or takes them from the
    :class:`~antislip_fmu.cosim.instances.InstanceStore` it is given. See the module docstring for
    the exact semantics.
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
        profile: bool = False,
        stream_to: str | os.PathLike | None = None,
        chunk_rows: int = DEFAULT_CHUNK_ROWS,
    ) -> None:
        """Configure a run.

        Parameters:
            system: the FMUs, parameters and connections (copied: later changes do not apply).
            step_size: communication step size h in seconds (> 0).
            stop_time: end time in seconds; ``(stop_time - start_time)/h`` must be a whole number.
            start_time: t_0 in seconds.
            algorithm: ``"gauss-seidel"`` or ``"jacobi"``.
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
            profile: time every FMI call of the stepping loop and report, in ``metadata.profile``,
                per FMU the calls and microseconds in doStep, get and set and the master's own
                time (:mod:`~antislip_fmu.cosim.profiling`); off, nothing is timed.
            stream_to: a CSV file to stream the rows to, ``chunk_rows`` at a time, instead of
                keeping them all in memory (:mod:`~antislip_fmu.cosim.streaming`): memory then does
                not grow with the run's length; the result's ``data`` holds the last chunk and
                ``metadata.result_file`` the file (``<name>.incomplete.csv`` if the run failed).
            chunk_rows: rows per chunk when streaming.

        Raises:
            ConfigurationError: anything invalid, with the FMU and variable names in the message
                and the offending argument in ``error.argument``.
        """
        self.config = RunConfig(system, step_size, stop_time, start_time, algorithm, order, events,
                                external_inputs, record)
        if progress is not None and not callable(progress):
            raise ConfigurationError(f"progress must be a callable progress(k, n_steps), got {progress!r}")
        self.progress = progress
        self.fmu_logging = bool(fmu_logging)
        self.profile = bool(profile)
        if stream_to is not None and not Path(stream_to).parent.is_dir():
            raise ConfigurationError(f"stream_to: the folder of {str(stream_to)!r} does not exist",
                                     argument=("stream_to", None))
        if isinstance(chunk_rows, bool) or not isinstance(chunk_rows, int) or chunk_rows < 1:
            raise ConfigurationError(f"chunk_rows must be a whole number >= 1, got {chunk_rows!r}",
                                     argument=("chunk_rows", None))
        self.stream_to = None if stream_to is None else Path(stream_to)
        self.chunk_rows = chunk_rows
        self.last_result: Result | None = None

    # -- the configuration, read-only ---------------------------------------------------------

    @property
    def system(self) -> System:
        """The master's copy of the system."""
        return self.config.system

    @property
    def step_size(self) -> float:
        """Communication step h [s]."""
        return self.config.grid.step

    @property
    def n_steps(self) -> int:
        """Number of communication steps."""
        return self.config.grid.n_steps

    @property
    def record(self) -> tuple[str, ...]:
        """The recorded columns."""
        return self.config.record

    def _metadata(self) -> ResultMetadata:
        config = self.config
        grid = config.grid
        return ResultMetadata(algorithm=config.algorithm, order=config.order, step_size=grid.step,
                              start_time=grid.start, stop_time=grid.stop, n_steps=grid.n_steps,
                              fmpy_version=fmpy.__version__, master_version=_MASTER_VERSION, units=config.units(),
                              connections=tuple(str(c) for c in config.system.connections))

    # -- running ------------------------------------------------------------------------------

    def run(self, scenario: Any = None, instances: InstanceStore | None = None) -> Result:
        """Load, initialize, step and record the system; free everything afterwards.

        Parameters:
            scenario: what the run is made from, carried by the result (``result.scenario``).
            instances: where the FMU instances come from and go back to
                (:class:`~antislip_fmu.cosim.instances.InstanceStore`): a store that reuses them
                resets an instance of an earlier clean run instead of extracting and loading its
                FMU again, and keeps this run's instances if it ends cleanly. Default: fresh
                instances, freed with their extracted files after the run.

        Returns:
            the :class:`~antislip_fmu.cosim.recording.Result` (``metadata.end_reason`` says whether
            it reached the stop time or an FMU ended it).

        Raises:
            SimulationError: an FMU failed or a callback raised; ``error.result`` is the partial
                result (also in :attr:`last_result`).
            RunInterrupted: Ctrl-C; ``error.result`` is the partial result up to the last point.
            ConfigurationError: an FMU has no binary for this platform.
        """
        started = _time.perf_counter()
        metadata = self._metadata()
        grid = self.config.grid
        recorder = (Recorder(self.config.record, grid.times()) if self.stream_to is None
                    else StreamingRecorder(self.config.record, grid, self.stream_to, self.chunk_rows))
        own_store = instances is None  # a store of this run only: closed (files removed) after it
        store = InstanceStore(reuse=False) if own_store else instances
        instances: dict[str, FmuInstance] = {}
        failure: BaseException | None = None
        plan: ExchangePlan | None = None
        with deferred_interrupts() as interrupt:
            try:
                for spec in self.system.fmus:
                    instances[spec.name] = store.acquire(spec.name, spec.path, self.system.model_description(spec.name),
                                                         self.fmu_logging, spec.parameters)
                plan = ExchangePlan(self.config, instances)
                kernel = plan.kernel(recorder.buffer)
                self._initialize(plan, kernel)
                kernel.profile = self.profile  # the loop is timed, the initialization is not
                loop_started = _time.perf_counter()
                try:
                    metadata.end_reason = self._step_all(plan, kernel, recorder, interrupt)
                finally:
                    metadata.loop_time = _time.perf_counter() - loop_started
                    if self.profile:
                        metadata.profile = profile_report(kernel, self.config.order, metadata.loop_time,
                                                          max(recorder.rows - 1, 0))
            except BaseException as exc:  # noqa: BLE001 - cleanup and partial result on every path
                failure = exc
            finally:
                clean = failure is None and metadata.end_reason != "interrupted"
                cleanup_problems = self._cleanup(instances, store, clean)
                if own_store:
                    cleanup_problems += store.close()
        metadata.wall_time = _time.perf_counter() - started
        metadata.events = plan.fired if plan is not None else []
        metadata.warnings = sum(inst.warnings for inst in instances.values())
        if failure is None and metadata.end_reason == "interrupted":
            metadata.error = "interrupted by the user (Ctrl-C)"
            t_last = grid.start + (recorder.rows - 1) * grid.step
            failure = RunInterrupted(f"interrupted by the user (Ctrl-C) at t = {t_last!r} s, between two steps",
                                     time=t_last)
        elif failure is None and cleanup_problems:
            metadata.end_reason = "error"
            metadata.error = "; ".join(cleanup_problems)
            failure = SimulationError(f"the run completed but cleanup failed: {metadata.error}")
        elif failure is not None:
            metadata.end_reason = "error"
            metadata.error = str(failure) or type(failure).__name__
        metadata.complete = failure is None
        result = self.last_result = recorder.result(metadata, scenario)
        if failure is None:
            return result
        if isinstance(failure, (SimulationError, RunInterrupted)):
            failure.result = result
        raise failure

    def _initialize(self, plan: ExchangePlan, kernel: SteppingKernel) -> None:
        """Set up, set parameters, and exchange initial values in initialization mode."""
        grid, system, instances = self.config.grid, self.system, plan.instances
        t0 = grid.start
        for spec in system.fmus:
            instance = instances[spec.name]
            instance.setup_experiment(t0, grid.stop)
            instance.set_values([(system.variable(f"{spec.name}.{var}"), value)
                                 for var, value in spec.parameters.items()], t0)
        for scheduled in plan.timed.pop(0, []):
            self._apply_event(plan, scheduled, t0, "timed")
        for name in self.config.order:
            instances[name].enter_initialization_mode(t0)
        self._evaluate_external_functions(plan, t0)
        kernel.load_samples(0)
        self._check(kernel, kernel.set_externals(0), t0)
        self._check(kernel, kernel.exchange(plan.init_exchange), t0)
        for name in self.config.order:
            instances[name].exit_initialization_mode(t0)

    def _apply_event(self, plan: ExchangePlan, scheduled: ScheduledEvent, t: float, kind: str) -> None:
        """Set the target of the event ``scheduled`` at ``t`` [s] and list it as fired (``kind``:
        ``"timed"`` or ``"threshold"``)."""
        event, value = scheduled.event, scheduled.value
        instance_name, _ = parse_reference(event.target)
        plan.instances[instance_name].set_values([(self.system.variable(event.target), value)], t)
        plan.fired.append({"time": t, "kind": kind, "event": event.describe(), "target": event.target,
                           "value": value})

    @staticmethod
    def _evaluate_external_functions(plan: ExchangePlan, t: float) -> None:
        """Write the callable external inputs' values at ``t`` [s] into their arrays (the C loop or
        :meth:`SteppingKernel.set_externals` sets them)."""
        for entry in plan.external_functions:
            try:
                value, kind = entry.function(t), entry.kind
                entry.values[entry.index] = (float(value) if kind == "Real" else (1 if value else 0) if kind == "Boolean"
                                             else int(value))
            except Exception as exc:
                raise SimulationError(f"external input '{entry.target}' failed at t = {t!r} s: "
                                      f"{type(exc).__name__}: {exc}", time=t) from exc

    @staticmethod
    def _note_warnings(kernel: SteppingKernel, t: float) -> None:
        """Count and log the fmi2Warning statuses of the last kernel call (which ended at ``t`` [s])."""
        for site, count in kernel.take_warnings():
            site.instance.note_warnings(count, site.label, t)

    @classmethod
    def _check(cls, kernel: SteppingKernel, outcome: Any, t: float) -> None:
        """Count the warnings of the last kernel call; raise for a failed FMI call (at ``t`` [s])."""
        cls._note_warnings(kernel, t)
        if outcome.reason == FAILED:
            site = kernel.sites[outcome.site]
            site.instance.check(outcome.status, site.label, t)

    def _step_all(self, plan: ExchangePlan, kernel: SteppingKernel, recorder: Recorder,
                  interrupt: InterruptFlag) -> str:
        """The stepping loop over all communication points; returns how it ended (``end_reason``).

        The C loop runs the points in chunks; it returns to Python before a point with timed
        events or callable external inputs, when the record buffer is full (streaming) or the
        external inputs' window of samples ends, when a threshold fires, when a call fails, and
        after about ``_CHUNK_SECONDS`` of wall time, so progress and a pending Ctrl-C are looked at
        between chunks. When an FMU ends the simulation with a step it completed (:meth:`_end_step`),
        the next point is the run's last: recorded without setting a value on the FMUs that ended it.
        """
        grid = self.config.grid
        t0, h, n = grid.start, grid.step, grid.n_steps
        timed = plan.timed
        timed_steps = sorted(timed)
        every_step = bool(plan.external_functions)
        capacity = len(recorder.buffer)  # a streaming recorder holds rows base .. base + capacity
        progress = self.progress
        next_progress = 0.0
        perf_counter = _time.perf_counter
        k, from_step, chunk, upcoming = 0, False, 1, 0  # point 0 alone: progress(0, n) comes first
        samples_end = plan.samples.end if plan.external_sets else n + 1  # initialization loaded point 0's window
        ended_by: str | None = None  # the end reason once an FMU ended the simulation: k is the last point
        ended: frozenset[str] = frozenset()  # the instances that ended it (no value is set on them)
        while True:
            t = t0 + k * h  # the grid's t_k exactly (TimeGrid.times computes it the same way)
            if k and not from_step:
                for scheduled in timed.get(k, ()):
                    if parse_reference(scheduled.event.target)[0] not in ended:
                        self._apply_event(plan, scheduled, t, "timed")
                if every_step:
                    self._evaluate_external_functions(plan, t)
            while upcoming < len(timed_steps) and timed_steps[upcoming] <= k:
                upcoming += 1
            if k >= samples_end:
                samples_end = kernel.load_samples(k)
            end = min(n + 1, recorder.base + capacity, samples_end, k + (1 if every_step else chunk))
            if upcoming < len(timed_steps):
                end = min(end, timed_steps[upcoming])
            started = perf_counter()
            if ended_by is None:
                outcome = kernel.run(k, end, recorder.base, from_step)
            else:
                outcome = kernel.run_last_point(k, recorder.base, plan.without_sets_to(plan.exchange, ended),
                                                plan.without_sets_to(plan.external_sets, ended))
            elapsed = perf_counter() - started
            k_stop, reason = outcome.k, outcome.reason
            t_stop = t0 + k_stop * h
            if reason == DONE:
                recorder.rows = k_stop
                done = max(k_stop - k, 1)  # the next chunk takes about _CHUNK_SECONDS of wall time
                chunk = max(1, min(_MAX_CHUNK, int(done * _CHUNK_SECONDS / max(elapsed, 1e-9))))
                k, from_step = k_stop, False
                if k - recorder.base == capacity and k <= n:  # only a streaming recorder fills before the end
                    recorder.flush()
            elif reason == FAILED:
                site = kernel.sites[outcome.site]
                recorder.rows = k_stop + 1 if site.category == "doStep" else k_stop
                if site.category == "doStep" and site.instance.ends_simulation(outcome.status, "fmi2DoStep"):
                    self._note_warnings(kernel, t_stop)  # an FMU ends the run: not a failure
                    ended_by = f"terminated by {site.instance.name}"
                    ended = self._end_step(plan, kernel, outcome.site, k_stop)
                    if not ended:
                        return ended_by
                    k, from_step = k_stop + 1, False  # its point t_{k+1} is the last one
                    if k - recorder.base == capacity:
                        recorder.flush()
                    continue
            else:  # a threshold fired at k_stop (its row is recorded): its events, then its doStep
                recorder.rows = k_stop + 1
                for check, scheduled in zip(kernel.thresholds, plan.thresholds):
                    if check.fired:
                        check.fired = 0
                        self._apply_event(plan, scheduled, t_stop, "threshold")
                k, from_step = k_stop, True
            self._check(kernel, outcome, t_stop)
            last = recorder.rows - 1
            if progress is not None:
                now = perf_counter()
                if now >= next_progress or last == n:
                    progress(last, n)
                    next_progress = now + _PROGRESS_INTERVAL
            if ended_by is not None:
                return ended_by
            if interrupt.requested:
                return "interrupted"
            if k > n:
                return "stop time"

    def _end_step(self, plan: ExchangePlan, kernel: SteppingKernel, site: int, k: int) -> frozenset[str]:
        """After the doStep of call site ``site`` from ``t_k`` returned fmi2Discard with a termination
        request: the instances that ended the simulation if every FMU completed the step to
        ``t_{k+1}`` (those after it in the order are stepped now), else the empty set (the result
        then ends at ``t_k``).

        FMI 2.0 (section 4.2.3, status information from the slave): after a discarded step,
        fmi2Terminated tells that the FMU asks to end the simulation and fmi2LastSuccessfulTime the
        time up to which it computed, where it terminated. The co-simulation state machine
        (section 4.2.4) leaves it in the state stepFailed, in which fmi2GetXxx may still be called,
        the values being valid (not for debugging only) when the FMU terminated, while fmi2SetXxx and
        fmi2DoStep may not. So a step that the FMU completed to its end (fmi2LastSuccessfulTime =
        t_{k+1} within the grid's tolerance, as fmpy and the reference results record for the
        Reference FMU Stair) has valid outputs at t_{k+1}, and that point is recorded once the other
        FMUs have taken the same step, setting no value on an FMU that ended it. A step that ended
        inside (t_k, t_{k+1}) has valid outputs only at that time, which is no communication point
        and at which the other FMUs have no values: no row is recorded for it.
        """
        grid = self.config.grid
        t, t_next = grid.start + k * grid.step, grid.start + (k + 1) * grid.step
        ended: list[str] = []
        while True:
            instance = kernel.sites[site].instance
            reached = instance.last_successful_time()
            if reached is None or abs(reached - t_next) > TIME_TOLERANCE * grid.step:
                FMU_LOGGER.info("%s ended the simulation inside the step from t = %r s to %r s "
                                "(fmi2LastSuccessfulTime: %s): the result ends at t = %r s", instance.name, t, t_next,
                                "not answered" if reached is None else f"{reached!r} s", t)
                return frozenset()
            ended.append(instance.name)
            outcome = kernel.finish_step(k, plan.stepper_after(site))
            if outcome.reason == DONE:
                self._note_warnings(kernel, t)
                return frozenset(ended)
            site = outcome.site
            if not kernel.sites[site].instance.ends_simulation(outcome.status, "fmi2DoStep"):
                self._check(kernel, outcome, t)  # raises: a failed step
            self._note_warnings(kernel, t)

    def _cleanup(self, instances: Mapping[str, FmuInstance], store: InstanceStore, clean: bool) -> list[str]:
        """Give every instance back to ``store``, in reverse order: kept for reuse after a ``clean``
        run (no failure, no interrupt) if the store reuses, else terminated (where allowed) and freed.

        Instances of an FMU file of which an instance returned fmi2Fatal get no further FMI call
        (FMI 2.0: "it is not possible to call any other function for any of the FMU instances").
        """
        problems: list[str] = []
        fatal_paths = {self.system.fmu(name).path for name, inst in instances.items() if inst.state == "fatal"}
        for name in reversed(list(instances)):
            untouchable = self.system.fmu(name).path in fatal_paths
            problems.extend(store.release(instances[name], reusable=clean,
                                          variables_set=self.config.variables_set(name), free=not untouchable))
        return problems
