"""Hostile values through the FMUs: every value an FMU accepts gives bounded work and finite outputs.

Measured before (issue "Reliable under threads, hostile values and hostile files"): the plant's
``max_substep`` 1e-8 made one 1 ms step take 2.95 s (1.1 s on this machine) and 1e-10 never returned;
a communication step of 1e300 never returned in either FMU; +-1e308 and 5e-324 in Real parameters and
inputs were accepted with fmi2OK and gave NaN/Inf outputs, the controller's command ``u`` included;
backwards, jumping and NaN communication points were accepted (the last successful time went back).

Every test uses the hostile value as a real input of the FMUs built from this checkout, through FMPy
in this process (:mod:`fmu_helpers`) and through a C host (``tests/native/hostile_host.c``, under a
timeout). In this process every FMI call runs under a watchdog (:mod:`watchdog`): the models' Python
code runs in this interpreter, so the alarm interrupts a step that would not return and the test
fails instead of hanging.

The checks themselves live in the models and are tested there: ``test_plant_blocks.py`` (bounds of
``max_substep`` and ``u``, the integrator's budget of internal steps, finite state and outputs),
``test_control_controller.py`` (inputs, finite outputs and state), ``test_control_sampling.py`` (the
longest step); the communication points are the FMU layer's (``fmi2DoStep`` in
``antislip_fmu/native/fmi2_layer.c``).
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime

from antislip_fmu.control.controller import INPUTS as CONTROLLER_INPUTS
from antislip_fmu.control.parameters import ControllerParameters
from antislip_fmu.declarations import Range, describe
from antislip_fmu.physics.plant import PLANT_INPUT, PlantParameters
from antislip_fmu.timegrid import MAX_COMMUNICATION_STEP, TIME_TOLERANCE
import watchdog
from fmu_helpers import logged_fmu
from native_hosts import BARE_ENV, ExtractedFMU, compile_test_host

MODELS = ("AntiSlipPlant", "AntiSlipController")
H = 1e-3
#: The hostile values of the issue, in every Real parameter.
HOSTILE = (1e308, -1e308, 5e-324, -5e-324)
#: The longest any single FMI call may take here [s]. The longest measured: a 1 s step of the plant at
#: its default max_substep 0.01 s, a 1 ms step at max_substep = 1 us 0.02 s, any call of the parameter
#: battery 0.03 s.
CALL_SECONDS = 2.0
#: What a refusal or a failed step must say: a ParameterError (its message names the parameters), the
#: input refused with its value, the state or output that is not finite, the state the integration
#: cannot resolve, or its limit of steps.
CLEAR = re.compile(r"ParameterError: .*parameters? \w+|input \w+ = | (state|output) [\w ]+(\(.*\) )?is not finite"
                   r"|the error estimate of \w+|more than \d+ internal steps")


@contextmanager
def within(seconds: float = CALL_SECONDS):
    """:func:`watchdog.within` with the longest time of one FMI call here."""
    with watchdog.within(seconds):
        yield


def _failed(fmu, call) -> str:
    """Make ``call()`` (an FMI call that must fail) and return the first line of the FMU's message."""
    before = len(fmu.messages)
    with within(), pytest.raises(FMICallException):
        call()
    assert len(fmu.messages) > before, "no message for the error"
    return fmu.messages[-1].splitlines()[0]


def _real_outputs(fmu) -> list[str]:
    return [v.name for v in fmu.model_description.modelVariables if v.causality == "output" and v.type == "Real"]


def _assert_finite(fmu) -> None:
    names = _real_outputs(fmu)
    with within():
        values = fmu.get(*names)
    bad = {n: x for n, x in zip(names, values) if not math.isfinite(x)}
    assert not bad, bad


def _last_time(fmu) -> float:
    return fmu.fmu.getRealStatus(fmi2LastSuccessfulTime)


