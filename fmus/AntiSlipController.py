"""AntiSlipController: FMI 2.0 Co-Simulation adapter of :class:`antislip_fmu.control.AntiSlipController`.

Thin by design: it registers the controller's parameters, its inputs ``i``, ``w``, ``u_r`` and its
outputs, and calls the controller. Build with ``antislip build`` (which also writes units and the
model structure: ``u`` and the observer-based outputs depend directly on the inputs).

Sampled-data semantics: the output getters compute the outputs lazily from the inputs currently set
(the controller's ``output()``, cached until an input changes or a step is taken); ``do_step`` advances
the controller by one sampling period with those inputs (``update()``). The communication step should
equal the sampling period ``T``; an integer multiple n T runs n samples with the inputs held.
"""

import math

from pythonfmu import DefaultExperiment, Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real

from antislip_fmu import __version__
from antislip_fmu.control import AntiSlipController as Controller
from antislip_fmu.control import ControllerParameters
from antislip_fmu.control.controller import OUTPUTS
from antislip_fmu.fmi_support import AdapterVariables, fmu_adapter

#: FMI type of each Python type of the controller's outputs.
FMI_TYPES = {float: Real, bool: Boolean, int: Integer}

#: The inputs: (name, unit, description, start value).
INPUTS = (
    ("i", "A", "measured armature current (current detector)", 0.0),
    ("w", "rad/s", "measured wheel angular velocity (encoder)", 0.0),
    ("u_r", "V", "voltage command", 0.3),
)


@fmu_adapter
class AntiSlipController(Fmi2Slave):
    """Adaptive anti-slip controller: disturbance observer, speed estimator, feedback, RLS."""

    author = "antislip-fmu"
    description = ("Adaptive anti-slip controller of Ratiroch-Anant et al. (2006): observer, RLS, feedback. "
                   "Discrete-time at T: the tolerance of fmi2SetupExperiment does not apply")
    version = __version__
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=1e-3)  # = example input

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.ctrl = Controller(ControllerParameters())
        self.inputs = {name: start for name, _u, _d, start in INPUTS}
        self._out = None  # outputs of the current inputs and state; None when they must be recomputed
        self._initialised = False
        self.variables = AdapterVariables(self)
        self.variables.parameters(ControllerParameters, lambda name: getattr(self.ctrl.params, name),
                                  self._set_parameter)
        for name, unit, text, _start in INPUTS:
            self.variables.real_input(name, unit, text, lambda n=name: self.inputs[n],
                                      lambda value, n=name: self._set_input(n, value))
        for name, python_type, unit, text, depends in OUTPUTS:
            if python_type is float:
                get = lambda n=name: getattr(self._outputs(), n)  # noqa: E731 - one getter per output
            else:
                get = lambda n=name, t=python_type: t(getattr(self._outputs(), n))  # noqa: E731
            self.variables.output(name, unit, text, get, depends_on=depends, kind=FMI_TYPES[python_type])

    def _set_parameter(self, name, value) -> None:
        # during initialisation values are staged (checked one by one) and applied together at its end;
        # afterwards only tunable parameters can change, checked against the whole set
        self.ctrl.set_parameter(name, value, apply=self._initialised)
        self._out = None

    def _set_input(self, name: str, value: float) -> None:
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"controller input {name} = {value!r} must be finite")
        self.inputs[name] = value
        self._out = None

    def _outputs(self):
        """Controller outputs for the inputs currently set (computed once per step and input set)."""
        if self._out is None:
            self._out = self.ctrl.output(self.inputs["i"], self.inputs["w"], self.inputs["u_r"])
        return self._out

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        # sampled at T without numerical integration: a host's tolerance has nothing to act on
        self._initialised = False  # parameters set from here to the end of initialisation are staged

    def exit_initialization_mode(self):
        self.ctrl.apply_parameters()  # validates the whole set: an invalid one is an FMI error
        self._out = None
        self._initialised = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        n = self.ctrl.params.samples_per_step(step_size)
        i, w, u_r = self.inputs["i"], self.inputs["w"], self.inputs["u_r"]
        for _ in range(n):  # n samples per step: the inputs are held over the step
            self.ctrl.update(i, w, u_r)
        self._out = None
        return True
