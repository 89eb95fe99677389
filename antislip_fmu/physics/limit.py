"""The physical traction limit: the best motion the plant's motor and tyre allow for a given command.

A traction controller can only take torque away (``u <= u_r`` while driving, ``u >= u_r`` while
braking). The best it can then do at every instant is:

* **tyre-limited** (the motor could spin or lock the wheel): hold the slip ratio exactly at the peak
  of the Magic Formula, ``lambda = +-slip_peak``, so that the tyre force is ``+-mu_peak N``. The wheel
  is then tied to the body, ``w = v / (r (1 - slip_peak))`` (braking: ``w = v (1 - slip_peak) / r``),
  and the motor must supply the torque of eq. (1) for that motion::

      K_t i = J dw/dt + B w + D sgn(w) + F r,     F = +-mu_peak N,     M dv/dt + C v = F

  with the current ``i`` and amplifier output ``e_i`` this needs (eqs. 1 and 10), and the command
  ``u = (T_a de_i/dt + e_i) / K_1 + K_i R_i i`` that produces them. This holds as long as that
  command stays within the driver's command (``s u <= s u_r``, ``s`` the sign of the command).
* **motor-limited** (it cannot): the command is passed on, ``u = u_r``, and the plant's own dynamics
  (:class:`~.plant.Plant`, the same equations and integrator as every simulation) move the state,
  with the tyre below its peak. When the slip reaches the peak in the direction of the command
  (``s lambda >= slip_peak``), the motion becomes tyre-limited again.

Idealisations (each favours the limit, so that it is an upper bound of what a controller sampled at
1 ms with noisy sensors can reach): when the tyre-limited motion starts, or the surface changes during
it, the current and the wheel speed are put onto the tyre-limited path at once (the command may go
arbitrarily far below ``u_r`` for an instant); the slip is held exactly at the peak.

Scope: this is an upper bound for a command that is held (the evaluation's cases; a brute-force search
over commands ``u <= u_r`` found none more than 0.06 % above it; open loop, at most 0.25 % above it in
the evaluation's cases: the 0.03 kg vehicle on ice at 0.3 V, whose wheel spins far past ice's flat
peak). It is the greedy policy, without foresight: when the command drops to zero while a wheel spins, the spinning wheel's kinetic energy
keeps driving the body through the tyre after the command has ended, which the wheel held at the peak
slip does not store. With pulsed commands open loop can therefore exceed it (the ``identification``
scenario's 0.6 V pulses on snow: open loop covers 134 % of it).

Why "traction efficiency" (mean F / mean(mu_peak N)) cannot reach 1: in the motor-limited phases even
this ideal controller has ``|F| < mu_peak N``, because the motor (its current falls with the back-EMF
``K_e w`` as the wheel speeds up, and part of its torque accelerates the wheel's own inertia J) cannot
supply more. The limit's own efficiency is reported as :attr:`TractionLimit.traction_efficiency`.

Plain physics, no FMI: the dynamics, the tyre law and its peak come from :mod:`.plant`,
:mod:`.dynamics` and :mod:`.tyre`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import partial
from typing import Any, Callable, Iterable, Protocol

import numpy as np

from .dynamics import limited_command
from .plant import Plant, PlantParameters
from .tyre import wheel_speed_for_slip

class ParameterChanges(Protocol):
    """Changes of the plant's parameters during a run (a road's surface changes), as every executor
    of a run applies them: the rule of when lives in :class:`antislip_fmu.cosim.events.EventSchedule`,
    and :class:`antislip_fmu.pair.truth.PlantChanges` presents it to the limit."""

    def before_outputs(self, k: int) -> Iterable[tuple[str, Any]]:
        """``(parameter, value)`` set at the communication point ``k`` before its outputs are read."""

    def after_outputs(self, value_of: Callable[[str], float]) -> Iterable[tuple[str, Any]]:
        """``(parameter, value)`` set after the outputs of a point are recorded, before the step from it;
        ``value_of(name)`` gives a plant output of that point."""


class _NoChanges:
    """A run without parameter changes."""

    def before_outputs(self, k: int) -> tuple:
        return ()

    def after_outputs(self, value_of: Callable[[str], float]) -> tuple:
        return ()


#: Fine steps per communication step used by :func:`traction_limit` by default, in the steps where
#: the motion switches between motor-limited and tyre-limited (the others are taken whole).
DEFAULT_SUBSTEPS = 10


@dataclass
class TractionLimit:
    """The limit trajectory at the communication points (SI units).

    Attributes:
        time: communication points [s].
        x: travelled distance [m].
        v: vehicle speed [m/s].
        w: wheel angular velocity [rad/s].
        F: tyre force [N].
        mu_peak: peak friction coefficient of the surface at each point [-].
        tyre_limited: True where the tyre is held at its peak (False: motor-limited, u = u_r).
        N: vertical force of the run [N].
    """

    time: np.ndarray
    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    F: np.ndarray
    mu_peak: np.ndarray
    tyre_limited: np.ndarray
    N: float

    @property
    def distance(self) -> float:
        """Distance travelled at the end [m]."""
        return float(self.x[-1])

    @property
    def final_speed(self) -> float:
        """Vehicle speed at the end [m/s]."""
        return float(self.v[-1])

    @property
    def stopping_distance(self) -> float:
        """Distance [m] until the vehicle first stands still (:func:`stopping_distance`), NaN if never."""
        return stopping_distance(self.time, self.x, self.v)

    @property
    def traction_efficiency(self) -> float:
        """The limit's own mean(|F|) / mean(mu_peak N) [-] (below 1 wherever the motor binds)."""
        return float(np.mean(np.abs(self.F)) / (np.mean(self.mu_peak) * self.N))


