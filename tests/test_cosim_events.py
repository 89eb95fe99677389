"""Timed and threshold events: applied exactly at communication points, threshold events once."""

from __future__ import annotations

import numpy as np
import pytest

from antislip_fmu.cosim import Condition, Master, System, ThresholdEvent, TimedEvent



H = 0.01


def ramp_gain(fmus):
    """Source y = t -> Gain (k = 1)."""
    system = System()
    system.add_fmu("src", fmus["Source"], {"a0": 0.0, "a1": 1.0})
    system.add_fmu("gain", fmus["Gain"], {"k": 1.0})
    system.connect("src.y", "gain.u")
    return system


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_timed_event_sets_a_parameter_at_its_communication_point(cosim_fmus, algorithm):
    result = Master(ramp_gain(cosim_fmus), H, 0.1, algorithm=algorithm, record=["src.y", "gain.y", "gain.k"],
                    events=[(0.05, "gain.k", 3.0)]).run()
    k = result["gain.k"]
    np.testing.assert_array_equal(k, np.where(np.arange(11) >= 5, 3.0, 1.0))
    # the event is applied before the exchange at t = 0.05, so the feedthrough output shows it there
    y, u = result["gain.y"], result["src.y"]
    if algorithm == "gauss-seidel":
        np.testing.assert_array_equal(y, k * u)
    assert result.metadata.events == [{"time": 0.05, "kind": "timed", "event": "at t=0.05 s set gain.k = 3.0",
                                         "target": "gain.k", "value": 3.0}]


def test_timed_event_at_the_start_sets_a_fixed_parameter_in_initialization(cosim_fmus):
    system = System()
    system.add_fmu("integ", cosim_fmus["Integrator"], {"u": 1.0})
    result = Master(system, H, 0.1, events=[TimedEvent(0.0, "integ.x0", 5.0), TimedEvent(0.1, "integ.u", -1.0)]).run()
    np.testing.assert_allclose(result["integ.x"], 5.0 + H * np.arange(11), rtol=0, atol=1e-12)
    assert [e["time"] for e in result.metadata.events] == [0.0, 0.1]


def test_timed_event_on_an_unconnected_input(cosim_fmus):
    system = System()
    system.add_fmu("integ", cosim_fmus["Integrator"])
    result = Master(system, H, 0.1, events=[(0.03, "integ.u", 2.0), (0.07, "integ.u", 0.0)]).run()
    u = np.where((np.arange(10) >= 3) & (np.arange(10) < 7), 2.0, 0.0)
    np.testing.assert_allclose(result["integ.x"], np.concatenate([[0.0], np.cumsum(H * u)]), rtol=0, atol=1e-12)


def test_threshold_event_fires_once(cosim_fmus):
    events = [("src.y >= 0.295", "gain.k", 10.0), (0.6, "gain.k", 1.0)]
    result = Master(ramp_gain(cosim_fmus), H, 1.0, record=["src.y", "gain.y", "gain.k"], events=events).run()
    k = result["gain.k"]
    step = np.arange(101)
    # fires at t = 0.30 after that row is recorded: the step from 0.30 and the rows from 0.31 see k = 10
    expected_k = np.where((step >= 31) & (step < 60), 10.0, 1.0)
    np.testing.assert_array_equal(k, expected_k)
    np.testing.assert_array_equal(result["gain.y"], expected_k * result["src.y"])
    fired = [e for e in result.metadata.events if e["kind"] == "threshold"]
    assert fired == [{"time": 0.3, "kind": "threshold", "event": "when src.y >= 0.295 set gain.k = 10.0",
                      "target": "gain.k", "value": 10.0}]
    assert k[-1] == 1.0  # the condition still holds after 0.6 s, but the event does not fire again


def test_threshold_event_object_on_an_unrecorded_output(cosim_fmus):
    system = System()
    system.add_fmu("integ", cosim_fmus["Integrator"], {"u": 1.0})
    event = ThresholdEvent(Condition("integ.x", ">", 0.045), "integ.u", -1.0)
    result = Master(system, H, 0.1, events=[event], record=[]).run()
    assert result.names == ("time",)
    assert result.metadata.events[0]["time"] == 0.05


def test_events_of_every_type(cosim_fmus):
    system = System()
    system.add_fmu("echo", cosim_fmus["Echo"])
    events = [(0.02, "echo.s", "hello!"), (0.02, "echo.i", 5), (0.03, "echo.b", True), (0.04, "echo.r", 1.5),
              (0.05, "echo.ii", 10), (0.05, "echo.bi", True), (0.05, "echo.ri", 0.25)]
    result = Master(system, H, 0.06, events=events).run()
    np.testing.assert_array_equal(result["echo.s_len"], [3, 3, 6, 6, 6, 6, 6])
    np.testing.assert_array_equal(result["echo.i_out"], [2, 2, 5, 5, 5, 15, 15])
    np.testing.assert_array_equal(result["echo.b_out"], [0, 0, 0, 1, 1, 0, 0])
    np.testing.assert_array_equal(result["echo.r_out"], [0.5, 0.5, 0.5, 0.5, 1.5, 1.75, 1.75])


def test_a_discrete_real_input_holds_its_table_values(cosim_fmus):
    """A table on a discrete Real input holds the last value (on a continuous one it is interpolated)."""
    system = System()
    system.add_fmu("hold", cosim_fmus["Hold"])
    system.add_fmu("gain", cosim_fmus["Gain"])
    table = ([0.0, 0.045, 0.1], [1.0, 3.0, 5.0])
    result = Master(system, H, 0.1, external_inputs={"hold.u": table, "gain.u": table}).run()
    t = result["time"]
    np.testing.assert_array_equal(result["hold.y"], np.where(t < 0.045, 1.0, np.where(t < 0.1 - 1e-12, 3.0, 5.0)))
    np.testing.assert_allclose(result["gain.y"], np.interp(t, *table), rtol=0, atol=1e-12)
