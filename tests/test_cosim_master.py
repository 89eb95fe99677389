"""Stepping semantics of the co-simulation master: Gauss-Seidel vs Jacobi, the time grid, data types.

The FMUs are the small test models of tests/fmus/ (built by tests/testfmus.py once per session).
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from antislip_fmu.cosim import Master, System



def closed_loop(fmus, a=2.0, x0=1.0):
    """Integrator + Gain with k = -a as sampled feedback: x' = -a x."""
    system = System()
    system.add_fmu("integ", fmus["Integrator"], {"x0": x0})
    system.add_fmu("gain", fmus["Gain"], {"k": -a})
    system.connect("integ.x", "gain.u")
    system.connect("gain.y", "integ.u")
    return system


def source_chain(fmus, with_integrator=True):
    """Source (y = 1 + 3 t) -> Gain (k = 2) [-> Integrator]."""
    system = System()
    system.add_fmu("src", fmus["Source"], {"a0": 1.0, "a1": 3.0})
    system.add_fmu("gain", fmus["Gain"], {"k": 2.0})
    system.connect("src.y", "gain.u")
    if with_integrator:
        system.add_fmu("integ", fmus["Integrator"])
        system.connect("gain.y", "integ.u")
    return system


A, H, N = 2.0, 0.01, 100


def test_gauss_seidel_closed_loop_is_the_delay_free_sampled_feedback(cosim_fmus):
    result = Master(closed_loop(cosim_fmus, A), H, N * H).run()
    x = result["integ.x"]
    expected = np.empty(N + 1)
    expected[0] = 1.0
    for k in range(N):
        expected[k + 1] = expected[k] + H * (-A * expected[k])
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x, (1 - A * H) ** np.arange(N + 1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["gain.y"], -A * x, rtol=0, atol=1e-12)
    assert result.metadata.algorithm == "gauss-seidel"
    assert result.metadata.order == ("integ", "gain")


@pytest.mark.slow
def test_jacobi_closed_loop_has_one_sample_delay_in_the_feedthrough_path(cosim_fmus):
    result = Master(closed_loop(cosim_fmus, A), H, N * H, algorithm="jacobi").run()
    x = result["integ.x"]
    expected = np.empty(N + 1)
    expected[0] = 1.0
    expected[1] = expected[0] + H * (-A * expected[0])  # initialization gives the consistent first sample
    for k in range(1, N):
        expected[k + 1] = expected[k] + H * (-A * expected[k - 1])
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-12)
    y = result["gain.y"]
    np.testing.assert_allclose(y[1:], -A * x[:-1], rtol=0, atol=1e-12)
    assert y[0] == -A * x[0]
    # and it really differs from the delay-free loop
    gs = Master(closed_loop(cosim_fmus, A), H, N * H).run()
    assert np.max(np.abs(gs["integ.x"] - x)) > 1e-4


@pytest.mark.slow
def test_gauss_seidel_order_matters(cosim_fmus):
    """Gain before Integrator: the gain sees x from the previous point, as under Jacobi."""
    gain_first = Master(closed_loop(cosim_fmus, A), H, N * H, order=["gain", "integ"]).run()
    jacobi = Master(closed_loop(cosim_fmus, A), H, N * H, algorithm="jacobi").run()
    np.testing.assert_allclose(gain_first["integ.x"], jacobi["integ.x"], rtol=0, atol=1e-12)
    assert gain_first.metadata.order == ("gain", "integ")


@pytest.mark.slow
def test_jacobi_shifts_a_feedthrough_chain_by_exactly_one_sample(cosim_fmus):
    system = source_chain(cosim_fmus, with_integrator=False)
    gs = Master(system, H, N * H).run()
    jacobi = Master(system, H, N * H, algorithm="jacobi").run()
    np.testing.assert_array_equal(gs["gain.y"], 2.0 * gs["src.y"])  # no delay under Gauss-Seidel
    np.testing.assert_array_equal(jacobi["src.y"], gs["src.y"])
    np.testing.assert_array_equal(jacobi["gain.y"][1:], gs["gain.y"][:-1])  # exactly one sample later
    assert jacobi["gain.y"][0] == gs["gain.y"][0]  # from initialization mode


