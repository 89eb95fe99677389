"""Configuration errors: one clear ConfigurationError (a ValueError) naming the FMU, the variable
and what exists, raised before any FMU binary is loaded."""

from __future__ import annotations

import pytest

from antislip_fmu.cosim import Condition, ConfigurationError, Master, System, ThresholdEvent, TimedEvent



@pytest.fixture
def chain(cosim_fmus):
    system = System()
    system.add_fmu("src", cosim_fmus["Source"])
    system.add_fmu("gain", cosim_fmus["Gain"])
    system.add_fmu("integ", cosim_fmus["Integrator"])
    system.connect("src.y", "gain.u")
    system.connect("gain.y", "integ.u")
    return system


def test_configuration_error_is_a_value_error():
    assert issubclass(ConfigurationError, ValueError)


def test_unknown_fmu_instance(chain):
    with pytest.raises(ConfigurationError, match=r"unknown FMU instance 'gian' \(did you mean 'gain'\?\); instances are: src, gain, integ"):
        chain.connect("gian.y", "integ.u")


def test_unknown_variable_lists_what_exists(chain):
    with pytest.raises(ConfigurationError) as info:
        chain.connect("src.yy", "gain.u")
    message = str(info.value)
    assert message == "'src.yy' is not an output of src (did you mean 'y'?); outputs of src: y, count, even, t_last"
    with pytest.raises(ConfigurationError) as info:
        chain.variable("src.yy")
    message = str(info.value)
    assert "FMU instance 'src' (CosimSource.fmu) has no variable 'yy'" in message
    assert "did you mean 'y'?" in message
    assert "outputs: y, count, even, t_last" in message and "parameters: a0, a1" in message


def test_connection_to_an_output_or_from_an_input(chain):
    with pytest.raises(ConfigurationError, match=r"'src.y' is not an input of src \(its causality is 'output'\); inputs of src: \(none\)"):
        chain.connect("gain.y", "src.y")
    with pytest.raises(ConfigurationError, match=r"'integ.u' is not an output of integ \(its causality is 'input'\); outputs of integ: x"):
        chain.connect("integ.u", "gain.u")
    with pytest.raises(ConfigurationError, match=r"'gain.k' is not an input of gain \(its causality is 'parameter'\)"):
        chain.connect("src.y", "gain.k")


def test_type_mismatch_and_string_connections(cosim_fmus):
    system = System()
    system.add_fmu("src", cosim_fmus["Source"])
    system.add_fmu("echo", cosim_fmus["Echo"])
    with pytest.raises(ConfigurationError, match=r"cannot connect 'src.count' \(Integer\) to 'echo.ri' \(Real\): types differ"):
        system.connect("src.count", "echo.ri")
    with pytest.raises(ConfigurationError, match=r"cannot connect 'src.even' \(Boolean\) to 'echo.ii' \(Integer\)"):
        system.connect("src.even", "echo.ii")
    system.connect("src.count", "echo.ii")
    with pytest.raises(ConfigurationError, match=r"input 'echo.ii' is already connected to 'src.count'"):
        system.connect("src.count", "echo.ii")


def test_bad_references_and_names(cosim_fmus, tmp_path):
    system = System()
    with pytest.raises(ConfigurationError, match="must have the form '<instance>.<variable>'"):
        system.connect("plant_w", "controller.w")
    with pytest.raises(ConfigurationError, match="invalid FMU instance name 'my.plant'"):
        system.add_fmu("my.plant", cosim_fmus["Gain"])
    system.add_fmu("gain", cosim_fmus["Gain"])
    with pytest.raises(ConfigurationError, match="FMU instance 'gain' already exists"):
        system.add_fmu("gain", cosim_fmus["Gain"])
    with pytest.raises(ConfigurationError, match="FMU instance 'other': file not found: .*missing.fmu"):
        system.add_fmu("other", tmp_path / "missing.fmu")
    broken = tmp_path / "broken.fmu"
    broken.write_text("not a zip file")
    with pytest.raises(ConfigurationError, match="FMU instance 'broken': .*broken.fmu: not a readable FMU archive"):
        system.add_fmu("broken", broken)
    assert system.names == ("gain",)


