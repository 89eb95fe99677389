"""Test FMU CosimIntegrator (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

No feedthrough: dx/dt = u, exact for piecewise-constant u (x <- x + h*u per step); fixed x0.
"""

from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class CosimIntegrator(Fmi2Slave):
    """dx/dt = u, exact for piecewise-constant u; no feedthrough."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0 = self.u = self.x = 0.0
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        for name, causality in (("u", Fmi2Causality.input), ("x", Fmi2Causality.output)):
            self.register_variable(Real(name, causality=causality))

    def enter_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        self.x = self.x + step_size * self.u
        return True