#: Speed [m/s] at or below which a braked vehicle counts as standing (a wheel that sticks at the end
#: can leave the body creeping at a few um/s).
STOP_SPEED = 1e-3


def stopping_distance(time: np.ndarray, x: np.ndarray, v: np.ndarray) -> float:
    """Distance [m] travelled until the speed first falls to :data:`STOP_SPEED` from a faster start,
    else NaN. Interpolated linearly between the two communication points around the stop; ``time``
    [s], ``x`` [m], ``v`` [m/s]."""
    if len(v) == 0 or not v[0] > STOP_SPEED:
        return math.nan
    stopped = np.nonzero(v <= STOP_SPEED)[0]
    if len(stopped) == 0:
        return math.nan
    k = int(stopped[0])
    fraction = (v[k - 1] - STOP_SPEED) / (v[k - 1] - v[k]) if v[k - 1] != v[k] else 1.0
    return float(x[k - 1] + fraction * (x[k] - x[k - 1]))


class _PeakPath:
    """The tyre-limited motion in one direction on one surface: everything as a function of ``v``.

    Args:
        plant: the plant (for its parameters and the peak of its current surface).
        direction: +1 driving (slip +slip_peak), -1 braking (slip -slip_peak).
    """

    def __init__(self, plant: Plant, direction: float):
        p = plant.params
        self.p, self.s = p, direction
        self.slip, self.F = direction * plant.slip_peak, direction * plant.mu_peak * p.N

    def wheel_speed(self, v: float) -> float:
        """Wheel angular velocity [rad/s] with the slip ratio at the peak for vehicle speed ``v`` [m/s].

        The inverse of the slip ratio (:func:`.tyre.wheel_speed_for_slip`): the wheel is faster than the
        body while driving, slower while braking.
        """
        return self._wheel(v)[0]

    def _wheel(self, v: float) -> tuple[float, float]:
        """:meth:`wheel_speed` [rad/s] at ``v`` [m/s] and its slope dw/dv [rad/m] (piecewise linear)."""
        p = self.p
        v_w, slope = wheel_speed_for_slip(self.slip, v, p.v_eps)
        return v_w / p.r, slope / p.r

    def acceleration(self, v: float) -> float:
        """Body acceleration dv/dt [m/s^2] at speed ``v`` [m/s] (eq. 3)."""
        return (self.F - self.p.C * v) / self.p.M

    def motor_state(self, v: float) -> tuple[float, float, float]:
        """Amplifier output e_i [V], current i [A] and command u [V] that hold the path at speed v [m/s].

        On the path every quantity is a (piecewise) linear function of ``v``, so its time derivative
        is its slope in ``v`` times the body's acceleration: eq. (1) gives the current from the wheel's
        motion, the armature equation the amplifier output, eq. (10) the command.
        """
        p = self.p
        w, w_slope = self._wheel(v)
        a, a_slope = self.acceleration(v), -p.C / p.M
        coulomb = p.D if w > 0.0 else -p.D if w < 0.0 else 0.0
        i = (p.J * w_slope * a + p.B * w + coulomb + self.F * p.r) / p.Kt
        i_slope = (p.J * w_slope * a_slope + p.B * w_slope) / p.Kt
        e_i = p.R * i + p.Ke * w + p.L * i_slope * a
        e_slope = p.R * i_slope + p.Ke * w_slope + p.L * i_slope * a_slope
        return e_i, i, (p.Ta * e_slope * a + e_i) / p.K1 + p.KiRi * i

    def advance(self, v: float, x: float, h: float) -> tuple[float, float]:
        """Speed [m/s] and distance [m] after ``h`` [s] on the path (exact for C = 0, RK4 otherwise)."""
        a1 = self.acceleration(v)
        a2 = self.acceleration(v + 0.5 * h * a1)
        a3 = self.acceleration(v + 0.5 * h * a2)
        a4 = self.acceleration(v + h * a3)
        v_new = v + h * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
        x_new = x + h * (v + h * (a1 + a2 + a3) / 6.0)
        return v_new, x_new

    def feasible(self, u: float, e_i: float, u_r: float) -> bool:
        """Whether the command ``u`` [V] and amplifier output ``e_i`` [V] the path needs are within the
        driver's command ``u_r`` [V] and the amplifier's own limits."""
        p = self.p
        if self.s * u > self.s * u_r or limited_command(u, p) != u:
            return False
        return not (p.e_max and abs(e_i) > p.e_max)


