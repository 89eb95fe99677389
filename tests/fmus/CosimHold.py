"""Test FMU CosimHold (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

A discrete Real input ``u`` (variability ``discrete``: piecewise constant between communication
points) passed through to the output ``y = u`` (direct feedthrough). A master must hold such an
input's table values, not interpolate them.
"""

from pythonfmu import Real

from cosim_slave import CosimSlave


class CosimHold(CosimSlave):
    """y = u for a discrete Real input u."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare(Real, "input", "discrete", u=0.0)
        self.declare(Real, "output", "discrete", y=lambda: self.u)

    def do_step(self, current_time, step_size):
        return True
