"""Test FMU CosimFailing (FMI 2.0 Co-Simulation, built with PythonFMU by the test session).

y = u; at the first step starting at or after the fixed parameter t_fail [s] it logs an error and,
with mode = 0, raises (PythonFMU returns fmi2Fatal) or, with mode = 1, returns False (PythonFMU
returns fmi2Discard and then reports fmi2Terminated: a request to end the simulation).
"""

from pythonfmu import Integer, Real
from pythonfmu.enums import Fmi2Status

from cosim_slave import CosimSlave


class CosimFailing(CosimSlave):
    """y = u; fails in the first step that starts at or after t_fail."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare(Real, "parameter", "fixed", t_fail=1e300)
        self.declare(Integer, "parameter", "fixed", mode=0)
        self.declare(Real, "input", u=0.0)
        self.declare(Real, "output", y=lambda: self.u)

    def do_step(self, current_time, step_size):
        if current_time + 0.5 * step_size >= self.t_fail:
            self.log(f"CosimFailing: t_fail={self.t_fail!r} reached at t={current_time!r}", Fmi2Status.error)
            if self.mode == 1:
                return False
            raise RuntimeError(f"CosimFailing failed deliberately at t={current_time!r}")
        return True