# -- max_substep ---------------------------------------------------------------------------------
@pytest.mark.parametrize("value", [1e-12, 1e-10, 1e-8, 9.99e-7, 5e-324, 1.0 + 1e-12, 1e308])
def test_max_substep_outside_1_us_to_1_s_is_refused_when_set(plant_fmu, value):
    """Set during initialisation and as a tunable parameter between steps: refused with the bounds
    and the unit, nothing changed (the next steps equal an instance that was never asked)."""
    with logged_fmu(plant_fmu) as fmu, logged_fmu(plant_fmu, "untouched") as untouched:
        untouched.initialize()
        fmu.fmu.setupExperiment(startTime=0.0)
        fmu.fmu.enterInitializationMode()
        message = _failed(fmu, lambda: fmu.set("max_substep", value))
        assert f"plant parameter max_substep = {value!r} must lie in [1e-06, 1] s" in message
        fmu.fmu.exitInitializationMode()
        for k in range(3):
            with within():
                fmu.fmu.doStep(k * H, H)
                untouched.fmu.doStep(k * H, H)
            message = _failed(fmu, lambda: fmu.set("max_substep", value))
            assert "must lie in [1e-06, 1] s" in message
        assert fmu.get("max_substep") == [1e-3]
        assert fmu.get(*_real_outputs(fmu)) == untouched.get(*_real_outputs(fmu))


@pytest.mark.slow
def test_the_bounds_of_max_substep_are_accepted_and_keep_a_step_short(plant_fmu):
    """1 us (the smallest): a 1 ms step is 1000 internal steps, 0.02 s measured (1e-8 took 1.1 s
    before, 1e-10 never returned); 1 s: the default run's first step. Outputs finite."""
    for value in (1e-6, 1.0):
        with logged_fmu(plant_fmu) as fmu:
            fmu.initialize({"max_substep": value})
            started = time.perf_counter()
            with within():
                fmu.fmu.doStep(0.0, H)
            assert time.perf_counter() - started < 1.0
            _assert_finite(fmu)


# -- the longest communication step --------------------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("step", [1e300, math.inf, math.nextafter(MAX_COMMUNICATION_STEP, 2.0), 1.5])
def test_a_step_longer_than_1_s_is_refused_at_once(built_fmus, model, step):
    """Both FMUs refuse it before any work (1e300 never returned before); the last successful time
    stays where it was."""
    with logged_fmu(built_fmus[model]) as fmu:
        fmu.initialize()
        started = time.perf_counter()
        message = _failed(fmu, lambda: fmu.fmu.doStep(0.0, step))
        assert time.perf_counter() - started < 0.5
        assert f"a communication step must be > 0 s and at most 1 s, got {step!r} s" in message
        assert _last_time(fmu) == 0.0


@pytest.mark.parametrize("model", MODELS)
def test_a_step_of_1_s_is_accepted_with_finite_outputs(built_fmus, model):
    with logged_fmu(built_fmus[model]) as fmu:
        fmu.initialize()
        with within():
            fmu.fmu.doStep(0.0, MAX_COMMUNICATION_STEP)
        _assert_finite(fmu)
        assert _last_time(fmu) == MAX_COMMUNICATION_STEP


# -- inputs --------------------------------------------------------------------------------------
#: (model, input, its bounds): the declarations the FMUs are built from.
INPUT_BOUNDS = [("AntiSlipPlant", PLANT_INPUT[0], PLANT_INPUT[3])] + [
    ("AntiSlipController", name, bounds) for name, _unit, _text, bounds in CONTROLLER_INPUTS]


@pytest.mark.parametrize("model,name,bounds", INPUT_BOUNDS)
@pytest.mark.parametrize("value", [1e308, -1e308, math.nan, -math.inf, "above", "below"])
def test_an_input_beyond_its_bounds_is_refused_when_set(built_fmus, model, name, bounds, value):
    """Refused by fmi2SetReal with the input named (before, 1e308 was accepted and gave NaN or Inf
    outputs, the controller's u included); the input keeps its value and the FMU steps on."""
    value = {"above": math.nextafter(bounds.high, math.inf), "below": math.nextafter(bounds.low, -math.inf)}.get(
        value, value)
    with logged_fmu(built_fmus[model]) as fmu:
        fmu.initialize()
        before = fmu.get(name)
        message = _failed(fmu, lambda: fmu.set(name, value))
        assert f"input {name} = {value!r} " in message and f"must be finite and in {bounds}" in message
        assert fmu.get(name) == before
        with within():
            fmu.fmu.doStep(0.0, H)
        _assert_finite(fmu)


