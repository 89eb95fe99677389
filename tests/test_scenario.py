"""Scenario files: schema validation with clear errors, typed commands, property tests of the loader."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from antislip_fmu.scenario.signals import PulseCommand, RampCommand, StepCommand, TableCommand
from antislip_fmu.pair import Pair
from antislip_fmu.scenario import ScenarioError, load_scenario

DEFAULT_CONNECTIONS = Pair("plant", "controller").connections()

BASE = {
    "scenario": {"stop_time": 0.01, "step_size": 1e-3},
    "command": {"type": "step", "amplitude": 0.3},
}


def with_changes(**sections):
    data = copy.deepcopy(BASE)
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key].update(value)
        else:
            data[key] = value
    return data


def test_minimal_scenario_has_the_documented_defaults():
    s = load_scenario(BASE, "minimal")
    assert (s.name, s.algorithm, s.order, s.n_steps) == ("minimal", "gauss-seidel", ("plant", "controller"), 10)
    assert s.connections == DEFAULT_CONNECTIONS
    assert s.output is None and s.road == () and s.events == ()


@pytest.mark.parametrize("data, field, text", [
    (with_changes(scenario={"stop_tme": 1.0}), "scenario.stop_tme",
     "unknown field (did you mean 'stop_time'?); allowed: algorithm"),
    (with_changes(scenario={"stop_time": "2"}), "scenario.stop_time", "must be a number, got string '2'"),
    (with_changes(scenario={"stop_time": -1.0}), "scenario.stop_time", "must be > 0"),
    (with_changes(scenario={"stop_time": 0.0105}), "scenario.stop_time", "not a whole number of steps"),
    (with_changes(scenario={"algorithm": "newton"}), "scenario.algorithm", "allowed: gauss-seidel, jacobi"),
    (with_changes(scenario={"order": ["plant"]}), "scenario.order", "exactly once"),
    (with_changes(plant={"surface": "mud"}), "plant.surface", "allowed values: 'paper_snow'"),
    (with_changes(plant={"M": -0.06}), "plant.M", "M = -0.06 must be > 0"),
    (with_changes(plant={"mass": 0.06}), "plant.mass", "unknown parameter; parameters of plant: J, M"),
    (with_changes(plant={"M": True}), "plant.M", "must be a number, got boolean"),
    (with_changes(command={"type": "sine"}), "command.type", "allowed: constant, step, pulse, ramp, table"),
    ({**BASE, "command": {"type": "pulse", "amplitude": 0.3}}, "command.width", "is required"),
    ({**BASE, "command": {"type": "ramp", "start": 1.0, "end": 0.5, "final": 1.0}}, "command.end", "after"),
    ({**BASE, "command": {"type": "table", "times": [0, 1], "values": [1]}}, "command.values", "as many"),
    ({**BASE, "command": {"type": "step", "amplitude": 0.3, "width": 1.0}}, "command.width", "unknown field"),
    (with_changes(road=[{"surface": "ice"}]), "road[0]", "exactly one of at_time"),
    (with_changes(scenario={"evaluate_from": 0.0105}), "scenario.evaluate_from", "communication point"),
    (with_changes(scenario={"evaluate_from": 0.01}), "scenario.evaluate_from", "must be before scenario.stop_time"),
    (with_changes(scenario={"evaluate_from": 0.005}, road=[{"surface": "ice", "at_distance": 0.1}]),
     "road[0].at_distance", "cannot be combined with scenario.evaluate_from"),
    (with_changes(road=[{"surface": "gravel", "at_time": 0.005}]), "road[0].surface", "allowed"),
    (with_changes(events=[{"time": 0.005, "set": "wheel.N", "value": 1.0}]), "events[0].set", "instance one of"),
    (with_changes(events=[{"when": "plant.x => 1", "set": "plant.N", "value": 1.0}]), "events[0].when", "look like"),
    (with_changes(events=[{"time": 0.005, "set": "plant.N", "value": -1.0}]), "events[0].value", "N = -1.0 must be > 0"),
    (with_changes(scenario={"step_size": 0.5e-3, "stop_time": 0.01}), "scenario.step_size",
     "the controller samples at T = 0.001 s: the communication step must be T or a whole multiple of it"),
    (with_changes(controller={"J0": 1.0}), "controller", "J0 = 1.0 must lie in [J_min, J_max]"),
    (with_changes(events=[{"time": 0.0, "set": "controller.J_min", "value": 1e-4}]), "controller",
     "J0 = 4e-05 must lie in [J_min, J_max]"),
    (with_changes(events=[{"when": "plant.x>=0.0001", "set": "plant.N", "value": 0.8}],
                  scenario={"algorithm": "gauss_seidel"}), "scenario.algorithm", "(did you mean 'gauss-seidel'?)"),
    (with_changes(plant={"surfce": "ice"}), "plant.surfce", "unknown parameter (did you mean 'surface'?)"),
    (with_changes(connections=[{"from": "plant.w"}]), "connections[0].to", "is required"),
    (with_changes(fmus={"plant": "plant.zip"}), "fmus.plant", "must be an .fmu file"),
    (with_changes(output={"variables": []}), "output.variables", "non-empty"),
    (with_changes(extra={"x": 1}), "extra", "unknown field"),
])
def test_bad_scenarios_name_the_field_and_what_is_allowed(data, field, text):
    with pytest.raises(ScenarioError) as info:
        load_scenario(data)
    message = str(info.value)
    assert message.startswith("<mapping>: ")
    assert f" {field}: " in message or f": {field}:" in message, message
    assert text in message, message


def test_file_errors_name_the_file(tmp_path):
    missing = tmp_path / "missing.toml"
    with pytest.raises(ScenarioError, match="missing.toml: no such scenario file"):
        load_scenario(missing)
    broken = tmp_path / "broken.toml"
    broken.write_text("[scenario\nstop_time = 1")
    with pytest.raises(ScenarioError, match="broken.toml: not valid TOML"):
        load_scenario(broken)
    typo = tmp_path / "typo.toml"
    typo.write_text("[scenario]\nstop_time = -2.0\nstep_size = 1e-3\n[command]\ntype = 'step'\namplitude = 0.3\n")
    with pytest.raises(ScenarioError, match=r"typo.toml: scenario.stop_time: must be > 0"):
        load_scenario(typo)


def test_commands_sample_on_the_grid():
    t = np.arange(11) * 0.1
    assert np.array_equal(StepCommand(amplitude=0.3, start=0.5).sample(t), np.where(t >= 0.5 - 1e-12, 0.3, 0.0))
    pulse = PulseCommand(amplitude=1.0, start=0.2, width=0.3).sample(t)
    assert pulse.tolist() == [0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0]
    ramp = RampCommand(start=0.0, end=1.0, initial=0.0, final=2.0).sample(t)
    np.testing.assert_allclose(ramp, 2 * t)
    hold = TableCommand(times=(0.0, 0.35), values=(1.0, -1.0), interpolation="hold").sample(t)
    assert hold.tolist() == [1, 1, 1, 1, -1, -1, -1, -1, -1, -1, -1]
    linear = TableCommand(times=(0.0, 1.0), values=(0.0, 1.0)).sample(t)
    np.testing.assert_allclose(linear, t)


def test_a_command_is_a_typed_object_built_from_its_declaration():
    scenario = load_scenario({**BASE, "command": {"type": "pulse", "amplitude": 0.3, "width": 0.5}})
    assert scenario.command == PulseCommand(amplitude=0.3, width=0.5)
    assert scenario.command_target == "controller.u_r"


def test_conditions_parse_with_or_without_spaces_and_stay_parsed():
    """``when = "plant.x>=0.0001"`` is the same condition as with spaces, parsed once at load."""
    for text in ("plant.x>=0.0001", "plant.x >= 0.0001", "  plant.x>= 1e-4 "):
        scenario = load_scenario(with_changes(events=[{"when": text, "set": "plant.N", "value": 0.8}]))
        condition = scenario.events[0].event.condition
        assert (condition.variable, condition.operator, condition.threshold) == ("plant.x", ">=", 1e-4)


def test_fmus_naming_both_instances_keeps_the_pair(plant_fmu, controller_fmu):
    """``[fmus]`` naming plant and controller: still the AntiSlip pair, with those files."""
    scenario = load_scenario({**BASE, "fmus": {"plant": str(plant_fmu), "controller": str(controller_fmu)}})
    assert [(i.name, i.model) for i in scenario.instances] == [("plant", "AntiSlipPlant"),
                                                               ("controller", "AntiSlipController")]
    assert scenario.connections == DEFAULT_CONNECTIONS


def test_the_pair_is_recognised_by_model_name_whatever_its_instances_are_called(plant_fmu, controller_fmu):
    """Instances ``car`` and ``ecu`` running the project's FMUs are the pair: its closed loop, command
    target, parameter checks and road apply to them by their names."""
    doc = {"scenario": {"stop_time": 0.01, "step_size": 1e-3}, "fmus": {"car": str(plant_fmu), "ecu": str(controller_fmu)},
           "command": {"type": "constant", "value": 0.3}, "car": {"encoder_ppr": 2000},
           "road": [{"at_time": 0.005, "surface": "ice"}]}
    scenario = load_scenario(doc)
    assert scenario.pair == Pair("car", "ecu") and scenario.command_target == "ecu.u_r"
    assert scenario.connections == Pair("car", "ecu").connections()
    assert scenario.instance("ecu").parameters["speed_sensor"] == "encoder"  # follows the plant's encoder
    assert scenario.run_events()[0][1].target == "car.surface"
    with pytest.raises(ScenarioError, match=r"car\.M: .*must be > 0"):
        load_scenario({**doc, "car": {"M": -1.0}})


def test_a_foreign_fmu_named_plant_is_checked_against_its_own_model_description(cosim_fmus, fmu_dir):
    """An instance called ``plant`` that runs another FMU is not taken for the AntiSlip plant: its
    values are checked against that FMU's variables (and the pair's defaults do not apply)."""
    from antislip_fmu.running.runner import run_scenario

    doc = {"scenario": {"stop_time": 0.01, "step_size": 1e-3}, "fmus": {"plant": str(cosim_fmus["Gain"])},
           "plant": {"k": 2.0}, "command": {"type": "constant", "value": 1.0, "target": "plant.u"}}
    scenario = load_scenario(doc)
    assert scenario.models == {"plant": "CosimGain"} and scenario.pair is None and scenario.plant is None
    result = run_scenario(scenario, fmu_dir=fmu_dir)
    assert result["plant.y"][-1] == 2.0
    with pytest.raises(ScenarioError, match=r"plant\.M: FMU instance 'plant' \(CosimGain\.fmu\) has no variable 'M'; .*parameters: k"):
        run_scenario(load_scenario({**doc, "plant": {"M": 0.09}}), fmu_dir=fmu_dir)
    with pytest.raises(ScenarioError, match="connections: are required: the instances .*plant runs CosimGain"):
        load_scenario({**doc, "fmus": {"plant": str(cosim_fmus["Gain"]), "controller": str(fmu_dir / "AntiSlipController.fmu")}})


def test_other_fmus_take_their_instances_connections_and_command_target_from_the_file(cosim_fmus):
    a, b = str(cosim_fmus["Source"]), str(cosim_fmus["Gain"])
    scenario = load_scenario({"scenario": {"stop_time": 0.01, "step_size": 1e-3},
                              "fmus": {"src": a, "gain": b}, "gain": {"k": 2.0},
                              "connections": [{"from": "src.y", "to": "gain.u"}],
                              "command": {"type": "constant", "value": 1.0, "target": "src.a0"}})
    assert [i.name for i in scenario.instances] == ["src", "gain"] and scenario.order == ("src", "gain")
    assert scenario.instance("gain").parameters == {"k": 2.0} and scenario.command_target == "src.a0"
    with pytest.raises(ScenarioError, match="command.target: is required when the instances are not the AntiSlip"):
        load_scenario({"scenario": {"stop_time": 0.01, "step_size": 1e-3}, "fmus": {"src": a},
                       "command": {"type": "constant", "value": 1.0}})


def test_a_file_nested_5000_levels_deep_is_refused_in_one_line(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("[scenario]\nstop_time = 0.01\nstep_size = 1e-3\n[plant]\nM = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: ") and "nested too deeply" in str(info.value)
    assert len(str(info.value).splitlines()) == 1
    deep: dict = {}
    for _ in range(5000):
        deep = {"x": deep}
    with pytest.raises(ScenarioError, match="nested too deeply"):
        load_scenario({**BASE, "plant": deep})


def test_shipped_scenarios_load():
    from antislip_fmu.running.demo import SCENARIO_DIR

    names = {p.stem for p in SCENARIO_DIR.glob("*.toml")}
    assert {"paper_open_loop", "paper_adaptive", "mass_plus_50", "surface_change", "dry_asphalt", "braking"} <= names
    for path in SCENARIO_DIR.glob("*.toml"):
        scenario = load_scenario(path)
        assert scenario.name == path.stem


# -- property-based: the loader never lets a raw exception through --------------------------------

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10, 10), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=8), st.sampled_from(["plant.x >= 1", "ice", "pulse", "gauss-seidel", "plant.w"]))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=8)
field_names = st.sampled_from(["stop_time", "step_size", "algorithm", "order", "type", "amplitude", "width",
                               "start", "times", "values", "surface", "M", "mode", "at_time", "at_distance",
                               "set", "value", "when", "time", "from", "to", "variables", "name"])
sections = st.dictionaries(field_names, values, max_size=4)
documents = st.dictionaries(st.sampled_from(["scenario", "command", "plant", "controller", "road", "events",
                                             "connections", "fmus", "output", "junk"]),
                            st.one_of(sections, st.lists(sections, max_size=2), values), max_size=5)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(documents)
@pytest.mark.slow
def test_loader_never_raises_anything_but_scenario_error(document):
    try:
        load_scenario(document)
    except ScenarioError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(["scenario", "command"]), field_names, values)
@pytest.mark.slow
def test_mutating_a_valid_scenario_gives_a_scenario_or_a_scenario_error(section, key, value):
    document = copy.deepcopy(BASE)
    document[section][key] = value
    try:
        load_scenario(document)
    except ScenarioError:
        pass


def test_a_stop_time_of_more_steps_than_a_run_may_have_is_refused():
    """Found by the property test: 1.8e305 s at 1 ms overflowed the step count."""
    from antislip_fmu.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"scenario\.stop_time: .* the most one run may have"):
        load_scenario({"scenario": {"stop_time": 1.797693134862316e+305, "step_size": 1e-3}})
