"""Test FMU CosimFailing (FMI 2.0 Co-Simulation, built like the project's FMUs by the test session).

y = u; at the first step starting at or after the fixed parameter t_fail [s] it logs an error and,
with mode = 0, raises a RuntimeError (the native layer returns fmi2Error), with mode = 1, returns
False (fmi2Discard, the model asks to end the simulation), with mode = 2, raises a MemoryError (the
interpreter is in trouble: fmi2Fatal).
"""

from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real, Integer
from pythonfmu.enums import Fmi2Status


class CosimFailing(Fmi2Slave):
    """y = u; fails in the first step that starts at or after t_fail."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.t_fail, self.mode, self.u = 1e300, 0, 0.0  # fails never, by raising, at t = 0 s held input
        fixed = {"causality": Fmi2Causality.parameter, "variability": Fmi2Variability.fixed}
        for variable in (Real("t_fail", **fixed), Integer("mode", **fixed), Real("u", causality=Fmi2Causality.input),
                         Real("y", causality=Fmi2Causality.output, getter=lambda: self.u)):
            self.register_variable(variable)

    def do_step(self, current_time, step_size):
        if current_time + 0.5 * step_size >= self.t_fail:
            self.log(f"CosimFailing: t_fail={self.t_fail!r} reached at t={current_time!r}", Fmi2Status.error)
            if self.mode == 1:
                return False
            if self.mode == 2:
                raise MemoryError(f"CosimFailing ran out of memory deliberately at t={current_time!r}")
            raise RuntimeError(f"CosimFailing failed deliberately at t={current_time!r}")
        return True
