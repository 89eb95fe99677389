"""Wheel-speed observer for a coarse speed measurement (an encoder): angle, speed and load torque.

An encoder of ``ppr`` pulses per revolution, read every T, reports the mean speed over the last
period, ``(n_k - n_{k-1}) 2 pi / (ppr T)``: at 2000 pulse/rev and 1 ms one count is 3.1 rad/s, more
than the slip velocity at the friction peak of a slow vehicle. The *sum* of these readings times T is
the counted angle ``theta_q`` itself, exact to one count (3.1e-3 rad). The observer follows that angle
with the wheel's own equation, driven by the measured current::

    theta' = w,     J w' = K_t i - B w - tau,     tau' = 0       (tau: tyre torque + Coulomb friction)

corrected every sample by the angle error ``e = theta_q - theta_hat`` with gains that place the three
error poles at ``-omega`` (continuous gains ``3 omega``, ``3 omega^2``, ``-J omega^3``, times T).
The speed estimate then responds to the current at once (no lag from differencing or averaging)
and to the measurement with the bandwidth ``omega``. With the paper's noisy speed signal the summed
angle carries the noise only as a slow random walk, so the observer works there too.

Sampled-data semantics as in the controller: :meth:`estimate` gives this sample's speed from the
measurement without changing the state; :meth:`advance` applies the correction and predicts the next
sample with this sample's current.
"""

from __future__ import annotations


class WheelSpeedObserver:
    """Angle/speed/load-torque observer of the wheel.

    Args:
        omega: observer bandwidth, the triple error pole [rad/s].
        T: sampling period [s].
        J: wheel inertia [kg m^2]; B: viscous friction [N m s/rad]; Kt: torque constant [N m/A].
        w0: initial wheel speed [rad/s].
    """

    def __init__(self, omega: float, T: float, J: float, B: float, Kt: float, w0: float = 0.0):
        self.T, self.J, self.B, self.Kt = T, J, B, Kt
        self.g_theta = 3.0 * omega * T
        self.g_w = 3.0 * omega ** 2 * T
        self.g_tau = -J * omega ** 3 * T
        self.theta_q = 0.0  # counted angle up to the previous sample [rad]
        self.theta = 0.0  # predicted angle of this sample [rad]
        self.w = w0  # predicted speed of this sample [rad/s]
        self.tau = 0.0  # load torque estimate [N m]

    def _corrected(self, w_meas: float) -> tuple[float, float, float, float]:
        """(counted angle, angle, speed, torque) corrected with this sample's measurement [rad, rad/s, N m]."""
        theta_q = self.theta_q + self.T * w_meas
        error = theta_q - self.theta
        return theta_q, self.theta + self.g_theta * error, self.w + self.g_w * error, self.tau + self.g_tau * error

    def estimate(self, w_meas: float) -> float:
        """Speed estimate [rad/s] of this sample from the measured speed ``w_meas`` [rad/s]; no state change."""
        return self._corrected(w_meas)[2]

    def advance(self, w_meas: float, i: float) -> None:
        """Correct with ``w_meas`` [rad/s] and predict the next sample with the current ``i`` [A]."""
        theta_q, theta, w, tau = self._corrected(w_meas)
        T = self.T
        acceleration = (self.Kt * i - self.B * w - tau) / self.J
        self.theta_q = theta_q
        self.theta = theta + T * w + 0.5 * T * T * acceleration
        self.w = w + T * acceleration
        self.tau = tau
