"""Minimal-order disturbance observer, paper eq. (7), sampled at T.

Continuous form (pole ``a = 1/T2``)::

    dz/dt = -a z + a Kt i + a (a J_hat - B) w,      tau_f_hat = z - a J_hat w

For constant ``J_hat`` this is ``tau_f_hat = Q(s) [Kt i - B w] - J_hat Q(s) s w`` with the lag
``Q(s) = 1/(1 + T2 s)``: the observer subtracts the model's inertial and viscous torques from the
drive torque and low-pass filters the rest. Since the true wheel obeys ``J w' + B w = Kt i - tau_f``,
``tau_f_hat = Q tau_f`` when ``J_hat = J``: a step of the disturbance is reached with the time
constant T2 (eq. 8).

Realisation with a time-varying ``J_hat``
    Written as (7), the state ``z`` contains ``a J_hat`` times a filtered speed; when ``J_hat`` changes
    by ``dJ`` the output jumps by ``-a dJ w`` (at 100 rad/s and T2 = 10 ms a change of 1 % of J
    moves ``tau_f_hat`` by 4e-3 N m, a third of the drive torque). This module keeps the two linear
    parts in separate states, ``q1 = Q[Kt i - B w]`` and ``q2 = Q[w]``, and forms
    ``tau_f_hat = q1 - J_hat a (w - q2)``. For constant ``J_hat`` this is exactly (7) (``z = q1 + a J_hat q2``);
    a change of ``J_hat`` now moves the output by ``dJ`` times the filtered acceleration
    ``a (w - q2) = Q s w`` only, which is the physically meaningful part.

Discretisation
    ``"tustin"`` (default): both lags by the bilinear transform, the same rule as the paper's eq. (21)
    filters. It is exact at DC and for ramps: a constant wheel acceleration alpha gives
    ``a (w - q2) -> alpha`` exactly, so the inertial torque ``J_hat alpha`` is not biased.
    ``"zoh"``: exact discretisation of the ODE for inputs held constant over a sample. The speed is
    not a staircase, and the held input lags the true one by T/2: the filtered acceleration of a
    ramp becomes ``alpha aT/(1 - exp(-aT))``, 5.1 % too large at T = 1 ms, T2 = 10 ms. That bias goes
    straight into ``tau_f_hat`` and into every estimate that uses it, so ZOH is kept only for comparison
    (tests/test_control_observer.py shows both).
"""

from __future__ import annotations

import math

from .filters import lag_coefficients

DISCRETISATIONS = ("tustin", "zoh")


class DisturbanceObserver:
    """Disturbance observer of eq. (7) with a time-varying inertia estimate.

    Args:
        T2: observer time constant, pole ``a = 1/T2`` [s].
        T: sampling period [s].
        Kt: torque constant [N m/A].
        B: viscous friction used by the observer [N m s/rad] (the paper keeps it fixed).
        discretisation: ``"tustin"`` (default) or ``"zoh"``.

    The observer starts at rest (``i = w = 0``); :meth:`reset` can start it in steady state for a
    constant current and speed.
    """

    __slots__ = ("T2", "T", "Kt", "B", "a", "discretisation", "_beta", "_g_now", "_g_prev", "s1", "s2")

    def __init__(self, T2: float, T: float, Kt: float, B: float, discretisation: str = "tustin"):
        if not (T2 > 0.0 and T > 0.0 and math.isfinite(T2) and math.isfinite(T)):
            raise ValueError(f"observer needs T2 > 0 and T > 0, got T2={T2!r}, T={T!r}")
        if discretisation not in DISCRETISATIONS:
            raise ValueError(f"observer discretisation {discretisation!r} is not one of {DISCRETISATIONS}")
        self.T2, self.T, self.Kt, self.B = T2, T, Kt, B
        self.a = 1.0 / T2
        self.discretisation = discretisation
        if discretisation == "tustin":
            beta, gamma = lag_coefficients(T2, T)
            # y_k = gamma x_k + s;  s <- beta y_k + gamma x_k
            self._beta, self._g_now, self._g_prev = beta, gamma, gamma
        else:
            beta = math.exp(-T / T2)
            # y_k = s;  s <- beta y_k + (1 - beta) x_k
            self._beta, self._g_now, self._g_prev = beta, 0.0, 1.0 - beta
        self.reset()

    def reset(self, i: float = 0.0, w: float = 0.0) -> None:
        """Steady state for current ``i`` [A] and speed ``w`` [rad/s] held constant."""
        x1 = self.Kt * i - self.B * w
        # steady state y = x: s = y - g_now x
        self.s1 = x1 - self._g_now * x1
        self.s2 = w - self._g_now * w

    def filtered(self, i: float, w: float) -> tuple[float, float]:
        """``(q1, q2)`` at the current sample: ``q1 = Q[Kt i - B w]`` [N m], ``q2 = Q[w]`` [rad/s].

        The filtered acceleration is ``Q s w = a (w - q2)`` [rad/s^2]. Does not change the state.
        """
        return self._g_now * (self.Kt * i - self.B * w) + self.s1, self._g_now * w + self.s2

    def output(self, i: float, w: float, J_hat: float) -> float:
        """Disturbance estimate ``tau_f_hat`` [N m] from current ``i`` [A], ``w`` [rad/s] and ``J_hat`` [kg m^2].

        Does not change the state.
        """
        q1, q2 = self.filtered(i, w)
        return q1 - J_hat * self.a * (w - q2)

    def update(self, i: float, w: float) -> None:
        """Advance one sample with the current inputs ``i`` [A], ``w`` [rad/s]."""
        q1, q2 = self.filtered(i, w)
        self.advance(i, w, q1, q2)

    def advance(self, i: float, w: float, q1: float, q2: float) -> None:
        """Advance one sample given the current inputs and their :meth:`filtered` values (saves recomputing)."""
        beta, g_prev = self._beta, self._g_prev
        self.s1 = beta * q1 + g_prev * (self.Kt * i - self.B * w)
        self.s2 = beta * q2 + g_prev * w
