"""The controller advanced by communication steps of any length: sampled-data semantics on its grid.

A host steps the controller by communication steps ``h`` [s]; the controller samples at its own
instants ``t_0 + j T`` (``T`` its sampling period, ``t_0`` the start of the run). It keeps its own time
on that grid, ``t_0 + (k + phase) T`` (``k`` samples taken, ``phase`` in ``[0, 1)`` the fraction of a
period since the last instant reached), and moves it on by each step's length; the host's own clock
is not used, so a host that sums its steps (OMSimulator, Ecos: 2000 steps of 1 ms end at
1.9999999999998905 s) does not move the sample instants. Per step:

* **A step that ends on a sample instant** (within :data:`~antislip_fmu.timegrid.TIME_TOLERANCE`
  relative to ``T``; relative to the number of periods for a step of many) advances to that instant.
  From an instant this is a step of ``n >= 1`` whole periods, which runs ``n`` samples with the inputs
  held, exactly as before; a step of ``T (1 - 1e-13)`` runs one. A step that ends within the tolerance
  of the instant where the controller already stands (OMSimulator's last step of 1.09e-13 s after
  2000 steps of 1 ms) runs none and succeeds.
* **A step that ends between two instants** (a true fraction, e.g. ``T/2``, ``1.5 T``, or a step far
  shorter than ``T``) runs the samples of the instants it passes and stops between two: the
  controller then holds its outputs (zero-order hold) until the next instant. The sample at an
  instant uses the inputs the host set for the communication step in which that instant falls (an
  instant at the start of a step belongs to that step, one at its end to the next); inputs the
  host sets at a point between two instants wait for the next instant and do not change the
  outputs. So two steps of ``T/2`` give the same outputs at ``T`` as one step of ``T``, and a step of
  ``1.5 T`` from an instant runs one sample and holds the outputs of the second instant, whose
  update waits for the next step.

At an instant the outputs are, as for whole steps, those of the inputs set there (direct
feedthrough). No FMI here: :mod:`fmus.AntiSlipController` calls this class.
"""

from __future__ import annotations

import math

from ..timegrid import TIME_TOLERANCE, check_step, whole_multiple
from .controller import AntiSlipController, INPUT_NAMES, check_inputs


def samples_reached(phase: float, step_size: float, T: float) -> tuple[int, float]:
    """Where a step of ``step_size`` [s] takes a controller that stands ``phase`` periods (in ``[0, 1)``)
    after its last sample instant, on a grid of period ``T`` [s].

    Returns:
        ``(n, phase_after)``: the number of sample instants the step reaches (``n >= 0``) and the fraction
        of a period past the last of them at the step's end (0.0 when it ends on an instant, within
        :data:`~antislip_fmu.timegrid.TIME_TOLERANCE`).

    Raises:
        ValueError: ``step_size`` is not in ``(0, MAX_COMMUNICATION_STEP]`` (at most 1 s:
            :func:`~antislip_fmu.timegrid.check_step`).
    """
    check_step(step_size)
    x = phase + step_size / T  # periods from the last instant reached to the end of the step
    n = whole_multiple(x, 1.0)
    if n is not None:
        return n, 0.0
    if x <= TIME_TOLERANCE:  # round-off of the host's clock at the instant where it stands
        return 0, 0.0
    n = math.floor(x)
    return n, x - n


class SampledController:
    """An :class:`~antislip_fmu.control.AntiSlipController` stepped by communication steps of any length
    (the rules of this module's docstring).

    Args:
        controller: the controller; its sampling period ``params.T`` [s] is the grid's period.
    """

    def __init__(self, controller: AntiSlipController):
        self.controller = controller
        self._pending = None  # the host's inputs while between two instants (None: on an instant)
        self.restart()

    def restart(self) -> None:
        """Stand on a sample instant again (the start of a run); inputs waiting for an instant are set."""
        if self._pending is not None:
            self.controller.set_inputs(*self._pending)
        self._pending = None
        self._phase = 0.0
        self._whole = (None, None, 0)  # (step size [s], T [s], samples) of the last whole step from an instant

    @property
    def phase(self) -> float:
        """Fraction of a period since the last sample instant reached (0.0: on an instant) [-]."""
        return self._phase

    @property
    def inputs(self) -> tuple[float, float, float]:
        """The inputs the host set last ``(i [A], w [rad/s], u_r [V])``."""
        pending = self._pending
        return self.controller.inputs if pending is None else pending

    def set_inputs(self, i: float, w: float, u_r: float) -> None:
        """Set the inputs ``i`` [A], ``w`` [rad/s], ``u_r`` [V]: at an instant as the controller's inputs
        (the outputs follow them), between two instants for the next instant (the outputs hold).

        Raises:
            ValueError: an input is outside its bounds or not a number (:func:`~.controller.check_inputs`).
        """
        if self._pending is None:
            self.controller.set_inputs(i, w, u_r)
        else:
            check_inputs(i, w, u_r)
            self._pending = (i, w, u_r)

    def set_input(self, name: str, value: float) -> None:
        """Set one input by name (one of :data:`~antislip_fmu.control.controller.INPUT_NAMES`) [its unit]."""
        inputs = list(self.inputs)
        inputs[INPUT_NAMES.index(name)] = float(value)
        self.set_inputs(*inputs)

    def step(self, step_size: float) -> int:
        """Advance by one communication step of ``step_size`` [s]; returns the samples run (at most
        ``MAX_COMMUNICATION_STEP / T``: 1000 at T = 1 ms, 1e6 at the smallest T of 1 us).

        Raises:
            ValueError: ``step_size`` is not in ``(0, MAX_COMMUNICATION_STEP]``.
            NumericalError: a sample's state is not finite (:meth:`AntiSlipController.advance`).
        """
        controller = self.controller
        T = controller.params.T
        last_step, last_T, n = self._whole
        if step_size != last_step or T != last_T or self._pending is not None:
            n, phase = samples_reached(self._phase, step_size, T)
            if self._pending is not None:
                if n:  # the update of the instant it stood after, with the inputs sampled there
                    controller.advance()
                    controller.set_inputs(*self._pending)  # the inputs of the instants in this step
                    self._pending = None
                    for _ in range(n - 1):
                        controller.advance()
            else:
                for _ in range(n):
                    controller.advance()
                if not phase:
                    self._whole = (step_size, T, n)
            if phase and self._pending is None:  # between two instants from now: the outputs hold
                self._pending = controller.inputs
            self._phase = phase
            return n
        for _ in range(n):  # a whole number of periods from an instant, as the step before
            controller.advance()
        return n