def traction_limit(plant_params: PlantParameters, command: Callable[[float], float], stop_time: float,
                   step: float = 1e-3, changes: ParameterChanges | None = None,
                   substeps: int = DEFAULT_SUBSTEPS) -> TractionLimit:
    """The traction limit of a run (see the module docstring).

    Args:
        plant_params: the true plant parameters (noise settings are irrelevant).
        command: the driver's command u_r [V] as a function of time [s]; it is held over each step.
        stop_time: end of the run [s].
        step: communication step [s] (the command is sampled and the changes applied at these points).
        changes: the run's changes of plant parameters (its road), applied as the run applies them;
            None for none.
        substeps: fine steps per communication step where the motion switches between motor- and
            tyre-limited (located to ``step / substeps``); a step without a switch is taken whole.
            With 1, every step is taken whole and a switch is found at the step's end.

    Returns:
        the limit trajectory at the communication points.

    Raises:
        ValueError: ``stop_time``, ``step`` or ``substeps`` is not positive.
    """
    if not (stop_time > 0.0 and step > 0.0 and substeps >= 1):
        raise ValueError(f"traction_limit needs stop_time > 0, step > 0 and substeps >= 1, got "
                         f"{stop_time!r}, {step!r}, {substeps!r}")
    plant = Plant(dataclasses.replace(plant_params, noise_enabled=False, encoder_ppr=0))
    n = int(round(stop_time / step))
    h = step / substeps
    changes = changes if changes is not None else _NoChanges()
    plant_output = partial(getattr, plant)
    columns = {name: np.zeros(n + 1) for name in ("time", "x", "v", "w", "F", "mu_peak")}
    held = np.zeros(n + 1, dtype=bool)
    path: _PeakPath | None = None  # the tyre-limited path while on it
    for k in range(n + 1):
        t = k * step
        path = _changed(plant, path, changes.before_outputs(k))
        columns["time"][k], columns["x"][k], columns["v"][k] = t, plant.x, plant.v
        columns["w"][k], columns["F"][k], columns["mu_peak"][k] = plant.w, plant.F, plant.mu_peak
        held[k] = path is not None
        path = _changed(plant, path, changes.after_outputs(plant_output))
        if k == n:
            break
        u_r = float(command(t))
        if substeps > 1 and _whole_step(plant, path, u_r, step, t):
            continue
        for j in range(substeps):
            t_next = t + (j + 1) * h
            if path is not None:
                outcome, x = _path_step(plant, path, u_r, h, t_next)
                if outcome == _MOVED:
                    continue
                if outcome == _STOPS:  # braked to a stop: the body stands still from here
                    plant.set_state((0.0, 0.0, 0.0, 0.0, plant.theta, x))
                    plant.t, path = t_next, None
                    continue
                path = None  # the motor cannot follow: the plant's own dynamics take over with u = u_r
            plant.step(u_r, h, t + j * h)
            s = _reaches_peak(plant, u_r)
            if s:
                path = _enter_path(plant, s)
    return TractionLimit(columns["time"], columns["x"], columns["v"], columns["w"], columns["F"],
                         columns["mu_peak"], held, plant.params.N)


