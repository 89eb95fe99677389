"""Failing FMUs and interrupted runs: clear errors, partial results, everything freed."""

from __future__ import annotations

import os
import tempfile

import fmpy
import numpy as np
import pytest

from antislip_fmu.cosim import Master, SimulationError, System, write_csv
from antislip_fmu.files.scratch import private_root



H = 0.01


def failing_system(fmus, t_fail=0.05, mode=0):
    system = System()
    system.add_fmu("src", fmus["Source"])
    system.add_fmu("breaker", fmus["Failing"], {"t_fail": t_fail, "mode": mode})
    system.add_fmu("integ", fmus["Integrator"])
    system.connect("src.y", "breaker.u")
    system.connect("breaker.y", "integ.u")
    return system


@pytest.fixture
def private_tempdir(tmp_path, monkeypatch):
    """Point tempfile at an empty folder so leftover extraction folders can be detected: the private
    folder of the runs in it, where the FMUs are extracted."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return private_root()


def test_failing_fmu_raises_with_name_time_log_and_partial_result(cosim_fmus, private_tempdir):
    master = Master(failing_system(cosim_fmus), H, 0.1)
    with pytest.raises(SimulationError) as info:
        master.run()
    error = info.value
    message = str(error)
    assert "'breaker'" in message and "fmi2DoStep" in message and "t = 0.05 s" in message
    assert "fmi2Error" in message and "RuntimeError: CosimFailing failed deliberately" in message
    assert "CosimFailing: t_fail=0.05 reached at t=0.05" in message  # the FMU's own log text
    assert error.fmu == "breaker" and error.time == 0.05
    assert any("t_fail=0.05 reached" in entry for entry in error.log)
    partial = error.result
    assert partial is master.last_result
    assert partial.metadata.complete is False and partial.complete is False
    assert partial.metadata.error == message
    assert partial.metadata.n_steps == 10 and partial.metadata.n_rows == 6
    np.testing.assert_array_equal(partial["time"], np.arange(6) * H)  # t_0 .. t_5 = the failing step's start
    assert np.all(np.isfinite(partial["integ.x"]))
    assert os.listdir(private_tempdir) == []  # extracted FMUs removed


STOP_H = 1e-3  # step of the runs with the Stop FMU (t_end = 5 ms)


def stop_system(fmus, request_end=True, t_end=0.005, reach_end=False):
    """Source -> Integrator and Source -> the Stop FMU's input, which refuses the step that would pass
    ``t_end`` (or, with ``reach_end``, computes up to ``t_end`` and ends there)."""
    system = System()
    system.add_fmu("src", fmus["Source"])
    system.add_fmu("stop", fmus["Stop"], {"t_end": t_end, "request_end": request_end, "reach_end": reach_end})
    system.add_fmu("integ", fmus["Integrator"])
    system.connect("src.y", "integ.u")
    system.connect("src.y", "stop.u")  # the Stop FMU refuses any set after its last step
    return system


def test_discard_without_a_termination_request_stops_the_run_as_a_failure(cosim_fmus, private_tempdir):
    with pytest.raises(SimulationError, match=r"'stop'.*fmi2DoStep returned fmi2Discard at t = 0\.005 s") as info:
        Master(stop_system(cosim_fmus, request_end=False), STOP_H, 0.01, algorithm="jacobi").run()
    partial = info.value.result
    assert len(partial) == 6 and not partial.complete and partial.metadata.end_reason == "error"
    assert os.listdir(private_tempdir) == []


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_termination_request_ends_the_run_cleanly_at_the_last_completed_step(cosim_fmus, private_tempdir,
                                                                                  algorithm):
    """fmi2Discard from fmi2DoStep with fmi2Terminated true: the run ends at t_end, like fmpy."""
    result = Master(stop_system(cosim_fmus), STOP_H, 0.01, algorithm=algorithm).run()
    assert result.complete and result.metadata.error is None
    assert result.metadata.end_reason == "terminated by stop"
    np.testing.assert_allclose(result["time"], np.arange(6) * STOP_H, rtol=0, atol=1e-15)  # t_0 .. t_end = 5 ms
    np.testing.assert_array_equal(result["stop.y"], np.arange(6))  # every completed step is recorded
    reference = fmpy.simulate_fmu(str(cosim_fmus["Stop"]), stop_time=0.01, step_size=STOP_H, output_interval=STOP_H)
    assert reference["time"][-1] == pytest.approx(result["time"][-1], abs=1e-12)
    assert reference["y"][-1] == result["stop.y"][-1]
    assert os.listdir(private_tempdir) == []


ORDERS = [("src", "stop", "integ"), ("integ", "src", "stop"), ("stop", "integ", "src")]


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.slow
def test_a_step_completed_to_its_end_with_a_termination_request_is_the_last_row(cosim_fmus, private_tempdir,
                                                                                 algorithm, order):
    """The Stop FMU computes up to t_end = 5 ms and ends there, like the Reference FMU Stair: the step
    to 5 ms returns fmi2Discard, fmi2Terminated and fmi2LastSuccessfulTime = 5 ms. The row t = 5 ms
    is recorded, as fmpy records it, and the whole run equals one that stops at 5 ms without a
    termination: the FMUs after the Stop FMU in the order take that step too, and no value is set on
    the Stop FMU at 5 ms (it would answer fmi2Error)."""
    result = Master(stop_system(cosim_fmus, reach_end=True), STOP_H, 0.01, algorithm=algorithm, order=order).run()
    assert result.complete and result.metadata.error is None and result.metadata.end_reason == "terminated by stop"
    np.testing.assert_allclose(result["time"], np.arange(6) * STOP_H, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(result["stop.y"], np.arange(6))
    stopping_there = Master(stop_system(cosim_fmus, t_end=1.0, reach_end=True), STOP_H, 0.005,
                            algorithm=algorithm, order=order).run()
    assert stopping_there.metadata.end_reason == "stop time"
    np.testing.assert_array_equal(result.data, stopping_there.data)
    reference = fmpy.simulate_fmu(str(cosim_fmus["Stop"]), stop_time=0.01, step_size=STOP_H, output_interval=STOP_H,
                                  start_values={"reach_end": True})
    assert reference["time"][-1] == pytest.approx(0.005, abs=1e-12) and reference["y"][-1] == 5.0
    assert result["time"][-1] == pytest.approx(reference["time"][-1], abs=1e-12)
    assert result["stop.y"][-1] == reference["y"][-1] and result["stop.t"][-1] == reference["t"][-1]
    assert os.listdir(private_tempdir) == []


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.slow
def test_a_termination_request_inside_a_step_records_no_row_for_it(cosim_fmus, private_tempdir, algorithm):
    """t_end = 5.5 ms, inside the step from 5 ms: the Stop FMU computes to 5.5 ms and ends there
    (fmi2LastSuccessfulTime = 5.5 ms). Its outputs are valid at 5.5 ms only, no communication point,
    where the other FMUs have no values: the result ends at 5 ms, where fmpy adds a row at 5.5 ms."""
    result = Master(stop_system(cosim_fmus, t_end=0.0055, reach_end=True), STOP_H, 0.01, algorithm=algorithm).run()
    assert result.complete and result.metadata.end_reason == "terminated by stop"
    stopping_there = Master(stop_system(cosim_fmus, t_end=1.0, reach_end=True), STOP_H, 0.005,
                            algorithm=algorithm).run()
    np.testing.assert_array_equal(result.data, stopping_there.data)
    reference = fmpy.simulate_fmu(str(cosim_fmus["Stop"]), stop_time=0.01, step_size=STOP_H, output_interval=STOP_H,
                                  start_values={"reach_end": True, "t_end": 0.0055})
    assert reference["time"][-1] == pytest.approx(0.0055, abs=1e-12) and reference["time"][-2] == result["time"][-1]
    assert os.listdir(private_tempdir) == []


@pytest.mark.parametrize("chunk_rows", [3, 5, 6])
@pytest.mark.slow
def test_the_last_row_after_a_termination_request_streams_like_any_other(cosim_fmus, tmp_path, chunk_rows):
    """Streamed in chunks of 3, 5 (the last row starts a chunk) and 6 rows: the file holds the rows of
    the run kept in memory, byte for byte."""
    system = stop_system(cosim_fmus, reach_end=True)
    kept = Master(system, STOP_H, 0.01).run()
    write_csv(kept, tmp_path / "kept.csv")
    streamed = Master(system, STOP_H, 0.01, stream_to=tmp_path / "streamed.csv", chunk_rows=chunk_rows).run()
    assert streamed.complete and streamed.metadata.n_rows == 6
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "kept.csv").read_bytes()


def test_two_fmus_ending_the_simulation_in_one_step(cosim_fmus):
    """Both Stop FMUs complete the step to 5 ms and request the end: the row t = 5 ms is recorded
    (the second one is stepped after the first ended it), and the first one is named."""
    system = System()
    for name in ("first", "second"):
        system.add_fmu(name, cosim_fmus["Stop"], {"reach_end": True})
    system.connect("first.t", "second.u")
    result = Master(system, STOP_H, 0.01).run()
    assert result.metadata.end_reason == "terminated by first" and len(result) == 6
    np.testing.assert_array_equal(result["second.y"], np.arange(6))


def test_a_pythonfmu_step_returning_false_is_a_termination_request(cosim_fmus):
    """PythonFMU answers fmi2Terminated = true after ``do_step`` returned False: a clean end too."""
    result = Master(failing_system(cosim_fmus, t_fail=0.03, mode=1), H, 0.1).run()
    assert result.complete and result.metadata.end_reason == "terminated by breaker"
    assert len(result) == 4 and result["time"][-1] == pytest.approx(0.03)


@pytest.mark.slow
def test_failures_can_be_repeated_without_leaking_or_crashing(cosim_fmus, private_tempdir):
    master = Master(failing_system(cosim_fmus, t_fail=0.02), H, 0.1)
    for _ in range(20):
        with pytest.raises(SimulationError) as info:
            master.run()
        assert len(info.value.result) == 3
    assert os.listdir(private_tempdir) == []
    healthy = Master(failing_system(cosim_fmus, t_fail=1.0), H, 0.1).run()
    assert healthy.complete and len(healthy) == 11


def test_failure_at_the_first_step(cosim_fmus):
    with pytest.raises(SimulationError, match="t = 0.0 s") as info:
        Master(failing_system(cosim_fmus, t_fail=0.0), H, 0.1).run()
    assert len(info.value.result) == 1


@pytest.mark.slow
def test_keyboard_interrupt_frees_everything_and_keeps_the_partial_result(cosim_fmus, private_tempdir):
    def interrupt(k, n):
        if k >= 0:
            raise KeyboardInterrupt

    master = Master(failing_system(cosim_fmus, t_fail=1.0), H, 0.1, progress=interrupt)
    with pytest.raises(KeyboardInterrupt):
        master.run()
    assert master.last_result is not None and not master.last_result.complete
    assert len(master.last_result) == 1 and master.last_result.metadata.error == "KeyboardInterrupt"
    assert os.listdir(private_tempdir) == []
    assert Master(failing_system(cosim_fmus, t_fail=1.0), H, 0.1).run().complete


def test_external_input_that_raises_becomes_a_simulation_error(cosim_fmus, private_tempdir):
    system = System()
    system.add_fmu("integ", cosim_fmus["Integrator"])

    def u(t):
        if t > 0.025:
            raise ValueError("no data after 25 ms")
        return 1.0

    with pytest.raises(SimulationError, match=r"external input 'integ.u' failed at t = 0.03 s: ValueError: no data") as info:
        Master(system, H, 0.1, external_inputs={"integ.u": u}).run()
    assert len(info.value.result) == 3
    assert os.listdir(private_tempdir) == []


@pytest.fixture
def closed_states(monkeypatch):
    """Record (instance name, state after close) for every FmuInstance.close call."""
    from antislip_fmu.cosim import loading

    seen = []
    original = loading.FmuInstance.close

    def spy(self, *args, **kwargs):
        problems = original(self, *args, **kwargs)
        seen.append((self.name, self.state))
        return problems

    monkeypatch.setattr(loading.FmuInstance, "close", spy)
    return seen


@pytest.mark.slow
def test_every_instance_is_closed_on_success_and_on_discard(cosim_fmus, closed_states):
    Master(failing_system(cosim_fmus, t_fail=1.0), H, 0.1).run()
    assert sorted(closed_states) == [("breaker", "freed"), ("integ", "freed"), ("src", "freed")]
    closed_states.clear()
    with pytest.raises(SimulationError):
        Master(stop_system(cosim_fmus, request_end=False), STOP_H, 0.01).run()
    assert sorted(closed_states) == [("integ", "freed"), ("src", "freed"), ("stop", "freed")]


def test_after_fatal_only_that_fmu_file_is_left_allocated(cosim_fmus, closed_states):
    with pytest.raises(SimulationError):
        Master(failing_system(cosim_fmus, t_fail=0.03, mode=2), H, 0.1).run()
    assert sorted(closed_states) == [("breaker", "abandoned"), ("integ", "freed"), ("src", "freed")]