@pytest.mark.parametrize("model,name,bounds", INPUT_BOUNDS)
@pytest.mark.slow
def test_an_input_on_its_bounds_is_accepted(built_fmus, model, name, bounds):
    for value in (bounds.low, bounds.high):
        with logged_fmu(built_fmus[model]) as fmu:
            fmu.initialize()
            fmu.set(name, value)
            with within():
                fmu.fmu.doStep(0.0, H)
            assert fmu.get(name) == [value]


# -- every Real parameter at +-1e308 and +-5e-324, in closed loop ----------------------------------
def _real_parameters(fmu) -> list[str]:
    return [v.name for v in fmu.model_description.modelVariables if v.causality == "parameter" and v.type == "Real"]


def _closed_loop_case(plant, controller, hostile, name, value, steps):
    """One run of the pair (Gauss-Seidel, plant first, u_r = 0.3 V) with ``name = value`` set on
    ``hostile`` (one of the two) during initialisation. Returns ``("ok", None)`` after ``steps``
    steps with every output finite, or (where, first line of the message) at the first FMI error.
    Every call runs under the watchdog; every output read is checked finite."""
    for fmu in (plant, controller):
        fmu.fmu.reset()
        fmu.fmu.setupExperiment(startTime=0.0)
        fmu.fmu.enterInitializationMode()

    def attempt(fmu, where, call):
        before = len(fmu.messages)
        try:
            with within():
                return call()
        except FMICallException:
            assert len(fmu.messages) > before, f"{where}: an error without a message"
            raise _Failed(where, fmu.messages[-1].splitlines()[0]) from None

    try:
        attempt(hostile, "set", lambda: hostile.set(name, value))
        for fmu in (plant, controller):
            attempt(fmu, "initialisation", fmu.fmu.exitInitializationMode)
        plant_outputs, controller_outputs = _real_outputs(plant), _real_outputs(controller)
        for k in range(steps):
            measured = dict(zip(plant_outputs, attempt(plant, "run", lambda: plant.get(*plant_outputs))))
            attempt(controller, "run", lambda: controller.set("i", measured["i"]))
            attempt(controller, "run", lambda: controller.set("w", measured["w_meas"]))
            commanded = dict(zip(controller_outputs, attempt(controller, "run",
                                                             lambda: controller.get(*controller_outputs))))
            for values in (measured, commanded):
                bad = {n: x for n, x in values.items() if not math.isfinite(x)}
                assert not bad, f"{name} = {value!r}: fmi2OK with outputs that are not finite: {bad}"
            attempt(plant, "run", lambda: plant.set("u", commanded["u"]))
            attempt(plant, "run", lambda: plant.fmu.doStep(k * H, H))
            attempt(controller, "run", lambda: controller.fmu.doStep(k * H, H))
    except _Failed as failed:
        return failed.where, failed.message
    return "ok", None


class _Failed(Exception):
    def __init__(self, where: str, message: str):
        super().__init__(message)
        self.where, self.message = where, message


