"""Test FMU CosimGain (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

Direct feedthrough: y = k*u, computed by a getter from the current input (tunable k).
"""

from pythonfmu import Real

from cosim_slave import CosimSlave


class CosimGain(CosimSlave):
    """y = k*u with direct feedthrough."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare(Real, "parameter", "tunable", k=1.0)
        self.declare(Real, "input", u=0.0)
        self.declare(Real, "output", y=lambda: self.k * self.u)

    def do_step(self, current_time, step_size):
        return True
