"""Loading and driving one FMI 2.0 Co-Simulation instance through fmpy, with its log captured.

:class:`FmuInstance` wraps :class:`fmpy.fmi2.FMU2Slave`:

* it instantiates with an FMI logger callback (built like ``fmpy.simulation.instantiate_fmu`` does,
  with fmpy's native proxy that formats the variadic message) that keeps the FMU's messages in a
  bounded buffer and forwards them to the Python logger ``antislip_fmu.cosim.fmu``. fmpy's proxy
  keeps a single, process-wide Python callback, so all instances share one module-level
  dispatcher that lives as long as the process and routes each message by the
  ``componentEnvironment`` pointer, which is a per-instance id;
* it exposes the raw ctypes functions (``fmi2GetReal``, ``fmi2SetReal``, ``fmi2DoStep``, ...), whose
  addresses the master's C stepping loop calls with preallocated arrays, checking the returned
  status itself;
* every other call goes through :meth:`FmuInstance.call`, which checks the status: ``warning``
  is logged and the run continues, ``discard``, ``error``, ``fatal`` (and ``pending``, as
  asynchronous stepping is not used) raise :class:`~antislip_fmu.errors.SimulationError`
  naming the instance, the function, the time and quoting the FMU's log;
* it tracks the FMI state so that :meth:`FmuInstance.close` calls ``fmi2Terminate`` only where FMI
  allows it (after a successful initialization, not after ``error``/``fatal``), then frees the
  instance and unloads the library. The one exception is an instance that returned ``fmi2Fatal``:
  FMI 2.0 (section 2.1.3) allows no further call to it, so the master leaves it (and the other
  instances of the same FMU file) allocated. This also avoids a double free in PythonFMU 0.7,
  whose exception handler already releases the slave's Python objects that ``fmi2FreeInstance``
  would release again (a later segmentation fault in the garbage collector).

:func:`extract_fmus` extracts each distinct ``.fmu`` file once into one private temporary folder
(for :class:`~.instances.InstanceStore`: per run, or once for a store that reuses), through :func:`antislip_fmu.cosim.archives.extract` (member names, links, sizes and
checksums checked).
"""

from __future__ import annotations

import collections
import ctypes
import itertools
import logging
import os
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from typing import Any, Iterable, Sequence

import fmpy
from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from ..errors import ConfigurationError, SimulationError
from ..files.scratch import ScratchFolder
from .archives import extract
from .variables import BOOLEAN, INTEGER, REAL, STRING, kind_of

__all__ = ["FmuInstance", "extract_fmus", "STATUS_NAMES", "CTYPES"]

FMU_LOGGER = logging.getLogger("antislip_fmu.cosim.fmu")

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
"""fmi2Status labels by value."""

_OK, _WARNING, _DISCARD, _ERROR, _FATAL = 0, 1, 2, 3, 4
_FMI2_LAST_SUCCESSFUL_TIME, _FMI2_TERMINATED = 2, 3  # fmi2StatusKind fmi2LastSuccessfulTime, fmi2Terminated

CTYPES = {REAL: c_double, INTEGER: c_int, BOOLEAN: c_int, STRING: c_char_p}
"""ctypes element type of each exchange kind (fmi2Boolean is an int)."""

_GETTERS = {REAL: "fmi2GetReal", INTEGER: "fmi2GetInteger", BOOLEAN: "fmi2GetBoolean", STRING: "fmi2GetString"}
_SETTERS = {REAL: "fmi2SetReal", INTEGER: "fmi2SetInteger", BOOLEAN: "fmi2SetBoolean", STRING: "fmi2SetString"}
_LOG_LEVELS = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL, logging.INFO)

try:  # fmpy's native helper that formats the printf-style message before calling Python
    from fmpy.logging import addLoggerProxy as _add_logger_proxy
except Exception:  # pragma: no cover - the proxy ships with fmpy for all supported platforms
    _add_logger_proxy = None


_INSTANCES: dict[int, "FmuInstance"] = {}
"""Instances that may send log messages, by their componentEnvironment id."""
_IDS = itertools.count(1)


def _dispatch_log(env: int | None, instance_name: bytes | None, status: int, category: bytes | None,
                  message: bytes | None) -> None:
    """The process-wide FMI logger: route a message to its instance (never raises into C)."""
    try:
        instance = _INSTANCES.get(env or 0)
        if instance is None and instance_name:
            name = instance_name.decode("utf-8", "replace")
            instance = next((i for i in list(_INSTANCES.values()) if i.name == name), None)
        if instance is not None:
            instance.record_log(status, category, message)
        else:
            FMU_LOGGER.info("unrouted FMU log message: %r", message)
    except Exception:  # pragma: no cover - a logger must not raise through ctypes
        pass