@pytest.mark.slow
def test_hostile_values_in_every_real_parameter_are_refused_or_end_the_run_with_a_clear_error(built_fmus):
    """Every Real parameter of both FMUs at +-1e308 and +-5e-324, in a closed loop of 60 steps of
    1 ms: each value is refused when set or at the end of initialisation, or the run goes on with
    finite outputs, or a step or a read fails with a message naming the state or output that is not
    finite; no FMI call takes more than CALL_SECONDS. The run covers each of these ends."""
    outcomes = {}
    with logged_fmu(built_fmus["AntiSlipPlant"], "plant") as plant, \
            logged_fmu(built_fmus["AntiSlipController"], "controller") as controller:
        for hostile in (plant, controller):
            for name in _real_parameters(hostile):
                for value in HOSTILE:
                    where, message = _closed_loop_case(plant, controller, hostile, name, value, steps=60)
                    outcomes[hostile.model_description.modelName, name, value] = where, message
                    if message is not None:
                        assert CLEAR.search(message), f"{name} = {value!r}: unclear error at {where}: {message}"
    ends = {where for where, _message in outcomes.values()}
    assert ends == {"set", "initialisation", "run", "ok"}, ends
    # the command u itself: a radius of 5e-324 m is positive, yet u is NaN after a few samples
    where, message = outcomes["AntiSlipController", "r", 5e-324]
    assert where == "run" and "controller output u is not finite (nan)" in message
    where, message = outcomes["AntiSlipController", "r", 1e308]  # the initial state overflows
    assert where == "initialisation" and "controller state theta1_noslip is not finite (inf)" in message
    where, message = outcomes["AntiSlipPlant", "L", 5e-324]  # the integration cannot resolve it
    assert where == "run" and re.search(r"the error estimate of e_i(, \w+)* is not finite", message)
    where, message = outcomes["AntiSlipPlant", "S_v", 5e-324]  # w_meas infinite
    assert where == "initialisation" and "plant output w_meas is not finite (inf)" in message
    assert outcomes["AntiSlipPlant", "max_substep", 5e-324][0] == "set"
    assert outcomes["AntiSlipController", "T", 5e-324][0] == "set"


# -- communication points ------------------------------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("point", [1e-3, 0.0, -1.0, 3e-3, 5.0, math.nan, math.inf,
                                   2e-3 + 2 * TIME_TOLERANCE * H, 2e-3 - 2 * TIME_TOLERANCE * H])
def test_a_step_that_does_not_start_at_the_last_successful_time_is_refused(built_fmus, model, point):
    """After steps to t = 2 ms: a repeated, backwards, skipping, jumping, NaN or infinite point, or one
    twice the tolerance off, is fmi2Error naming both times; the last successful time stays at 2 ms,
    and the next right step gives what an instance that was never asked gives."""
    with logged_fmu(built_fmus[model]) as fmu, logged_fmu(built_fmus[model], "untouched") as untouched:
        for instance in (fmu, untouched):
            instance.initialize()
            for k in range(2):
                with within():
                    instance.fmu.doStep(k * H, H)
        message = _failed(fmu, lambda: fmu.fmu.doStep(point, H))
        assert (f"fmi2DoStep: currentCommunicationPoint = {point:.17g} s is not the last successful time "
                f"t = {2e-3:.17g} s") in message
        assert _last_time(fmu) == 2e-3
        with within():
            fmu.fmu.doStep(2e-3, H)
            untouched.fmu.doStep(2e-3, H)
        assert fmu.get(*_real_outputs(fmu)) == untouched.get(*_real_outputs(fmu))


@pytest.mark.parametrize("model", MODELS)
def test_a_point_within_the_tolerance_and_a_later_start_time_are_accepted(built_fmus, model):
    """Half the tolerance off the last time (a host's round-off) is the last time; a run that starts
    at 0.5 s steps from there, and a first step from 0 is refused."""
    with logged_fmu(built_fmus[model]) as fmu:
        fmu.initialize()
        with within():
            fmu.fmu.doStep(0.0, H)
            fmu.fmu.doStep(H + 0.5 * TIME_TOLERANCE * H, H)
            fmu.fmu.doStep(2e-3 - 0.5 * TIME_TOLERANCE * H, H)
    with logged_fmu(built_fmus[model]) as fmu:
        fmu.fmu.setupExperiment(startTime=0.5)
        fmu.fmu.enterInitializationMode()
        fmu.fmu.exitInitializationMode()
        assert "is not the last successful time t = 0.5 s" in _failed(fmu, lambda: fmu.fmu.doStep(0.0, H))
        with within():
            fmu.fmu.doStep(0.5, H)
        assert _last_time(fmu) == 0.5 + H


def test_the_layer_compares_times_with_the_projects_time_tolerance():
    """fmi2DoStep's tolerance is written in C; it must be antislip_fmu.timegrid.TIME_TOLERANCE."""
    source = (Path(__file__).parents[1] / "antislip_fmu" / "native" / "fmi2_layer.c").read_text()
    found = re.findall(r"const double time_tolerance = ([0-9.e+-]+)", source)
    assert [float(x) for x in found] == [TIME_TOLERANCE]