def _reaches_peak(plant: Plant, u_r: float) -> float:
    """The direction (+1 driving, -1 braking) in which the plant's slip has reached the tyre's peak
    under the command ``u_r`` [V], or 0 while it has not (forward motion only)."""
    s = 1.0 if u_r > 0.0 else -1.0 if u_r < 0.0 else 0.0
    moving_on = plant.v >= 0.0 if s > 0.0 else plant.v > 0.0  # forward driving or braking
    return s if s and moving_on and s * plant.slip >= plant.slip_peak else 0.0


def _whole_step(plant: Plant, path: _PeakPath | None, u_r: float, step: float, t: float) -> bool:
    """Advance the plant by the whole communication step ``step`` [s] from ``t`` [s] under ``u_r`` [V]
    if nothing switches within it; otherwise leave (or put) the plant as it was and return False, so
    that the caller finds the switch with its fine steps.

    * Motor-limited (``path`` None): one call of the plant (its integrator keeps the accuracy), kept
      if the slip stays short of the peak at its end. A motor-limited phase takes most of a long
      run, and one call instead of ``substeps`` is most of the limit's cost saved. The slip is
      sampled at the step's end only: a slip that rose to the peak and fell back within one step
      would be missed, where the fine steps sample it 10 times; with a held command the slip moves
      monotonically towards or away from the peak over a millisecond.
    * Tyre-limited: one move along ``path`` (:func:`_path_step`), if the motor can still follow at
      the step's end. On the path the command the motor needs changes monotonically with the speed
      (linear in it, apart from the kink at the slip's speed floor), so a path feasible at both ends
      of a millisecond is feasible all along it.
    """
    if path is not None:
        return _path_step(plant, path, u_r, step, t + step)[0] == _MOVED
    checkpoint = plant.checkpoint()
    plant.step(u_r, step, t)
    if not _reaches_peak(plant, u_r):
        return True
    plant.restore(checkpoint)
    return False


#: Outcomes of :func:`_path_step`: moved along the path; a braked body stops within the step; the
#: motor cannot follow to the step's end.
_MOVED, _STOPS, _LEAVES = "moved", "stops", "leaves"


def _path_step(plant: Plant, path: _PeakPath, u_r: float, h: float, t_next: float) -> tuple[str, float]:
    """Tyre-limited: move the plant along ``path`` by ``h`` [s] to the time ``t_next`` [s] under the
    driver's command ``u_r`` [V] if the motor can still follow at the end.

    Returns:
        ``(outcome, x)``: :data:`_MOVED` (the plant is placed there), or :data:`_STOPS` or
        :data:`_LEAVES` (the plant is left as it was), and the distance [m] at the end of the move.
    """
    v, x = path.advance(plant.v, plant.x, h)
    if path.s < 0.0 and v <= 0.0:
        return _STOPS, x
    e_i, i, u = path.motor_state(v)
    if not path.feasible(u, e_i, u_r):
        return _LEAVES, x
    _place(plant, path, v, x, e_i, i, t_next)
    return _MOVED, x


def _changed(plant: Plant, path: _PeakPath | None, changes: Iterable[tuple[str, Any]]) -> _PeakPath | None:
    """Apply parameter changes to the plant; a tyre-limited motion continues on the new surface's
    peak path. Returns the path from here on."""
    for name, value in changes:
        plant.set_parameter(name, value)
        if path is not None:
            path = _enter_path(plant, path.s)
    return path


def _enter_path(plant: Plant, direction: float) -> _PeakPath | None:
    """Start the tyre-limited path in ``direction`` from the plant's speed and distance.

    Returns None (stay motor-limited) when the path needs more current than the motor carries now:
    then the slip passed the peak by a transient that the current cannot sustain.
    """
    path = _PeakPath(plant, direction)
    e_i, i, _u = path.motor_state(plant.v)
    if direction * i > direction * plant.i:
        return None
    _place(plant, path, plant.v, plant.x, e_i, i, plant.t)
    return path


def _place(plant: Plant, path: _PeakPath, v: float, x: float, e_i: float, i: float, t: float) -> None:
    """Put the plant onto the path at speed ``v`` [m/s], distance ``x`` [m], time ``t`` [s]."""
    w = path.wheel_speed(v)
    plant.set_state((e_i, i, w, v, plant.theta + (t - plant.t) * 0.5 * (w + plant.w), x))
    plant.t = t
