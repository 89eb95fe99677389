"""Test FMU CosimIntegrator (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

No feedthrough: dx/dt = u, exact for piecewise-constant u (x <- x + h*u per step); fixed x0.
"""

from pythonfmu import Real

from cosim_slave import CosimSlave


class CosimIntegrator(CosimSlave):
    """dx/dt = u, exact for piecewise-constant u; no feedthrough."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare(Real, "parameter", "fixed", x0=0.0)
        self.declare(Real, "input", u=0.0)
        self.declare(Real, "output", x=0.0)

    def enter_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        self.x = self.x + step_size * self.u
        return True