# -- a C host ------------------------------------------------------------------------------------
#: (model, variable set during initialisation or None, its value, point and size of the second step,
#: expected statuses and last successful time). The first step is 0 -> 1 ms.
C_HOST_CASES = [
    ("AntiSlipPlant", "max_substep", 1e-12, 1e-3, 1e-3, {"set": 3, "init": 0, "first": 0, "second": 0}, 2e-3),
    ("AntiSlipPlant", "u", 1e308, 1e-3, 1e-3, {"set": 3, "init": 0, "first": 0, "second": 0}, 2e-3),
    ("AntiSlipController", "w", 1e308, 1e-3, 1e-3, {"set": 3, "init": 0, "first": 0, "second": 0}, 2e-3),
    ("AntiSlipController", "T", 5e-324, 1e-3, 1e-3, {"set": 3, "init": 0, "first": 0, "second": 0}, 2e-3),
    ("AntiSlipPlant", None, 0.0, 1e-3, 1e300, {"set": -1, "init": 0, "first": 0, "second": 3}, 1e-3),
    ("AntiSlipController", None, 0.0, 1e-3, 1e300, {"set": -1, "init": 0, "first": 0, "second": 3}, 1e-3),
    ("AntiSlipPlant", None, 0.0, math.nan, 1e-3, {"set": -1, "init": 0, "first": 0, "second": 3}, 1e-3),
    ("AntiSlipController", None, 0.0, 0.0, 1e-3, {"set": -1, "init": 0, "first": 0, "second": 3}, 1e-3),
]


@pytest.mark.parametrize("model,name,value,point,step,statuses,last_time", C_HOST_CASES)
def test_a_c_host_gets_errors_where_it_got_hangs_or_nan(built_fmus, tmp_path, model, name, value, point, step,
                                                        statuses, last_time):
    """A C host (no Python in its environment: the FMU's own runtime) cannot interrupt a step: each
    hostile value is an fmi2Error at once (3), and a refused value changes nothing (the steps after it
    succeed)."""
    host = compile_test_host("hostile_host", tmp_path)
    fmu = ExtractedFMU(built_fmus[model], tmp_path / "fmu")
    vr = fmu.vr[name] if name is not None else -1
    started = time.perf_counter()
    done = subprocess.run([str(host), str(fmu.library), fmu.resource_uri, fmu.guid, str(vr), repr(value),
                           repr(point), repr(step)], capture_output=True, text=True, env=BARE_ENV, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout)
    assert {key: report[key] for key in statuses} == statuses, done.stderr[-3000:]
    assert report["last_time"] == pytest.approx(last_time, rel=1e-12)
    assert time.perf_counter() - started < 60
    assert re.search(r"\|3\|logStatusError\] .*(must|is not the last successful time)", done.stderr), done.stderr


# -- the declarations reach the model description ------------------------------------------------
def test_the_bounds_are_written_into_the_model_descriptions_from_their_declarations(built_fmus):
    declared = {("AntiSlipPlant", n): m["constraint"] for n, _d, m in describe(PlantParameters)}
    declared |= {("AntiSlipController", n): m["constraint"] for n, _d, m in describe(ControllerParameters)}
    declared |= {(model, name): bounds for model, name, bounds in INPUT_BOUNDS}
    ranges = {key: bounds for key, bounds in declared.items() if isinstance(bounds, Range)}
    assert set(ranges) >= {("AntiSlipPlant", "max_substep"), ("AntiSlipController", "T"), ("AntiSlipPlant", "u"),
                           ("AntiSlipController", "w")}
    written = {}
    for model in MODELS:
        for v in read_model_description(str(built_fmus[model])).modelVariables:
            if v.min is not None or v.max is not None:
                written[model, v.name] = Range(float(v.min), float(v.max))
    assert written == ranges
    assert ranges["AntiSlipPlant", "max_substep"] == Range(1e-6, 1.0)
    assert ranges["AntiSlipController", "T"] == Range(1e-6, 1.0)