@pytest.mark.slow
def test_jacobi_leaves_paths_through_states_unchanged(cosim_fmus):
    system = System()
    system.add_fmu("src", cosim_fmus["Source"], {"a0": 1.0, "a1": 3.0})
    system.add_fmu("integ", cosim_fmus["Integrator"])
    system.connect("src.y", "integ.u")
    gs = Master(system, H, N * H).run()
    jacobi = Master(system, H, N * H, algorithm="jacobi").run()
    np.testing.assert_array_equal(gs["integ.x"], jacobi["integ.x"])
    # and the three-FMU chain: only the feedthrough (gain) path is delayed
    gs3 = Master(source_chain(cosim_fmus), H, N * H).run()
    jac3 = Master(source_chain(cosim_fmus), H, N * H, algorithm="jacobi").run()
    x_gs = np.concatenate([[0.0], np.cumsum(H * gs3["gain.y"][:-1])])
    np.testing.assert_allclose(gs3["integ.x"], x_gs, rtol=0, atol=1e-12)
    x_jac = np.concatenate([[0.0], np.cumsum(H * jac3["gain.y"][:-1])])
    np.testing.assert_allclose(jac3["integ.x"], x_jac, rtol=0, atol=1e-12)


def test_communication_points_are_exactly_t0_plus_k_h(cosim_fmus):
    system = source_chain(cosim_fmus, with_integrator=False)
    h, n = 1e-3, 10000
    result = Master(system, h, n * h, record=["src.t_last"]).run()
    expected = 0.0 + np.arange(n + 1) * h
    assert len(result) == n + 1
    np.testing.assert_array_equal(result["time"], expected)
    # doStep was called with t_k (t_last at row k is the start of the step that ended there)
    np.testing.assert_array_equal(result["src.t_last"][1:], expected[:-1])
    assert result.metadata.n_steps == n and result.metadata.complete


def test_nonzero_start_time_grid(cosim_fmus):
    system = source_chain(cosim_fmus, with_integrator=False)
    t0, h, n = 0.1, 1e-3, 700
    result = Master(system, h, t0 + n * h, start_time=t0, record=["src.t_last"]).run()
    np.testing.assert_array_equal(result["time"], t0 + np.arange(n + 1) * h)
    np.testing.assert_array_equal(result["src.t_last"][1:], (t0 + np.arange(n + 1) * h)[:-1])
    assert result["src.t_last"][0] == t0


def test_default_record_is_every_non_string_output_as_float64(cosim_fmus):
    system = System()
    system.add_fmu("src", cosim_fmus["Source"])
    system.add_fmu("echo", cosim_fmus["Echo"], {"i": 7, "b": True, "s": "hello", "r": 0.25})
    system.connect("src.count", "echo.ii")
    system.connect("src.even", "echo.bi")
    system.connect("src.y", "echo.ri")
    result = Master(system, 0.5, 2.0).run()
    assert result.names == ("time", "src.y", "src.count", "src.even", "src.t_last",
                            "echo.r_out", "echo.i_out", "echo.b_out", "echo.s_len")
    assert all(result.data.dtype[name] == np.float64 for name in result.names)
    count = np.arange(5.0)
    np.testing.assert_array_equal(result["src.count"], count)
    np.testing.assert_array_equal(result["src.even"], (count % 2 == 0).astype(float))
    np.testing.assert_array_equal(result["echo.i_out"], 7 + count)
    np.testing.assert_array_equal(result["echo.b_out"], (count % 2 != 0).astype(float))  # True xor even
    np.testing.assert_array_equal(result["echo.r_out"], 0.25 + result["src.y"])
    np.testing.assert_array_equal(result["echo.s_len"], 5.0)


def test_record_selection_and_patterns(cosim_fmus):
    result = Master(source_chain(cosim_fmus), H, 10 * H, record=["integ.x", "src.*", "gain.k"]).run()
    assert result.names == ("time", "integ.x", "src.y", "src.count", "src.even", "src.t_last", "gain.k")
    np.testing.assert_array_equal(result["gain.k"], 2.0)


