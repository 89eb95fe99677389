"""External inputs: values for unconnected FMU inputs given as a function of time or as a table.

An external input is either

* a callable ``u(t) -> value`` (``t`` in seconds), called once at every communication point
  ``t_k`` (``k >= 1``) before that point's exchange, and once at ``t_0`` in initialization mode; or
* a table ``(times, values)`` (two sequences, or an array of shape ``(m, 2)``) with strictly
  increasing times in seconds. Continuous Real inputs are interpolated linearly; discrete Real
  inputs (FMI variability ``discrete``) and Integer and Boolean inputs hold the last table value at
  or before ``t_k`` (a table time within the grid's tolerance of ``t_k`` counts as reached). Before the first and after the last table time
  the end values are held. Tables are sampled at all communication points before the run.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from ..errors import ConfigurationError
from ..timegrid import TIME_TOLERANCE
from .variables import BOOLEAN, INTEGER, REAL

__all__ = ["ExternalInput", "as_external_input"]


class ExternalInput:
    """One external input: a callable ``u(t)`` or a sampled table for one FMU input.

    Attributes:
        target: the input, ``"<instance>.<variable>"``.
        function: the callable, or ``None`` for a table.
        times, values: the table (``None`` for a callable).
    """

    def __init__(self, target: str, source: Callable[[float], Any] | Sequence[Any] | np.ndarray) -> None:
        """Wrap ``source`` (a callable or a table, see the module docstring) for input ``target``.

        Raises:
            ConfigurationError: ``source`` is neither a callable nor a valid table.
        """
        self.target = target
        self.function: Callable[[float], Any] | None = None
        self.times: np.ndarray | None = None
        self.values: np.ndarray | None = None
        if callable(source):
            self.function = source
            return
        try:
            if isinstance(source, np.ndarray) and source.ndim == 2 and source.shape[1] == 2:
                times, values = source[:, 0], source[:, 1]
            else:
                times, values = source
            times = np.asarray(times, dtype=float)
            values = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise ConfigurationError(
                f"external input '{target}' must be a callable u(t) or a table (times, values), got {type(source).__name__}"
            ) from None
        if times.ndim != 1 or times.shape != values.shape or times.size == 0:
            raise ConfigurationError(
                f"external input '{target}': the table needs two 1-D sequences of equal, non-zero length "
                f"(got shapes {times.shape} and {values.shape})"
            )
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
            raise ConfigurationError(f"external input '{target}': table times must be finite and strictly increasing")
        self.times, self.values = times, values

    def check_kind(self, kind: str) -> None:
        """Check that this input can drive an input of ``kind`` ("Real", "Integer" or "Boolean").

        Raises:
            ConfigurationError: a String input, or table values that are not integers (Integer
                inputs) or not 0/1 (Boolean inputs).
        """
        if kind not in (REAL, INTEGER, BOOLEAN):
            raise ConfigurationError(f"external input '{self.target}': {kind} inputs are not supported")
        if self.values is None:
            return
        if not np.all(np.isfinite(self.values)):
            raise ConfigurationError(f"external input '{self.target}': table values must be finite")
        if kind == INTEGER and not np.all(self.values == np.rint(self.values)):
            raise ConfigurationError(f"external input '{self.target}' is an Integer input: table values must be integers")
        if kind == BOOLEAN and not np.all((self.values == 0) | (self.values == 1)):
            raise ConfigurationError(f"external input '{self.target}' is a Boolean input: table values must be 0 or 1")

    def sample(self, times: np.ndarray, kind: str, hold: bool = False) -> list[Any]:
        """Table values at the communication points ``times`` (seconds), as Python scalars of ``kind``.

        Real values are interpolated linearly unless ``hold`` (a discrete Real input); all others
        hold. Only for tables (``function is None``), after :meth:`check_kind`.
        """
        assert self.times is not None and self.values is not None
        if kind == REAL and not hold:
            return np.interp(times, self.times, self.values).tolist()
        step = float(times[1] - times[0]) if len(times) > 1 else 1.0
        index = np.searchsorted(self.times, np.asarray(times) + TIME_TOLERANCE * step, side="right") - 1
        held = self.values[np.clip(index, 0, self.times.size - 1)]
        if kind == REAL:
            return held.tolist()
        if kind == INTEGER:
            return [int(v) for v in held]
        return [bool(v) for v in held]


def as_external_input(target: str, source: Any) -> ExternalInput:
    """Wrap ``source`` as an :class:`ExternalInput` for ``target`` (no-op if it already is one)."""
    if isinstance(source, ExternalInput):
        if source.target != target:
            raise ConfigurationError(
                f"external input given for '{target}' was built for '{source.target}'"
            )
        return source
    return ExternalInput(target, source)
