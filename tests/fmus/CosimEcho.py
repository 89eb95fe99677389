"""Test FMU CosimEcho (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

One parameter and one input of each type combined into outputs of the same type:
r + ri -> r_out (Real), i + ii -> i_out (Integer), b xor bi -> b_out (Boolean), s -> s_len
(Integer, its length) and s_out (String).
"""

from pythonfmu import Boolean, Integer, Real, String

from cosim_slave import CosimSlave


class CosimEcho(CosimSlave):
    """Parameters and inputs of every type combined into outputs of the same type."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare(Real, "parameter", "tunable", r=0.5)
        self.declare(Integer, "parameter", "tunable", i=2)
        self.declare(Boolean, "parameter", "tunable", b=False)
        self.declare(String, "parameter", "tunable", s="abc")
        self.declare(Real, "input", ri=0.0)
        self.declare(Integer, "input", "discrete", ii=0)
        self.declare(Boolean, "input", "discrete", bi=False)
        self.declare(Real, "output", r_out=lambda: self.r + self.ri)
        self.declare(Integer, "output", "discrete", i_out=lambda: self.i + self.ii)
        self.declare(Boolean, "output", "discrete", b_out=lambda: self.b != self.bi)
        self.declare(Integer, "output", "discrete", s_len=lambda: len(self.s))
        self.declare(String, "output", "discrete", s_out=lambda: self.s)

    def do_step(self, current_time, step_size):
        return True
