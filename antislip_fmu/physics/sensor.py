"""Measured wheel speed ``w_meas``: Gaussian observation noise and optional encoder quantisation.

Noise
    The paper gives the observation noise of the motor speed as a variance ``sigma^2 = 1e-6`` of the
    speed *signal* in V^2; the experiment set converts speed to volts with ``S_v = 3.183e-2 V s/rad``.
    So the noise on the angular velocity has ``sigma_w = sqrt(noise_variance) / S_v`` [rad/s]
    (0.0314 rad/s with the paper's values). One independent sample is drawn at every measurement,
    from a generator seeded by ``noise_seed``: the sequence is reproducible and private to each
    sensor (instances never share random state).

Encoder
    With ``encoder_ppr > 0`` the speed is what a pulse counter measures over the last sampling
    interval h: ``(n(t) - n(t - h)) 2 pi / (ppr h)`` with ``n = floor(theta ppr / (2 pi))``. The paper's
    experiment set has 2000 pulse/rev, a resolution of 3.14 rad/s at h = 1 ms.
"""

from __future__ import annotations

import math
import random
from typing import NamedTuple


class SensorCheckpoint(NamedTuple):
    """The sensor's memory at one instant, for :meth:`SpeedSensor.restore`."""

    random_state: object  #: the noise generator's state (None without noise)
    count: int | None  #: the last encoder count [pulses] (None before the first measurement or without encoder)


class SpeedSensor:
    """Wheel-speed sensor with seeded Gaussian noise and optional encoder quantisation.

    Args:
        params: an object with ``noise_enabled``, ``noise_variance`` [V^2], ``S_v`` [V s/rad],
            ``noise_seed`` and ``encoder_ppr`` [pulse/rev] (a :class:`PlantParameters`).
    """

    def __init__(self, params):
        self._random = random.Random(int(params.noise_seed))
        self._count = None
        self.configure(params)

    def configure(self, params) -> None:
        """Take over changed noise level or encoder resolution (the random sequence continues)."""
        self.sigma = math.sqrt(params.noise_variance) / params.S_v if params.noise_enabled else 0.0
        self.ppr = int(params.encoder_ppr)

    def checkpoint(self) -> SensorCheckpoint:
        """The sensor's memory for :meth:`restore`."""
        return SensorCheckpoint(self._random.getstate() if self.sigma > 0.0 else None, self._count)

    def restore(self, checkpoint: SensorCheckpoint) -> None:
        """Return to the memory of a :meth:`checkpoint`: the same noise samples and counts follow."""
        self._count = checkpoint.count
        if checkpoint.random_state is not None:
            self._random.setstate(checkpoint.random_state)

    def measure(self, w: float, theta: float, h: float | None) -> float:
        """Measured angular velocity [rad/s] for true speed ``w`` [rad/s] and wheel angle ``theta`` [rad].

        ``h`` [s] is the time since the previous measurement (``None`` for the first one, where an
        encoder has no count to difference yet and reports ``w``).
        """
        measured = w
        if self.ppr > 0:
            count = math.floor(theta * self.ppr / (2.0 * math.pi))
            if h is not None and self._count is not None:
                measured = (count - self._count) * 2.0 * math.pi / (self.ppr * h)
            self._count = count
        if self.sigma > 0.0:
            measured += self._random.gauss(0.0, self.sigma)
        return measured
