"""Test FMU CosimSource (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

y = a0 + a1*t (t the FMU's own time), a step counter ``count``, its parity ``even`` and the last
communication point ``t_last``; no inputs. Parameters a0 [1], a1 [1/s] are tunable.
"""

from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real, Integer, Boolean


class CosimSource(Fmi2Slave):
    """y = a0 + a1*t, a step counter, its parity and the last communication point; no inputs."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a0 = 1.0
        self.a1 = 1.0
        self.t = 0.0
        self.t_last = 0.0
        self.count = 0
        self.register_variable(Real("a0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("a1", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output, getter=lambda: self.a0 + self.a1 * self.t))
        self.register_variable(Integer("count", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("even", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       getter=lambda: self.count % 2 == 0))
        self.register_variable(Real("t_last", causality=Fmi2Causality.output))

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t = start_time
        self.t_last = start_time

    def do_step(self, current_time, step_size):
        self.t_last = current_time
        self.t = current_time + step_size
        self.count += 1
        return True
