"""Tiny pythonfmu FMUs with known behaviour, for the master's tests and benchmarks.

:func:`build_test_fmus` writes one slave script per FMU and builds it with
``pythonfmu.builder.FmuBuilder.build_FMU``. The FMUs (model names ``Cosim<Name>``):

``Source``      no input; parameters ``a0`` [1], ``a1`` [1/s] (tunable); outputs ``y = a0 + a1*t``
                (Real, t the FMU's own time: start time, then ``currentCommunicationPoint + h`` of
                the last step), ``count`` (Integer, number of steps done), ``even`` (Boolean,
                ``count`` is even) and ``t_last`` (Real [s], the ``currentCommunicationPoint`` of
                the last ``doStep``, start time before the first).
``Gain``        direct feedthrough: input ``u``, tunable parameter ``k``, output ``y = k*u``
                computed by a getter from the current input (so ``y`` changes as soon as ``u`` is set).
``Integrator``  no feedthrough: input ``u``, fixed parameter ``x0``, output ``x`` with ``dx/dt = u``
                integrated exactly for piecewise-constant ``u``: ``x <- x + h*u`` per step.
``Failing``     input ``u``, output ``y = u``; at the first step starting at or after the fixed
                parameter ``t_fail`` [s] it logs an error message and, with ``mode = 0``, raises
                (pythonfmu returns fmi2Fatal) or, with ``mode = 1``, returns False (fmi2Discard).
``Echo``        one parameter and one input of each type: ``r`` + ``ri`` -> ``r_out`` (Real),
                ``i`` + ``ii`` -> ``i_out`` (Integer), ``b`` xor ``bi`` -> ``b_out`` (Boolean),
                ``s`` -> ``s_len`` (Integer, its length) and ``s_out`` (String).

These FMUs need the Python interpreter that runs them to have ``pythonfmu`` importable (they run
in-process when loaded by fmpy from Python).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

__all__ = ["SOURCES", "build_test_fmus"]

_HEADER = (
    "from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real, Integer, Boolean, String\n"
    "from pythonfmu.enums import Fmi2Status\n"
)

SOURCES: dict[str, str] = {
    "Source": '''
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
''',
    "Gain": '''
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
''',
    "Integrator": '''
class CosimIntegrator(Fmi2Slave):
    """dx/dt = u, exact for piecewise-constant u; no feedthrough."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0 = 0.0
        self.u = 0.0
        self.x = 0.0
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))

    def enter_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        self.x = self.x + step_size * self.u
        return True
''',
    "Failing": '''
class CosimFailing(Fmi2Slave):
    """y = u; fails in the first step that starts at or after t_fail."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.t_fail = 1e300
        self.mode = 0
        self.u = 0.0
        self.register_variable(Real("t_fail", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output, getter=lambda: self.u))

    def do_step(self, current_time, step_size):
        if current_time + 0.5 * step_size >= self.t_fail:
            self.log(f"CosimFailing: t_fail={self.t_fail!r} reached at t={current_time!r}", Fmi2Status.error)
            if self.mode == 1:
                return False
            raise RuntimeError(f"CosimFailing failed deliberately at t={current_time!r}")
        return True
''',
    "Echo": '''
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
''',
}


def build_test_fmus(dest: str | Path, names: tuple[str, ...] | None = None) -> dict[str, Path]:
    """Build the test FMUs into ``dest`` (skipping those already there).

    Parameters:
        dest: output folder; the slave scripts go to ``dest/src``.
        names: which of :data:`SOURCES` to build (default: all).

    Returns:
        the path of each built ``.fmu`` file by short name (``"Gain"`` -> ``dest/CosimGain.fmu``).
    """
    from pythonfmu.builder import FmuBuilder

    dest = Path(dest)
    src = dest / "src"
    src.mkdir(parents=True, exist_ok=True)
    built: dict[str, Path] = {}
    for name in names or tuple(SOURCES):
        target = dest / f"Cosim{name}.fmu"
        if not target.exists():
            script = src / f"cosim_testfmu_{name.lower()}.py"
            script.write_text(_HEADER + textwrap.dedent(SOURCES[name]))
            FmuBuilder.build_FMU(script, dest=target)
        built[name] = target
    return built