def test_parameters_are_checked_by_name_and_type(cosim_fmus):
    system = System()
    with pytest.raises(ConfigurationError, match=r"has no variable 'kk' \(did you mean 'k'\?\)"):
        system.add_fmu("gain", cosim_fmus["Gain"], {"kk": 1.0})
    assert system.names == ()  # a failed add leaves nothing behind
    with pytest.raises(ConfigurationError, match=r"parameter 'gain.k' is a Real: expected a number, got 'big' \(str\)"):
        system.add_fmu("gain", cosim_fmus["Gain"], {"k": "big"})
    with pytest.raises(ConfigurationError, match=r"parameter 'gain.y' cannot be set: it has causality 'output'.*settable variables of 'gain' are: k, u"):
        system.add_fmu("gain", cosim_fmus["Gain"], {"y": 1.0})
    system.add_fmu("echo", cosim_fmus["Echo"], {"i": 3, "b": True, "s": "x", "r": 1})
    assert system.fmu("echo").parameters == {"i": 3, "b": True, "s": "x", "r": 1.0}
    with pytest.raises(ConfigurationError, match=r"'echo.i' is an Integer: expected an integer, got 2.5"):
        system.set_parameters("echo", {"i": 2.5})
    with pytest.raises(ConfigurationError, match=r"'echo.b' is a Boolean: expected true or false, got 1 \(int\)"):
        system.set_parameters("echo", {"b": 1})
    with pytest.raises(ConfigurationError, match=r"'echo.s' is a String: expected a string, got 3"):
        system.set_parameters("echo", {"s": 3})
    with pytest.raises(ConfigurationError, match=r"'echo.r' is a Real: expected a number, got True"):
        system.set_parameters("echo", {"r": True})


def test_stop_time_must_be_a_whole_number_of_steps(chain):
    with pytest.raises(ConfigurationError, match=r"stop_time: 1.0005 s is not a whole number of steps of 0.001 s .*use for instance 1.0 or 1.001"):
        Master(chain, 0.001, 1.0005)
    Master(chain, 0.001, 1.0 + 1e-13)  # within 1e-9 relative: accepted
    with pytest.raises(ConfigurationError, match=r"stop time \(0.0 s\) must be after the start time"):
        Master(chain, 0.001, 0.0)
    with pytest.raises(ConfigurationError, match="step size must be > 0"):
        Master(chain, -0.001, 1.0)
    with pytest.raises(ConfigurationError, match="step size must be a finite number"):
        Master(chain, float("nan"), 1.0)


def test_algorithm_and_order(chain):
    assert Master(chain, 0.1, 1.0, algorithm="jacobi").config.algorithm == "jacobi"
    with pytest.raises(ConfigurationError, match="unknown algorithm 'newton'; allowed: gauss-seidel, jacobi"):
        Master(chain, 0.1, 1.0, algorithm="newton")
    with pytest.raises(ConfigurationError, match="unknown algorithm 'gauss_seidel' \\(did you mean 'gauss-seidel'\\?\\)"):
        Master(chain, 0.1, 1.0, algorithm="gauss_seidel")
    with pytest.raises(ConfigurationError, match="order names unknown FMU instance 'gian'"):
        Master(chain, 0.1, 1.0, order=["src", "gian", "integ"])
    with pytest.raises(ConfigurationError, match=r"order must list every FMU instance \(src, gain, integ\) exactly once; missing: integ"):
        Master(chain, 0.1, 1.0, order=["src", "gain"])
    with pytest.raises(ConfigurationError, match="exactly once; repeated: gain"):
        Master(chain, 0.1, 1.0, order=["src", "gain", "gain", "integ"])


def test_event_at_a_time_that_is_not_a_communication_point(chain):
    with pytest.raises(ConfigurationError, match=r"event 'at t=0.0505 s set gain.k = 3.0': t = 0.0505 s is not a communication point .*nearest points: 0.05, 0.06"):
        Master(chain, 0.01, 0.1, events=[(0.0505, "gain.k", 3.0)])
    with pytest.raises(ConfigurationError, match=r"t = 0.2 s is not a communication point .*k = 0..10"):
        Master(chain, 0.01, 0.1, events=[TimedEvent(0.2, "gain.k", 3.0)])
    Master(chain, 0.01, 0.1, events=[(0.05, "gain.k", 3.0), (0.1, "gain.k", 1.0), (0.0, "integ.x0", 1.0)])


def test_event_on_a_connected_input_is_rejected(chain):
    with pytest.raises(ConfigurationError, match=r"event 'at t=0.05 s set gain.u = 1.0': 'gain.u' is connected to 'src.y'"):
        Master(chain, 0.01, 0.1, events=[(0.05, "gain.u", 1.0)])
    with pytest.raises(ConfigurationError, match=r"'integ.u' is connected to 'gain.y'"):
        Master(chain, 0.01, 0.1, events=[("src.y >= 2", "integ.u", 0.0)])


