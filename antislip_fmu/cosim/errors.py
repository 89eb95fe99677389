"""Exceptions of the co-simulation master.

Two kinds of failure are kept apart:

* :class:`ConfigurationError` -- the description of the system or of the run is wrong (unknown FMU
  instance or variable, a connection to something that is not an input, mismatched types, a stop
  time that is not a whole number of steps, ...). Raised before any FMU binary is loaded, it names
  the FMU instance, the variable and what exists instead. It subclasses :class:`ValueError`.
* :class:`SimulationError` -- an FMU (or a user callback) failed while the system was running. It
  names the FMU instance, the function, the simulation time, includes the FMU's own log messages
  and carries the partial result (``error.result``, marked incomplete).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover - import for type hints only
    from .recording import Result

__all__ = ["CosimError", "ConfigurationError", "SimulationError"]


class CosimError(Exception):
    """Base class of every error raised by :mod:`antislip_fmu.cosim`."""


class ConfigurationError(CosimError, ValueError):
    """The system, a connection, a parameter, an event or a run setting is invalid.

    The message names the FMU instance and variable concerned and lists what is allowed.
    """


class SimulationError(CosimError, RuntimeError):
    """A run failed after it had started (an FMU returned discard/error/fatal, or a callback raised).

    Attributes:
        result: the partial :class:`~antislip_fmu.cosim.recording.Result` holding every communication
            point recorded before the failure (``result.metadata.complete`` is ``False``), or ``None``
            if the failure happened before a result buffer existed.
        fmu: name of the FMU instance that failed (``None`` if not caused by an FMU).
        time: simulation time in seconds at which the failure happened (``None`` if unknown).
        log: the FMU's own log messages captured through the FMI logger callback, oldest first.
    """

    def __init__(
        self,
        message: str,
        result: "Result | None" = None,
        fmu: str | None = None,
        time: float | None = None,
        log: tuple[str, ...] = (),
    ) -> None:
        super().__init__(message)
        self.result = result
        self.fmu = fmu
        self.time = time
        self.log = tuple(log)
