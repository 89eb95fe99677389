"""AntiSlipController: FMI 2.0 Co-Simulation adapter of :class:`antislip_fmu.control.AntiSlipController`.

Thin by design: it registers the controller's parameters, its inputs ``i``, ``w``, ``u_r`` and its
outputs, and calls the controller. Build with ``antislip build`` (which also writes units and the
model structure: ``u`` and the observer-based outputs depend directly on the inputs).

Sampled-data semantics: the inputs are the controller's own (``set_input``); the output getters read
the controller's ``outputs()``, which it computes once for the inputs set and its state (its one cache,
cleared when an input or a parameter changes or a step is taken); ``do_step`` advances the controller
by one sampling period with those inputs (``advance()``). The communication step should
equal the sampling period ``T``; an integer multiple n T runs n samples with the inputs held.
"""

from functools import partial
from operator import attrgetter

from pythonfmu import DefaultExperiment, Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real

from antislip_fmu import __version__
from antislip_fmu.control import AntiSlipController as Controller
from antislip_fmu.control import ControllerParameters
from antislip_fmu.control.controller import INPUT_NAMES, OUTPUT_NAMES, OUTPUTS
from antislip_fmu.fmi_support import AdapterVariables, fmu_adapter

#: FMI type of each Python type of the controller's outputs.
FMI_TYPES = {float: Real, bool: Boolean, int: Integer}

#: Each input of the controller (in the order of its INPUT_NAMES): (unit, description, start value).
_INPUT_DECLARATIONS = {
    "i": ("A", "measured armature current (current detector)", 0.0),
    "w": ("rad/s", "measured wheel angular velocity (encoder)", 0.0),
    "u_r": ("V", "voltage command", 0.3),
}
#: The inputs: (name, unit, description, start value).
INPUTS = tuple((name, *_INPUT_DECLARATIONS[name]) for name in INPUT_NAMES)

#: The controller's outputs as one tuple, in the order of ``OUTPUTS`` (one C-level call).
_output_values = attrgetter(*OUTPUT_NAMES)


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
        self.ctrl.set_inputs(*(start for _name, _u, _d, start in INPUTS))
        self._initialised = False
        self.variables = AdapterVariables(self)
        self.variables.parameters(ControllerParameters, lambda name: getattr(self.ctrl.params, name),
                                  self._set_parameter)
        self._step_size = self._samples = None  # last communication step [s] and its samples per step
        self._outputs = self._values_of = None  # the controller's outputs object and _values() of it
        for k, (name, unit, text, _start) in enumerate(INPUTS):
            self.variables.real_input(name, unit, text, lambda k=k: self.ctrl.inputs[k],
                                      partial(self.ctrl.set_input, name))
        for k, (name, python_type, unit, text, depends) in enumerate(OUTPUTS):
            self.variables.output(name, unit, text, partial(self._value, k), depends_on=depends,
                                  kind=FMI_TYPES[python_type])
        self.variables.snapshot(OUTPUT_NAMES + INPUT_NAMES, self._values)
        # a host setting i and w every step: one set_inputs call (which checks them) instead of two
        self.variables.input_group(INPUT_NAMES, lambda: self.ctrl.inputs, self.ctrl.set_inputs)

    def _values(self) -> tuple:
        """The outputs (in the order of ``OUTPUTS``), then the inputs: one tuple, made once per
        outputs object of the controller (which computes them once per inputs and state)."""
        outputs = self.ctrl.outputs()
        if outputs is not self._outputs:  # the old object is kept alive, so identity is unique
            self._outputs, self._values_of = outputs, _output_values(outputs) + self.ctrl.inputs
        return self._values_of

    def _value(self, k: int):
        """Entry ``k`` of :meth:`_values`."""
        return self._values()[k]

    def _set_parameter(self, name, value) -> None:
        # during initialisation values are staged (checked one by one) and applied together at its end;
        # afterwards only tunable parameters can change, checked against the whole set
        self.ctrl.set_parameter(name, value, apply=self._initialised)
        self._step_size = None  # the sampling period may have changed

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        # sampled at T without numerical integration: a host's tolerance has nothing to act on
        self._initialised = False  # parameters set from here to the end of initialisation are staged

    def exit_initialization_mode(self):
        self.ctrl.apply_parameters()  # validates the whole set: an invalid one is an FMI error
        self._initialised = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        if step_size != self._step_size:  # checked once per step size, not every step
            self._samples, self._step_size = self.ctrl.params.samples_per_step(step_size), step_size
        for _ in range(self._samples):  # n samples per step: the inputs are held over the step
            self.ctrl.advance()
        return True