_DISPATCHER = fmi2CallbackLoggerTYPE(_dispatch_log)
"""The ctypes thunk of :func:`_dispatch_log`; module-level so it is never freed."""


def extract_fmus(paths: Iterable[str]) -> tuple[ScratchFolder, dict[str, str]]:
    """Extract each distinct ``.fmu`` file once into a new private temporary folder
    (:class:`~antislip_fmu.files.scratch.ScratchFolder`: removed by the next run if this process is killed).

    Returns:
        ``(folder, unzipdirs)``: the folder (call its ``remove()`` when done) and the extraction
        folder of each path.

    Raises:
        ConfigurationError: an archive that is not allowed or has a corrupt member (nothing is
            left behind).
        TemporaryFolderError: the private temporary folder cannot be used.
    """
    folder = ScratchFolder("fmus")
    unzipdirs: dict[str, str] = {}
    try:
        for path in paths:
            if path in unzipdirs:
                continue
            target = folder.path / f"{len(unzipdirs)}_{os.path.splitext(os.path.basename(path))[0]}"
            unzipdirs[path] = str(extract(path, target))
    except BaseException:
        folder.remove()
        raise
    return folder, unzipdirs


class FmuInstance:
    """One instantiated FMI 2.0 Co-Simulation FMU with a captured log.

    Attributes:
        name: the instance name (also passed to ``fmi2Instantiate``).
        model_description: the fmpy ``ModelDescription``.
        fmu: the underlying :class:`fmpy.fmi2.FMU2Slave`.
        component: the ``fmi2Component`` pointer (valid after :meth:`instantiate`).
        state: one of ``"loaded"`` (library loaded), ``"instantiated"``, ``"initialization"``,
            ``"stepping"``, ``"step failed"`` (doStep returned discard), ``"error"``, ``"fatal"``,
            ``"terminated"``, ``"freed"``, ``"abandoned"`` (left allocated after fmi2Fatal).
        log: the last ``log_limit`` messages the FMU sent through the logger callback, formatted
            as ``"[Status] category: message"``.
        warnings: number of fmi2Warning statuses returned so far.
    """

    def __init__(self, name: str, unzipdir: str, model_description: Any, log_limit: int = 200) -> None:
        """Load the FMU's shared library from ``unzipdir`` (no instance is created yet).

        Raises:
            ConfigurationError: the FMU has no binary for this platform, or the loader refuses it.
        """
        self.name = name
        self.model_description = model_description
        self.log: collections.deque[str] = collections.deque(maxlen=log_limit)
        self.warnings = 0
        self.component: c_void_p | None = None
        self._callbacks: fmi2CallbackFunctions | None = None
        self._env_id = 0
        library = os.path.join(
            unzipdir, "binaries", fmpy.platform, model_description.coSimulation.modelIdentifier + fmpy.sharedLibraryExtension
        )
        if not os.path.isfile(library):
            available = sorted(os.listdir(os.path.join(unzipdir, "binaries"))) if os.path.isdir(
                os.path.join(unzipdir, "binaries")) else []
            raise ConfigurationError(
                f"FMU instance '{name}': no binary for platform '{fmpy.platform}' "
                f"(the FMU has: {', '.join(available) or 'no binaries'})"
            )
        try:
            self.fmu = FMU2Slave(
                guid=model_description.guid,
                unzipDirectory=unzipdir,
                modelIdentifier=model_description.coSimulation.modelIdentifier,
                instanceName=name,
            )
        except Exception as exc:  # fmpy raises a plain Exception when the loader refuses the library
            raise ConfigurationError(f"FMU instance '{name}': its binary cannot be loaded: {exc}") from None
        self.state = "loaded"
        dll = self.fmu.dll
        self.get_functions = {kind: self._raw(dll, fname, kind) for kind, fname in _GETTERS.items()}
        self.set_functions = {kind: self._raw(dll, fname, kind) for kind, fname in _SETTERS.items()}
        do_step = dll.fmi2DoStep
        do_step.argtypes = [c_void_p, c_double, c_double, c_int]
        do_step.restype = c_int
        self.do_step_function = do_step

    @staticmethod
    def _raw(dll: ctypes.CDLL, fname: str, kind: str) -> Any:
        function = getattr(dll, fname)
        function.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(CTYPES[kind])]
        function.restype = c_int
        return function

    # -- logging ------------------------------------------------------------------------------

    def record_log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        """Store one message from the FMI logger and forward it to the Python logger."""
        try:
            label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
            text = message.decode("utf-8", "replace") if message else ""
            cat = category.decode("utf-8", "replace") if category else ""
            entry = f"[{label}] {cat}: {text}" if cat else f"[{label}] {text}"
            self.log.append(entry)
            level = _LOG_LEVELS[status] if 0 <= status < len(_LOG_LEVELS) else logging.INFO
            if FMU_LOGGER.isEnabledFor(level):
                FMU_LOGGER.log(level, "%s: %s", self.name, entry)
        except Exception:  # pragma: no cover - a logger must not raise through ctypes
            pass

    def log_text(self, last: int = 20) -> str:
        """The last ``last`` captured log messages, one per line (``"(no log messages)"`` if none)."""
        entries = list(self.log)[-last:]
        return "\n".join(f"    {e}" for e in entries) if entries else "    (no log messages)"

    # -- status checking ----------------------------------------------------------------------

    def check(self, status: int, function: str, time: float | None) -> None:
        """Check the status returned by a raw FMI call made at simulation ``time`` (seconds).

        ``OK`` passes, ``Warning`` is counted and logged, anything else marks the instance failed
        and raises :class:`SimulationError` naming the instance, function and time with the log.
        """
        if status == _OK:
            return
        if status == _WARNING:
            self.warnings += 1
            FMU_LOGGER.warning("%s: %s returned fmi2Warning at t=%r s", self.name, function, time)
            return
        if status == _FATAL:
            self.state = "fatal"
        elif status == _DISCARD and function == "fmi2DoStep":
            self.state = "step failed"
        else:
            self.state = "error"
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else f"illegal status {status}"
        when = f" at t = {time!r} s" if time is not None else ""
        raise SimulationError(
            f"FMU instance '{self.name}' ({self.model_description.modelName}): {function} returned "
            f"fmi2{label}{when}. FMU log:\n{self.log_text()}",
            fmu=self.name,
            time=time,
            log=tuple(self.log),
        )

    def note_warnings(self, count: int, function: str, time: float) -> None:
        """Count and log ``count`` fmi2Warning statuses of ``function``, returned by ``time`` [s]
        (the C stepping loop counts them and goes on, as :meth:`check` does for one)."""
        self.warnings += count
        FMU_LOGGER.warning("%s: %s returned fmi2Warning %d time(s) up to t=%r s", self.name, function, count, time)

    def ends_simulation(self, status: int, function: str) -> bool:
        """True when ``function`` returned ``status`` because the FMU ends the simulation: fmi2Discard
        from ``fmi2DoStep`` with a termination request (:meth:`termination_requested`). The instance is
        then in the state :meth:`check` gives a discarded step (``"step failed"``), and the run ends
        without a failure."""
        if status == _DISCARD and function == "fmi2DoStep" and self.termination_requested():
            self.state = "step failed"
            return True
        return False

    def termination_requested(self) -> bool:
        """True if the FMU asks to end the simulation: ``fmi2GetBooleanStatus(fmi2Terminated)``.

        Meant after ``fmi2DoStep`` returned ``fmi2Discard``; an FMU that does not answer the
        inquiry (any status but OK) does not request termination.
        """
        value = c_int(0)
        try:
            status = self.fmu.dll.fmi2GetBooleanStatus(self.component, _FMI2_TERMINATED, byref(value))
        except Exception:  # pragma: no cover - a missing entry point: no request
            return False
        return status == _OK and bool(value.value)

    def last_successful_time(self) -> float | None:
        """``fmi2GetRealStatus(fmi2LastSuccessfulTime)`` [s]: up to where the FMU computed the last
        step, meant after ``fmi2DoStep`` returned ``fmi2Discard``; ``None`` if it does not answer (any
        status but OK)."""
        value = c_double(0.0)
        try:
            status = self.fmu.dll.fmi2GetRealStatus(self.component, _FMI2_LAST_SUCCESSFUL_TIME, byref(value))
        except Exception:  # pragma: no cover - a missing entry point: no answer
            return None
        return value.value if status == _OK else None

    def call(self, function: str, *args: Any, time: float | None = None) -> None:
        """Call the FMI function ``function`` on this instance (component prepended) and check it."""
        status = getattr(self.fmu.dll, function)(self.component, *args)
        self.check(status, function, time)

    # -- life cycle ---------------------------------------------------------------------------

    def instantiate(self, logging_on: bool = True) -> None:
        """``fmi2Instantiate`` as Co-Simulation slave with the capturing logger callback.

        Raises:
            SimulationError: the FMU returned no instance.
        """
        self._env_id = next(_IDS)
        _INSTANCES[self._env_id] = self
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _DISPATCHER
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        callbacks.componentEnvironment = self._env_id
        if _add_logger_proxy is not None:
            _add_logger_proxy(byref(callbacks))  # (re-)installs the dispatcher as fmpy's proxy target
        self._callbacks = callbacks  # keep the callback struct alive as long as the instance
        try:
            self.fmu.instantiate(callbacks=callbacks, loggingOn=logging_on)
        except Exception as exc:
            raise SimulationError(
                f"FMU instance '{self.name}' ({self.model_description.modelName}): fmi2Instantiate failed "
                f"({exc}). FMU log:\n{self.log_text()}",
                fmu=self.name,
                log=tuple(self.log),
            ) from exc
        self.component = self.fmu.component
        self.state = "instantiated"

    def reset(self) -> None:
        """``fmi2Reset``: the instance as after ``fmi2Instantiate`` (FMI 2.0, section 2.1.6), for its
        next run; its log and warning count start empty again, as a fresh instance's do.

        Raises:
            SimulationError: the FMU did not reset (the instance is then in the state ``"error"``
                or ``"fatal"`` and must not be reused).
        """
        self.log.clear()
        self.warnings = 0
        self.call("fmi2Reset")
        self.state = "instantiated"

    def setup_experiment(self, start_time: float, stop_time: float | None) -> None:
        """``fmi2SetupExperiment`` without tolerance, with start and stop time in seconds."""
        defined = 0 if stop_time is None else 1
        self.call("fmi2SetupExperiment", 0, c_double(0.0), c_double(start_time), defined,
                  c_double(stop_time or 0.0), time=start_time)

    def enter_initialization_mode(self, time: float) -> None:
        """``fmi2EnterInitializationMode`` (``time`` in seconds is only used in error messages)."""
        self.call("fmi2EnterInitializationMode", time=time)
        self.state = "initialization"

    def exit_initialization_mode(self, time: float) -> None:
        """``fmi2ExitInitializationMode`` (``time`` in seconds is only used in error messages)."""
        self.call("fmi2ExitInitializationMode", time=time)
        self.state = "stepping"

    def set_values(self, items: Sequence[tuple[Any, Any]], time: float | None) -> None:
        """Set variables one by one with the setter of their type.

        Parameters:
            items: ``(ModelVariable, value)`` pairs; the values must already have the variable's
                Python type (see :func:`~antislip_fmu.cosim.variables.coerce_value`).
            time: simulation time in seconds, for error messages.
        """
        for variable, value in items:
            kind = kind_of(variable)
            vr = (c_uint * 1)(variable.valueReference)
            if kind == STRING:
                array = (c_char_p * 1)(value.encode("utf-8"))
            elif kind == BOOLEAN:
                array = (c_int * 1)(1 if value else 0)
            else:
                array = (CTYPES[kind] * 1)(value)
            status = self.set_functions[kind](self.component, vr, 1, array)
            if status != _OK:
                self.check(status, f"{_SETTERS[kind]}({variable.name})", time)

    def end_run(self) -> list[str]:
        """``fmi2Terminate`` where FMI allows it (after a successful initialization), keeping the
        instance allocated for :meth:`reset`. Never raises: problems are returned as messages (and
        logged); an instance with a problem must not be reused."""
        problems = self._terminate()
        for problem in problems:
            FMU_LOGGER.warning("%s", problem)
        return problems

    def _terminate(self) -> list[str]:
        """``fmi2Terminate`` in the states that allow it; the problems as messages."""
        if self.state not in ("stepping", "step failed"):
            return []
        try:
            status = self.fmu.dll.fmi2Terminate(self.component)
        except Exception as exc:  # pragma: no cover - defensive
            return [f"FMU instance '{self.name}': fmi2Terminate raised {exc!r}"]
        if status > _WARNING:
            label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
            return [f"FMU instance '{self.name}': fmi2Terminate returned fmi2{label}"]
        self.state = "terminated"
        return []

    def close(self, terminate: bool = True, free: bool = True) -> list[str]:
        """Terminate (where FMI allows it and ``terminate`` is true) and free the instance.

        With ``free=False`` (or after this instance returned fmi2Fatal) no FMI function is called
        and the instance and its library stay allocated, as FMI 2.0 requires after fmi2Fatal.
        Never raises: problems are returned as messages (and logged) so that cleanup continues
        with the other instances.
        """
        problems: list[str] = []
        if self.state == "fatal" or not free:
            if self.state not in ("freed", "abandoned"):
                FMU_LOGGER.warning("%s: not freed: no FMI call is allowed after fmi2Fatal", self.name)
                self.state = "abandoned"
            _INSTANCES.pop(self._env_id, None)
            return problems
        if terminate:
            problems.extend(self._terminate())
        if self.state != "freed":
            try:
                if self.component is not None:
                    self.fmu.fmi2FreeInstance(self.component)
                    self.component = None
            except Exception as exc:  # pragma: no cover - defensive
                problems.append(f"FMU instance '{self.name}': fmi2FreeInstance raised {exc!r}")
            try:
                self.fmu.freeLibrary()
            except Exception as exc:  # pragma: no cover - defensive
                problems.append(f"FMU instance '{self.name}': unloading the library raised {exc!r}")
            self.state = "freed"
        _INSTANCES.pop(self._env_id, None)
        for problem in problems:
            FMU_LOGGER.warning("%s", problem)
        return problems
