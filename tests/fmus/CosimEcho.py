"""Test FMU CosimEcho (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

One parameter and one input of each type combined into outputs of the same type:
r + ri -> r_out (Real), i + ii -> i_out (Integer), b xor bi -> b_out (Boolean), s -> s_len, s_out.
"""

from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real, Integer, Boolean, String


class CosimEcho(Fmi2Slave):
    """Parameters and inputs of every type combined into outputs of the same type."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.r = 0.5
        self.i = 2
        self.b = False
        self.s = "abc"
        self.ri = 0.0
        self.ii = 0
        self.bi = False
        for name, cls in (("r", Real), ("i", Integer), ("b", Boolean), ("s", String)):
            self.register_variable(cls(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("ri", causality=Fmi2Causality.input))
        for name, cls in (("ii", Integer), ("bi", Boolean)):
            self.register_variable(cls(name, causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("r_out", causality=Fmi2Causality.output, getter=lambda: self.r + self.ri))
        self.register_variable(Integer("i_out", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                   getter=lambda: self.i + self.ii))
        self.register_variable(Boolean("b_out", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                   getter=lambda: self.b != self.bi))
        self.register_variable(Integer("s_len", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                   getter=lambda: len(self.s)))
        self.register_variable(String("s_out", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                   getter=lambda: self.s))

    def do_step(self, current_time, step_size):
        return True
