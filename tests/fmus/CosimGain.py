"""Test FMU CosimGain (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

Direct feedthrough: y = k*u, computed by a getter from the current input (tunable k).
"""

from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class CosimGain(Fmi2Slave):
    """y = k*u with direct feedthrough."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.u = 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output, getter=lambda: self.k * self.u))

    def do_step(self, current_time, step_size):
        return True