def test_two_instances_of_the_same_fmu_file(cosim_fmus):
    system = System()
    system.add_fmu("src", cosim_fmus["Source"], {"a0": 1.0, "a1": 1.0})
    system.add_fmu("g1", cosim_fmus["Gain"], {"k": 2.0})
    system.add_fmu("g2", cosim_fmus["Gain"], {"k": -3.0})
    system.connect("src.y", "g1.u")
    system.connect("g1.y", "g2.u")
    result = Master(system, H, 20 * H).run()
    np.testing.assert_array_equal(result["g1.y"], 2.0 * result["src.y"])
    np.testing.assert_array_equal(result["g2.y"], -3.0 * (2.0 * result["src.y"]))


def test_external_inputs_callable_and_table(cosim_fmus):
    system = System()
    system.add_fmu("a", cosim_fmus["Integrator"])
    system.add_fmu("b", cosim_fmus["Integrator"])
    calls = []

    def u(t):
        calls.append(t)
        return 2.0 * t

    n = 50
    result = Master(system, H, n * H, external_inputs={"a.u": u, "b.u": ([0.0, 1.0], [0.0, 2.0])}).run()
    t = result["time"]
    assert calls == list(t)  # once per communication point, t_0 included
    expected = np.concatenate([[0.0], np.cumsum(H * 2.0 * t[:-1])])
    np.testing.assert_allclose(result["a.x"], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["b.x"], expected, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_progress_callback_is_rate_limited_and_finishes(cosim_fmus):
    seen = []
    n = 2000
    result = Master(source_chain(cosim_fmus), 1e-3, n * 1e-3, progress=lambda k, total: seen.append((k, total))).run()
    assert seen[0] == (0, n) and seen[-1] == (n, n)
    assert all(total == n for _, total in seen)
    assert len(seen) <= 20 * result.metadata.wall_time + 3


@pytest.mark.slow
def test_system_and_master_are_picklable_and_rerunnable(cosim_fmus):
    system = source_chain(cosim_fmus)
    restored = pickle.loads(pickle.dumps(system))
    assert restored.names == system.names and restored.connections == system.connections
    assert restored.fmus == system.fmus
    master = pickle.loads(pickle.dumps(Master(restored, H, 10 * H, algorithm="jacobi")))
    first, second = master.run(), master.run()
    np.testing.assert_array_equal(first.data, second.data)
    assert master.last_result is second
    np.testing.assert_array_equal(Master(system, H, 10 * H, algorithm="jacobi").run().data, first.data)


def test_a_copy_takes_other_parameters_and_leaves_the_original_alone(cosim_fmus):
    system = source_chain(cosim_fmus, with_integrator=False)
    other = system.copy()
    other.set_parameters("gain", {"k": 5.0})
    assert system.fmu("gain").parameters == {"k": 2.0}
    assert other.fmu("gain").parameters == {"k": 5.0}
    result = Master(other, H, 5 * H).run()
    np.testing.assert_array_equal(result["gain.y"], 5.0 * result["src.y"])


def test_metadata(cosim_fmus):
    result = Master(source_chain(cosim_fmus), H, 10 * H, algorithm="jacobi").run()
    m = result.metadata
    assert (m.algorithm, m.order, m.step_size, m.start_time, m.stop_time, m.n_steps, m.n_rows) == (
        "jacobi", ("src", "gain", "integ"), H, 0.0, 10 * H, 10, 11)
    assert m.complete and m.error is None and m.wall_time > 0
    import fmpy
    assert m.fmpy_version == fmpy.__version__
    assert m.connections == ("src.y -> gain.u", "gain.y -> integ.u")
    assert set(m.to_dict()) >= {"algorithm", "order", "step_size", "complete", "error", "fmpy_version", "wall_time"}


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_recorded_connected_input_shows_the_value_it_steps_with(cosim_fmus, algorithm):
    result = Master(closed_loop(cosim_fmus, A), H, N * H, algorithm=algorithm,
                    record=["integ.x", "integ.u", "gain.u", "gain.y"]).run()
    np.testing.assert_array_equal(result["integ.u"], result["gain.y"])
    np.testing.assert_array_equal(result["gain.u"], result["integ.x"])
    x = result["integ.x"]
    np.testing.assert_allclose(x[1:], x[:-1] + H * result["integ.u"][:-1], rtol=0, atol=1e-15)
