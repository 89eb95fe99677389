"""The communication grid ``t_k = t_0 + k h`` and the one tolerance for times on it.

Every time in this project that must fall on a grid -- a stop time, an event time, a communication
step that must be a whole number of a controller's sampling periods, the edge of a command -- is
compared with :data:`TIME_TOLERANCE`, relative to the step: a time within ``TIME_TOLERANCE * h`` of a
grid point is that grid point. Times are computed from the integer ``k`` (never accumulated).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

__all__ = ["TIME_TOLERANCE", "MAX_STEPS", "MAX_COMMUNICATION_STEP", "TimeGrid", "check_step", "whole_multiple"]

#: Relative tolerance for a time to count as a grid point (relative to the step size) [-].
TIME_TOLERANCE = 1e-9
#: The most communication steps one run may have (a year at 1 ms is 3.2e10).
MAX_STEPS = 10**11
#: The longest communication step the project's FMUs take [s]: a thousand of the controller's 1 ms
#: sampling periods, a thousand of the plant's default max_substep. With the smallest sampling period and
#: max_substep (1 us) one step is then at most 1e6 samples or 4e6 + 1000 internal steps of the plant
#: (:func:`antislip_fmu.physics.integrator.substep_budget`): bounded work, whatever a host asks for.
MAX_COMMUNICATION_STEP = 1.0


def check_step(step: float) -> None:
    """Check a communication step ``step`` [s] the project's models are asked to take.

    Raises:
        ValueError: ``step`` is not a number in ``(0, MAX_COMMUNICATION_STEP]`` (NaN and infinities
            included).
    """
    if not 0.0 < step <= MAX_COMMUNICATION_STEP:
        raise ValueError(f"a communication step must be > 0 s and at most {MAX_COMMUNICATION_STEP:g} s, "
                         f"got {step!r} s")


def whole_multiple(span: float, step: float) -> int | None:
    """``n`` if ``span`` [s] is ``n >= 1`` whole steps of ``step`` [s] (within the tolerance), else None."""
    ratio = span / step
    if not math.isfinite(ratio):
        return None
    n = round(ratio)
    if n < 1 or abs(n - ratio) > TIME_TOLERANCE * max(1.0, ratio):
        return None
    return n


@dataclass(frozen=True)
class TimeGrid:
    """Communication points ``t_k = start + k step`` for ``k = 0 .. n_steps`` (all in seconds).

    Build it with :meth:`checked`, which refuses a stop time that is not a whole number of steps.
    """

    start: float
    step: float
    n_steps: int

    @classmethod
    def checked(cls, start: float, stop: float, step: float) -> "TimeGrid":
        """The grid from ``start`` to ``stop`` with step ``step`` [s].

        Raises:
            ValueError: the step is not positive and finite, ``stop`` is not after ``start``, or
                ``stop - start`` is not a whole number of steps; the message suggests the nearest
                stop times that are.
        """
        for label, value in (("start time", start), ("stop time", stop), ("step size", step)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"the {label} must be a finite number of seconds, got {value!r}")
        if not step > 0:
            raise ValueError(f"the step size must be > 0, got {step!r} s")
        span = stop - start
        if not span > 0:
            raise ValueError(f"the stop time ({stop!r} s) must be after the start time ({start!r} s)")
        if not span / step <= MAX_STEPS:
            raise ValueError(f"{span!r} s in steps of {step!r} s are more than {MAX_STEPS:.0e} steps, the most "
                             f"one run may have")
        n = whole_multiple(span, step)
        if n is None:
            ratio = span / step
            lower = start + max(math.floor(ratio), 1) * step
            upper = start + math.ceil(ratio) * step
            raise ValueError(f"{stop!r} s is not a whole number of steps of {step!r} s from {start!r} s "
                             f"((stop - start)/h = {ratio!r}); use for instance {lower!r} or {upper!r}")
        return cls(float(start), float(step), n)

    @property
    def stop(self) -> float:
        """The last communication point ``t_n`` [s]."""
        return self.start + self.n_steps * self.step

    def times(self) -> np.ndarray:
        """All communication points ``t_0 .. t_n`` [s]."""
        return self.points(0, self.n_steps + 1)

    def points(self, first: int, count: int) -> np.ndarray:
        """The points ``t_first .. t_(first + count - 1)`` [s] (also beyond ``t_n``), each computed as
        ``start + k step`` like every time of this grid."""
        # numpy only where arrays are made: the controller FMU uses this module's tolerance and runs
        # on the standard library alone (its bundled runtime has no numpy)
        import numpy as np

        return self.start + np.arange(first, first + count, dtype=np.float64) * self.step

    def index(self, time: float) -> int:
        """``k`` with ``t_k == time`` (within the tolerance).

        Raises:
            ValueError: ``time`` is not a communication point of this grid; the message names the
                nearest ones.
        """
        if isinstance(time, bool) or not isinstance(time, (int, float)) or not math.isfinite(time):
            raise ValueError(f"a time must be a finite number of seconds, got {time!r}")
        k = round((time - self.start) / self.step)
        if 0 <= k <= self.n_steps and abs(self.start + k * self.step - time) <= TIME_TOLERANCE * self.step:
            return k
        k_low = math.floor((time - self.start) / self.step)
        near = [repr(self.start + j * self.step) for j in (k_low, k_low + 1) if 0 <= j <= self.n_steps]
        raise ValueError(f"t = {time!r} s is not a communication point t0 + k h of this run (t0 = {self.start!r} s, "
                         f"h = {self.step!r} s, k = 0..{self.n_steps})"
                         + (f"; nearest points: {', '.join(near)}" if near else ""))
