"""One description, two executors: every shipped scenario and the evaluation cases run the same
in-process (:func:`~antislip_fmu.running.inprocess.run_in_process`) and through the FMUs."""

from __future__ import annotations

import numpy as np
import pytest

from antislip_fmu.files.locations import SCENARIO_DIR
from antislip_fmu.pair.cases import Case
from antislip_fmu.running.evaluation import run_case, run_metrics
from antislip_fmu.running.inprocess import run_in_process
from antislip_fmu.running.runner import run_scenario
from antislip_fmu.scenario import ScenarioError, load_scenario

SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
#: Agreement of the two executors, relative to each column's largest magnitude (Gauss-Seidel).
TOLERANCE = 1e-12


def _assert_same_rows(in_process, through_fmus):
    assert len(in_process) == len(through_fmus)
    compared = [c for c in through_fmus.names if c in in_process.names]
    assert len(compared) >= 30
    worst = {c: float(np.max(np.abs(in_process[c] - through_fmus[c])) / max(1.0, float(np.max(np.abs(through_fmus[c])))))
             for c in compared}
    assert max(worst.values()) <= TOLERANCE, {c: e for c, e in worst.items() if e > TOLERANCE}


@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.slow
def test_every_shipped_scenario_runs_the_same_in_process_and_through_the_fmus(name, fmu_dir):
    scenario = load_scenario(SCENARIO_DIR / f"{name}.toml")
    _assert_same_rows(run_in_process(scenario), run_scenario(scenario, fmu_dir=fmu_dir))


@pytest.mark.parametrize("case", [Case("ice", 1.0, "traction", M=0.09, identify=True, stop_time=1.0),
                                  Case("snow", -1.0, "traction", stop_time=1.0),
                                  Case("paper_snow", 1.0, "traction", encoder_ppr=2000, encoder_phase=0.375, stop_time=1.0)],
                         ids=lambda case: case.name)
@pytest.mark.slow
def test_an_evaluation_case_is_a_scenario_that_the_cli_reproduces(case, fmu_dir):
    """The case's scenario document run through the FMUs gives the same metrics as the evaluation
    table's in-process run, the identified-first part included (``evaluate_from``)."""
    through_fmus = run_scenario(load_scenario(case.document(), name=case.name), fmu_dir=fmu_dir)
    expected = run_case(case)
    metrics = run_metrics(through_fmus)
    assert metrics.keys() <= expected.keys()
    numbers = [k for k, v in metrics.items() if isinstance(v, float)]
    assert {k: metrics[k] for k in numbers} == pytest.approx({k: expected[k] for k in numbers}, rel=1e-12, abs=1e-15)
    assert {k: v for k, v in metrics.items() if k not in numbers} == {k: expected[k] for k in metrics if k not in numbers}
    if case.identify:
        assert through_fmus.scenario.evaluate_from == 7.5 and metrics["distance"] < through_fmus["plant.x"][-1]


def test_the_in_process_loop_refuses_what_it_cannot_run():
    scenario = load_scenario(SCENARIO_DIR / "paper_adaptive.toml")
    jacobi = load_scenario({"scenario": {"stop_time": 0.01, "step_size": 1e-3, "algorithm": "jacobi"},
                            "command": {"type": "constant", "value": 0.3}})
    with pytest.raises(ScenarioError, match="scenario.algorithm: the in-process loop steps Gauss-Seidel"):
        run_in_process(jacobi)
    coarse = load_scenario({"scenario": {"stop_time": 0.01, "step_size": 2e-3}, "command": {"type": "constant", "value": 0.3}})
    with pytest.raises(ScenarioError, match="scenario.step_size: the in-process loop steps at the controller's"):
        run_in_process(coarse)
    assert len(run_in_process(scenario)) == scenario.n_steps + 1


@pytest.mark.slow
def test_the_shipped_identified_first_scenario_is_its_evaluation_case():
    """``antislip run traction_identified_first`` reproduces the evaluation table's row."""
    shipped = load_scenario(SCENARIO_DIR / "traction_identified_first.toml")
    case = Case("ice", 1.0, "traction", M=0.09, identify=True)
    made = load_scenario(case.document())
    for field in ("stop_time", "step_size", "evaluate_from", "command", "road"):
        assert getattr(shipped, field) == getattr(made, field), field
    assert [(i.name, dict(i.parameters)) for i in shipped.instances] == [(i.name, dict(i.parameters)) for i in made.instances]
    assert run_metrics(run_in_process(shipped))["distance_vs_limit"] == run_case(case)["distance_vs_limit"]
