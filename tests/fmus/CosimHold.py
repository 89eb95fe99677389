"""Test FMU CosimHold (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

A discrete Real input ``u`` (variability ``discrete``: piecewise constant between communication
points) passed through to the output ``y = u`` (direct feedthrough). A master must hold such an
input's table values, not interpolate them.
"""

from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class CosimHold(Fmi2Slave):
    """y = u for a discrete Real input u."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("y", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                    getter=lambda: self.u))

    def do_step(self, current_time, step_size):
        return True
