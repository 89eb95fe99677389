"""Test FMU CosimSource (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

y = a0 + a1*t (t the FMU's own time: the start time, then ``currentCommunicationPoint + h`` of the
last step), a step counter ``count``, its parity ``even`` and the last communication point
``t_last``; no inputs. Parameters a0 [1], a1 [1/s] are tunable.
"""

from pythonfmu import Boolean, Integer, Real

from cosim_slave import CosimSlave


class CosimSource(CosimSlave):
    """y = a0 + a1*t, a step counter, its parity and the last communication point; no inputs."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.t = 0.0
        self.declare(Real, "parameter", "tunable", a0=1.0, a1=1.0)
        self.declare(Real, "output", y=lambda: self.a0 + self.a1 * self.t)
        self.declare(Integer, "output", "discrete", count=0)
        self.declare(Boolean, "output", "discrete", even=lambda: self.count % 2 == 0)
        self.declare(Real, "output", t_last=0.0)

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t = start_time
        self.t_last = start_time

    def do_step(self, current_time, step_size):
        self.t_last = current_time
        self.t = current_time + step_size
        self.count += 1
        return True