def test_event_targets_and_values(chain):
    with pytest.raises(ConfigurationError, match=r"'integ.x0' cannot be changed during the run .*fixed parameters only at the start time"):
        Master(chain, 0.01, 0.1, events=[(0.05, "integ.x0", 1.0)])
    with pytest.raises(ConfigurationError, match=r"'src.y' cannot be changed during the run \(causality 'output'"):
        Master(chain, 0.01, 0.1, events=[(0.05, "src.y", 1.0)])
    with pytest.raises(ConfigurationError, match=r"'gain.kk' is not an input or parameter of gain \(did you mean 'k'\?\)"):
        Master(chain, 0.01, 0.1, events=[(0.05, "gain.kk", 1.0)])
    with pytest.raises(ConfigurationError, match=r"value for 'gain.k' is a Real: expected a number, got 'x'"):
        Master(chain, 0.01, 0.1, events=[(0.05, "gain.k", "x")])
    with pytest.raises(ConfigurationError, match=r"condition 'src.y ~ 2' must look like 'plant.x >= 5.0'"):
        Master(chain, 0.01, 0.1, events=[("src.y ~ 2", "gain.k", 1.0)])
    with pytest.raises(ConfigurationError, match=r"'src.z' is not an output of src; outputs of src: y, count, even, t_last"):
        Master(chain, 0.01, 0.1, events=[ThresholdEvent(Condition("src.z", ">", 1.0), "gain.k", 1.0)])
    with pytest.raises(ConfigurationError, match=r"event .* must be \(time, 'fmu.var', value\)"):
        Master(chain, 0.01, 0.1, events=[(0.05, "gain.k")])


def test_parameter_or_external_input_overridden_by_a_connection(chain, cosim_fmus):
    chain.set_parameters("gain", {"u": 1.0})
    with pytest.raises(ConfigurationError, match=r"parameter 'gain.u' sets an input connected to 'src.y'"):
        Master(chain, 0.01, 0.1)
    system = System()
    system.add_fmu("src", cosim_fmus["Source"])
    system.add_fmu("gain", cosim_fmus["Gain"])
    system.connect("src.y", "gain.u")
    with pytest.raises(ConfigurationError, match=r"external input 'gain.u' is connected to 'src.y'"):
        Master(system, 0.01, 0.1, external_inputs={"gain.u": lambda t: 1.0})
    with pytest.raises(ConfigurationError, match=r"'gain.k' is not an input of gain \(its causality is 'parameter'\); inputs of gain: u"):
        Master(system, 0.01, 0.1, external_inputs={"gain.k": lambda t: 1.0})
    with pytest.raises(ConfigurationError, match=r"'src.a0' is not an input of src"):
        Master(system, 0.01, 0.1, external_inputs={"src.a0": ([0, 1], [0, 1])})


def test_external_input_tables_are_validated(cosim_fmus):
    system = System()
    system.add_fmu("integ", cosim_fmus["Integrator"])
    system.add_fmu("echo", cosim_fmus["Echo"])
    with pytest.raises(ConfigurationError, match="table times must be finite and strictly increasing"):
        Master(system, 0.1, 1.0, external_inputs={"integ.u": ([0.0, 0.0], [1.0, 2.0])})
    with pytest.raises(ConfigurationError, match="two 1-D sequences of equal, non-zero length"):
        Master(system, 0.1, 1.0, external_inputs={"integ.u": ([0.0, 1.0], [1.0])})
    with pytest.raises(ConfigurationError, match="'echo.ii' is an Integer input: table values must be integers"):
        Master(system, 0.1, 1.0, external_inputs={"echo.ii": ([0.0, 1.0], [1.0, 1.5])})
    with pytest.raises(ConfigurationError, match="must be a callable u\\(t\\) or a table"):
        Master(system, 0.1, 1.0, external_inputs={"integ.u": 3.0})


def test_record_selection_is_checked(chain, cosim_fmus):
    with pytest.raises(ConfigurationError, match=r"'gain.yy' is not an output of gain \(did you mean 'y'\?\); outputs of gain: y"):
        Master(chain, 0.1, 1.0, record=["gain.yy"])
    with pytest.raises(ConfigurationError, match=r"record pattern 'gain.z\*' matches no output of 'gain'; outputs are: y"):
        Master(chain, 0.1, 1.0, record=["gain.z*"])
    system = System()
    system.add_fmu("echo", cosim_fmus["Echo"])
    with pytest.raises(ConfigurationError, match="cannot record 'echo.s_out': String variables"):
        Master(system, 0.1, 1.0, record=["echo.s_out"])


def test_configuration_errors_load_nothing(chain, monkeypatch):
    """A configuration error is raised before any FMU is extracted or its library loaded.

    The spies replace what every caller reaches (the checked ``extract`` through the loading
    module's attribute, ``FmuInstance.__init__`` on the class), and the second half shows that
    they do see a run's loading, so the first assertion can fail.
    """
    from antislip_fmu.cosim import loading
    from antislip_fmu.cosim.loading import FmuInstance

    calls = []
    monkeypatch.setattr(loading, "extract", lambda *args, **kwargs: calls.append("extract"))
    monkeypatch.setattr(FmuInstance, "__init__", lambda self, *args, **kwargs: calls.append("load"))
    with pytest.raises(ConfigurationError):
        Master(chain, 0.01, 0.1, events=[(0.05, "gain.u", 1.0)])
    assert calls == []
    with pytest.raises(Exception):
        Master(chain, 0.01, 0.1).run()  # a run does extract: the spy records it
    assert calls[:1] == ["extract"]