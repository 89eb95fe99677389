"""The controller's step-grid rule (antislip_fmu.control.sampling) on the controller alone.

The reference is a plain AntiSlipController advanced by one sample per period (``advance()``), the
way the project's runs step it; every comparison is exact (the rule only decides how many samples
run and with which inputs, it computes nothing).
"""

from __future__ import annotations

import pytest

from antislip_fmu.control import AntiSlipController
from antislip_fmu.control.sampling import SampledController, samples_reached
from antislip_fmu.timegrid import MAX_COMMUNICATION_STEP
from watchdog import within

T = 1e-3


@pytest.mark.parametrize("phase,step,expected", [
    (0.0, T, (1, 0.0)),
    (0.0, 4 * T, (4, 0.0)),
    (0.0, T * (1 - 1e-13), (1, 0.0)),  # ends within the tolerance of the next instant
    (0.0, 1.0946799022804043e-13, (0, 0.0)),  # OMSimulator's remainder: on the instant where it stands
    (0.0, T / 2, (0, 0.5)),
    (0.5, T / 2, (1, 0.0)),
    (0.0, 1.5 * T, (1, 0.5)),
    (0.25, T, (1, 0.25)),
])
def test_where_a_step_takes_the_controller_on_its_grid(phase, step, expected):
    n, after = samples_reached(phase, step, T)
    assert (n, after) == (expected[0], pytest.approx(expected[1], abs=1e-12))


@pytest.mark.parametrize("step", [0.0, -T, float("nan"), float("inf"), 1e300, MAX_COMMUNICATION_STEP * (1 + 1e-15)])
def test_a_step_that_is_not_a_positive_time_of_at_most_one_second_is_refused(step):
    with pytest.raises(ValueError, match="must be > 0 s and at most 1 s"):
        samples_reached(0.0, step, T)
    sampled = SampledController(AntiSlipController())
    with within(1.0), pytest.raises(ValueError, match="must be > 0 s and at most 1 s"):
        sampled.step(step)  # without the check, 1e300 s would run 1e303 samples
    assert sampled.controller.k == 0


def test_the_longest_step_runs_its_samples_and_the_smallest_period_a_million_at_most():
    """One second, the longest communication step, is 1000 samples at T = 1 ms and 1e6 at the
    smallest sampling period T = 1 us (the work of one step is bounded)."""
    assert samples_reached(0.0, MAX_COMMUNICATION_STEP, T) == (1000, 0.0)
    assert samples_reached(0.0, MAX_COMMUNICATION_STEP, 1e-6) == (10**6, 0.0)


def _outputs(ctrl):
    return ctrl.outputs().as_dict()


def test_a_summed_host_clock_runs_one_sample_per_step_and_its_remainder_none():
    """OMSimulator's clock: steps of (t + T) - t with t summed, then the 1.09e-13 s left to 2 s."""
    reference, ctrl = AntiSlipController(), AntiSlipController()
    sampled = SampledController(ctrl)
    time = 0.0
    for k in range(2000):
        inputs = (0.1 + 1e-4 * k, 0.01 * k, 0.3)
        reference.set_inputs(*inputs)
        sampled.set_inputs(*inputs)
        assert _outputs(ctrl) == _outputs(reference)
        step = (time + T) - time
        time += T
        assert sampled.step(step) == 1
        reference.advance()
    assert time == 1.9999999999998905
    assert sampled.step(2.0 - time) == 0 and sampled.phase == 0.0
    assert ctrl.k == reference.k == 2000 and _outputs(ctrl) == _outputs(reference)


def test_two_half_steps_hold_the_outputs_and_sample_the_inputs_of_the_instant():
    reference, ctrl = AntiSlipController(), AntiSlipController()
    sampled = SampledController(ctrl)
    y0, y_mid, y1 = (0.2, 10.0, 0.3), (0.5, 30.0, 0.3), (0.4, 20.0, 0.3)
    sampled.set_inputs(*y0)
    reference.set_inputs(*y0)
    held = _outputs(ctrl)
    assert held == _outputs(reference)
    assert sampled.step(T / 2) == 0 and sampled.phase == pytest.approx(0.5)
    sampled.set_inputs(*y_mid)  # between two instants: waits for the next one
    assert sampled.inputs == y_mid and ctrl.inputs == y0 and _outputs(ctrl) == held
    assert sampled.step(T / 2) == 1 and sampled.phase == 0.0
    reference.advance()  # the update of instant 0 used y0
    reference.set_inputs(*y_mid)
    assert _outputs(ctrl) == _outputs(reference)  # at T, with the inputs set last
    sampled.set_inputs(*y1)
    reference.set_inputs(*y1)
    assert _outputs(ctrl) == _outputs(reference)


def test_a_step_of_one_and_a_half_periods_runs_one_sample_and_holds_the_second_instant():
    reference, ctrl = AntiSlipController(), AntiSlipController()
    sampled = SampledController(ctrl)
    y0, y_late = (0.2, 10.0, 0.3), (0.5, 30.0, 0.25)
    sampled.set_inputs(*y0)
    reference.set_inputs(*y0)
    assert sampled.step(1.5 * T) == 1
    reference.advance()  # instant 0, with y0
    held = _outputs(reference)  # instant T sampled with the inputs held over the step
    assert _outputs(ctrl) == held
    sampled.set_inputs(*y_late)
    assert _outputs(ctrl) == held
    assert sampled.step(T / 2) == 1  # reaches 2 T: the update of instant T, with y0
    reference.advance()
    reference.set_inputs(*y_late)
    assert ctrl.k == 2 and _outputs(ctrl) == _outputs(reference)


def test_restart_stands_on_an_instant_with_the_inputs_set_last():
    ctrl = AntiSlipController()
    sampled = SampledController(ctrl)
    sampled.step(T / 4)
    with pytest.raises(ValueError, match="finite"):  # checked between two instants too
        sampled.set_inputs(float("nan"), 0.0, 0.0)
    sampled.set_inputs(0.1, 2.0, 0.3)
    sampled.restart()
    assert sampled.phase == 0.0 and ctrl.inputs == (0.1, 2.0, 0.3)
