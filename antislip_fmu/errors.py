"""Every exception of antislip-fmu, one base class per kind of fault.

Four kinds of fault are kept apart, because they call for different answers:

* :class:`InputError` -- something the user gave is wrong (a scenario field, a parameter value, a
  connection, an output folder). It is raised before any FMU is stepped, its message is one line
  naming where the problem is and what is allowed, and the ``antislip`` command exits with 2.
* :class:`RunError` -- a run that had started could not finish (an FMU returned discard, error or
  fatal, a callback raised, the user interrupted it). It carries the partial result; the command
  exits with 1 (130 after an interrupt).
* :class:`BuildError` -- an FMU could not be built (a missing compiler, headers or shared libpython,
  an adapter script that does not declare one model); the command exits with 1.
* :class:`NumericalError` -- a model's step could not give a finite result within its bounded work
  (an output or state that is not finite, an integration that needs more internal steps than a
  communication step allows). Raised by the plain models; in an FMU it is the step's fmi2Error,
  and a run through the master then ends with a :class:`SimulationError`.

The same fault raises the same class everywhere: an unknown parameter is a :class:`ParameterError`
for the plant and for the controller, in-process and in the FMU.
"""

from __future__ import annotations

import difflib
import math
from typing import Any, Iterable, Sequence

__all__ = [
    "AntislipError",
    "InputError",
    "ParameterError",
    "ConfigurationError",
    "ScenarioError",
    "OutputFolderError",
    "RunFolderError",
    "TemporaryFolderError",
    "RunError",
    "SimulationError",
    "RunInterrupted",
    "BuildError",
    "NumericalError",
    "check_finite",
    "closest_name",
]


class AntislipError(Exception):
    """Base class of every exception raised on purpose by antislip-fmu."""


class InputError(AntislipError, ValueError):
    """Bad input, found before anything ran; the message names the place and what is allowed."""


class ParameterError(InputError):
    """A model parameter that does not exist or whose value makes no physical sense."""


class ConfigurationError(InputError):
    """A co-simulation set-up that cannot run: unknown FMU instance or variable, a connection to
    something that is not an input, mismatched types, a time that is not a communication point, ...

    Attributes:
        argument: which argument of the master or the system was wrong, as ``(name, key)``: for
            instance ``("events", 3)`` for the fourth event, ``("record", 0)``, ``("parameters",
            "M")``, ``("external_inputs", "controller.u_r")``, ``("stop_time", None)``; ``None``
            when not known. A caller that built those arguments from a file uses it to name the
            file's field.
    """

    def __init__(self, message: str, argument: tuple[str, Any] | None = None) -> None:
        super().__init__(message)
        self.argument = argument


class ScenarioError(InputError):
    """A scenario that cannot run: the message names the file, the field and what is allowed."""


class OutputFolderError(InputError):
    """The output folder cannot be used: it is a file, cannot be created or written, or another run
    is writing into it."""


class RunFolderError(InputError):
    """A folder given as a finished run's output folder (``antislip plot``) that is not one: missing,
    not a run's folder, an incomplete or streamed run, or a run written without what is asked of it."""


class TemporaryFolderError(InputError):
    """The private temporary folder of runs (``<TMPDIR>/antislip-<uid>``) cannot be used: it cannot be
    created, or it is not a folder of this user that only this user may enter."""


class RunError(AntislipError, RuntimeError):
    """A run that had started could not finish.

    Attributes:
        result: the partial :class:`~antislip_fmu.cosim.recording.Result` holding every communication
            point recorded before the run stopped (``result.metadata.complete`` is ``False``), or
            ``None`` if it stopped before a result buffer existed.
    """

    def __init__(self, message: str, result: Any = None) -> None:
        super().__init__(message)
        self.result = result


class SimulationError(RunError):
    """An FMU returned discard/error/fatal, or a user callback raised, while the system was running.

    Attributes:
        fmu: name of the FMU instance that failed (``None`` if not caused by an FMU).
        time: simulation time in seconds at which the failure happened (``None`` if unknown).
        log: the FMU's own log messages captured through the FMI logger callback, oldest first.
    """

    def __init__(self, message: str, result: Any = None, fmu: str | None = None,
                 time: float | None = None, log: tuple[str, ...] = ()) -> None:
        super().__init__(message, result)
        self.fmu = fmu
        self.time = time
        self.log = tuple(log)


class RunInterrupted(RunError):
    """The user interrupted the run (Ctrl-C); it stopped between two communication steps.

    Attributes:
        time: the last communication point recorded [s].
    """

    def __init__(self, message: str, result: Any = None, time: float | None = None) -> None:
        super().__init__(message, result)
        self.time = time


class BuildError(AntislipError, RuntimeError):
    """An FMU could not be built (the message names the script or tool and the reason)."""


class NumericalError(AntislipError, FloatingPointError):
    """A model step that cannot give a finite result within its bounded work: the message names the
    variable that is not finite, or the limit the integration reached."""


def check_finite(names: Sequence[str], values: Sequence[float], what: str, when: str) -> None:
    """Raise :class:`NumericalError` for the first of ``values`` that is not finite.

    Models call this as the slow path of a cheap test (a sum of the values that is not finite), so
    ``values`` may all be finite: then nothing is raised.

    Args:
        names: the variables' names, in the order of ``values``.
        values: their values.
        what: what they are, e.g. ``"plant output"``.
        when: where it happened, e.g. ``"after the step to t = 0.002 s"``.
    """
    for name, value in zip(names, values):
        if not math.isfinite(value):
            raise NumericalError(f"{what} {name} is not finite ({value!r}) {when}")


#: How a value's type is named in error messages (the TOML names of the types).
_TYPE_NAMES = {bool: "boolean", int: "integer", float: "number", str: "string", list: "array", dict: "table"}


def type_name(value: Any) -> str:
    """The name of ``value``'s type in an error message: boolean, integer, number, string, array,
    table, or else the Python type's name."""
    return _TYPE_NAMES.get(type(value), type(value).__name__)


def closest_name(name: str, candidates: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the candidate closest to ``name`` (difflib), or ``""``."""
    matches = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=1, cutoff=0.6)
    return f" (did you mean '{matches[0]}'?)" if matches else ""
