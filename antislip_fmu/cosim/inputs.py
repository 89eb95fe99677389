"""External inputs: values for unconnected FMU inputs given as a function of time or as a table.

An external input is either

* a callable ``u(t) -> value`` (``t`` in seconds), called once at every communication point
  ``t_k`` (``k >= 1``) before that point's exchange, and once at ``t_0`` in initialization mode;
* a table ``(times, values)`` (two sequences, or an array of shape ``(m, 2)``) with strictly
  increasing times in seconds. Continuous Real inputs are interpolated linearly; discrete Real
  inputs (FMI variability ``discrete``) and Integer and Boolean inputs hold the last table value at
  or before ``t_k`` (a table time within the grid's tolerance of ``t_k`` counts as reached). Before
  the first and after the last table time the end values are held; or
* a signal: an object with a method ``sample(times) -> values`` that gives a Real input's values at
  an array of communication points [s] at once (a scenario's command, :mod:`antislip_fmu.scenario.signals`).

Tables and signals are sampled a window of communication points at a time, as the run reaches them
(:class:`~antislip_fmu.cosim.plan.ExternalSamples`), so a long run holds no per-step array.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from ..errors import ConfigurationError
from ..timegrid import TIME_TOLERANCE
from .variables import BOOLEAN, INTEGER, REAL, kind_of

__all__ = ["ExternalInput", "as_external_input"]


class ExternalInput:
    """One external input: a callable ``u(t)`` or a sampled table for one FMU input.

    Attributes:
        target: the input, ``"<instance>.<variable>"``.
        function: the callable, or ``None`` for a table or a signal.
        signal: the signal (an object with ``sample(times)``), or ``None``.
        times, values: the table (``None`` for a callable or a signal).
    """

    def __init__(self, target: str, source: Callable[[float], Any] | Sequence[Any] | np.ndarray) -> None:
        """Wrap ``source`` (a callable, a table or a signal, see the module docstring) for ``target``.

        Raises:
            ConfigurationError: ``source`` is neither a callable, nor a signal, nor a valid table.
        """
        self.target = target
        self.function: Callable[[float], Any] | None = None
        self.signal: Any = None
        self.times: np.ndarray | None = None
        self.values: np.ndarray | None = None
        if callable(getattr(source, "sample", None)):
            self.signal = source
            return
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
        if self.signal is not None and kind != REAL:
            raise ConfigurationError(f"external input '{self.target}' is a {kind} input: a signal "
                                     f"(sample(times)) can drive Real inputs only; give a table")
        if self.values is None:
            return
        if not np.all(np.isfinite(self.values)):
            raise ConfigurationError(f"external input '{self.target}': table values must be finite")
        if kind == INTEGER and not np.all(self.values == np.rint(self.values)):
            raise ConfigurationError(f"external input '{self.target}' is an Integer input: table values must be integers")
        if kind == BOOLEAN and not np.all((self.values == 0) | (self.values == 1)):
            raise ConfigurationError(f"external input '{self.target}' is a Boolean input: table values must be 0 or 1")

    def sample(self, times: np.ndarray, kind: str, hold: bool = False) -> np.ndarray | list[Any]:
        """Table or signal values at the communication points ``times`` (seconds): a float64 array
        for Real inputs (8 bytes per point), else a list of Python scalars of ``kind``.

        Table values of Real inputs are interpolated linearly unless ``hold`` (a discrete Real
        input); all others hold. Not for callables, after :meth:`check_kind`.

        Raises:
            ConfigurationError: a signal gave values that are not finite, or not one per point.
        """
        if self.signal is not None:
            values = np.asarray(self.signal.sample(times), dtype=np.float64)
            if values.shape != np.shape(times) or not np.all(np.isfinite(values)):
                raise ConfigurationError(f"external input '{self.target}': its signal must give one finite value per "
                                         f"communication point (times {float(times[0])!r} .. {float(times[-1])!r} s)")
            return values
        assert self.times is not None and self.values is not None
        if kind == REAL and not hold:
            return np.interp(times, self.times, self.values)
        step = float(times[1] - times[0]) if len(times) > 1 else 1.0
        index = np.searchsorted(self.times, np.asarray(times) + TIME_TOLERANCE * step, side="right") - 1
        held = self.values[np.clip(index, 0, self.times.size - 1)]
        if kind == REAL:
            return np.asarray(held, dtype=np.float64)
        if kind == INTEGER:
            return [int(v) for v in held]
        return [bool(v) for v in held]


def sampling_of(variable: Any) -> tuple[str, bool]:
    """How a table or signal is applied to the FMU input ``variable`` (an fmpy ``ModelVariable``): its
    exchange kind (:func:`~.variables.kind_of`) and whether table values hold between their points (a
    discrete Real input) instead of being interpolated; the ``kind, hold`` of :meth:`ExternalInput.sample`."""
    return kind_of(variable), variable.variability == "discrete"


def as_external_input(target: str, source: Any) -> ExternalInput:
    """Wrap ``source`` as an :class:`ExternalInput` for ``target`` (no-op if it already is one)."""
    if isinstance(source, ExternalInput):
        if source.target != target:
            raise ConfigurationError(
                f"external input given for '{target}' was built for '{source.target}'"
            )
        return source
    return ExternalInput(target, source)
