"""Study files: validation errors, run planning, field paths, the journal (no FMU runs here)."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from antislip_fmu.studies import StudyError, load_study
from antislip_fmu.studies.expand import plan_runs, run_document
from antislip_fmu.scenario.fields import FieldPathError, apply_overrides
from antislip_fmu.studies.table import Journal, check_manifest

STUDIES = Path(__file__).parent / "studies"
HEAD = f"[study]\nbase = '{(STUDIES / 'base.toml').as_posix()}'\n"
VARY_MODE = "[[vary]]\nfield = 'controller.mode'\nvalues = ['open_loop', 'adaptive']\n"


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, field, message", [
    (HEAD + "speed = 3\n" + VARY_MODE, "study.speed", "unknown field; allowed: name, description, base"),
    ("[study]\nname = 'x'\n" + VARY_MODE, "study.base", "is required"),
    ("[study]\nbase = 'nowhere.toml'\n" + VARY_MODE, "study.base", "does not exist"),
    (HEAD, "vary", "is required"),
    (HEAD + "[[vary]]\nfield = 'plant.mass'\nvalues = [0.05]\n", "vary[0].values[0]",
     "plant.mass: unknown parameter; parameters of plant: J, M"),
    (HEAD + "[[vary]]\nfield = 'plant.surface'\nvalues = ['snow', 'gravel']\n", "vary[0].values[1]",
     "plant.surface: plant parameter surface = 'gravel' is not allowed; allowed values: 'paper_snow'"),
    (HEAD + "[[vary]]\nfield = 'plant.M'\ngrid = {start = -0.02, stop = 0.02, num = 3}\n",
     "vary[0].grid (value -0.02)", "plant.M: plant parameter M = -0.02 must be > 0"),
    (HEAD + "[[vary]]\nfield = 'plant.M'\ngrid = {start = 0.02, stop = 0.08, num = 1}\n",
     "vary[0].grid.num", "must be an integer >= 2"),
    (HEAD + "[[vary]]\nfield = 'plant.M'\nvalues = [0.05]\ngrid = {start = 0.02, stop = 0.08, num = 3}\n",
     "vary[0]", "needs exactly one of values"),
    (HEAD + "[[vary]]\nfield = 'plant.M'\nrandom = {distribution = 'uniform', low = 0.03, high = 0.09}\n",
     "study.seed", "is required when a [[vary]] entry draws random values"),
    (HEAD + "samples = 3\n" + VARY_MODE, "study.samples", "needs a [[vary]] entry with random values"),
    (HEAD + "seed = 1\n[[vary]]\nfield = 'plant.M'\nrandom = {distribution = 'beta', low = 0.03}\n",
     "vary[0].random.distribution", "'beta' is not allowed; allowed: uniform, normal, integers, choice"),
    (HEAD + "seed = 1\n[[vary]]\nfield = 'plant.M'\nrandom = {distribution = 'uniform', low = 0.09, high = 0.03}\n",
     "vary[0].random.high", "must be above low"),
    (HEAD + VARY_MODE + VARY_MODE, "vary[1].field", "'controller.mode' is varied already in vary[0]"),
    (HEAD + "[[vary]]\nfield = 'fmus.plant'\nvalues = ['a.fmu']\n", "vary[0].field", "the FMUs of a study are fixed"),
    (HEAD + "[[vary]]\nfield = 'M'\nvalues = [0.05]\n", "vary[0].field", "must name a table and a key"),
    (HEAD + "[[vary]]\nfield = 'road[0].surface'\nvalues = ['ice']\n", "vary[0].field",
     "the scenario has 0 entries in 'road', so road[0] does not exist"),
    (HEAD + VARY_MODE + "[[figures]]\nx = 'plant.M'\ny = 'distance'\n", "figures[0].x",
     "'plant.M' is not a varied field; varied: controller.mode"),
    (HEAD + "[[vary]]\nfield = 'plant.M'\nvalues = [0.05, 0.05]\n", "vary[0].values[1]", "repeats an earlier value"),
    (HEAD + VARY_MODE + "[[tables]]\nrows = ['plant.M']\ncells = 'distance'\n", "tables[0].rows[0]",
     "'plant.M' is not a varied field; varied: controller.mode"),
    (HEAD + VARY_MODE + "[[tables]]\nrows = 'controller.mode'\n", "tables[0].cells", "is required"),
    (HEAD + VARY_MODE + "[[tables]]\nrows = []\ncells = 'distance'\n", "tables[0].rows",
     "must name at least one varied field"),
    (HEAD + VARY_MODE + "[[tables]]\nrows = 'controller.mode'\ncolumns = 'controller.mode'\ncells = 'distance'\n",
     "tables[0].columns", "'controller.mode' is already a row field of this table"),
    (HEAD + VARY_MODE + "[[tables]]\nrows = 'controller.mode'\ncells = ['distance', 'peak_slip']\ndigits = [1]\n",
     "tables[0].digits", "must be an array of 2 integers, one per metric of cells"),
    (HEAD + VARY_MODE + "[[tables]]\nrows = 'controller.mode'\ncells = 'distance'\ndigits = [13]\n",
     "tables[0].digits[0]", "must be an integer from 0 to 12"),
    (HEAD + VARY_MODE + "[[tables]]\nrows = 'controller.mode'\ncells = 'distance'\nwhere = {'plant.M' = 1}\n",
     "tables[0].where.plant.M", "unknown field; allowed: controller.mode"),
    (HEAD + VARY_MODE + "[[tables]]\nrows = 'controller.mode'\ncells = 'distance'\n" * 2, "tables[1].name",
     "'distance' is the name of another entry of tables; names must differ"),
    (HEAD + VARY_MODE + "[[figures]]\nname = '../up'\nx = 'controller.mode'\ny = 'distance'\n", "figures[0].name",
     "'../up' is not a file name"),
    (HEAD + VARY_MODE + "[[tables]]\nname = 'a/b'\nrows = 'controller.mode'\ncells = 'distance'\n", "tables[0].name",
     "'a/b' is not a file name"),
    (HEAD + VARY_MODE + "[[figures]]\nx = 'controller.mode'\ny = 'distnce'\n", "figures[0].y",
     "'distnce' is not a metric of a run (did you mean 'distance'?); metrics: peak_slip, peak_slip_after_0.1s"),
    (HEAD + VARY_MODE + "[[figures]]\nx = 'controller.mode'\ny = ['distance', 'slip']\n", "figures[0].y[1]",
     "'slip' is not a metric of a run"),
    (HEAD + VARY_MODE + "[[tables]]\nrows = 'controller.mode'\ncells = ['distance', 'stoping_distance']\n",
     "tables[0].cells[1]", "'stoping_distance' is not a metric of a run (did you mean 'stopping_distance'?)"),
    (HEAD + VARY_MODE + "[[tables]]\nrows = 'controller.mode'\ncells = 'controller.mode'\n", "tables[0].cells",
     "'controller.mode' is not a metric of a run"),
])
def test_bad_study_files_name_the_file_the_field_and_what_is_allowed(tmp_path, text, field, message):
    path = write(tmp_path, text)
    with pytest.raises(StudyError) as error:
        plan_runs(load_study(path))
    text = str(error.value)
    assert text.startswith(f"{path}: {field}: ") and message in text, text
    assert "\n" not in text


def test_base_scenario_errors_name_the_base_file(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text("[scenario]\nstop_time = 0.05\nstep_size = 1e-3\n[command]\ntype = 'jump'\n")
    path = write(tmp_path, "[study]\nbase = 'base.toml'\n" + VARY_MODE)
    with pytest.raises(Exception) as error:
        load_study(path)
    assert str(error.value).startswith(f"{base}: command.type: 'jump' is not allowed"), error.value


def test_plan_is_the_product_of_lists_and_grids_times_the_random_draws():
    study = load_study(STUDIES / "modes_masses_gains.toml")
    runs = plan_runs(study)
    assert len(runs) == 12 and [r.run_id for r in runs] == [f"{k:04d}" for k in range(12)]
    gains = np.random.default_rng(12).uniform(0.5, 3.0, 2)  # the same generator, called independently
    expected = [(mode, mass, gain) for mode, mass in itertools.product(["open_loop", "fixed", "adaptive"], [0.04, 0.08])
                for gain in gains]
    assert [tuple(r.overrides.values()) for r in runs] == expected
    assert [r.sample for r in runs] == [0, 1] * 6
    assert plan_runs(load_study(STUDIES / "modes_masses_gains.toml")) == runs  # deterministic


def test_grids_linear_integer_and_log(tmp_path):
    path = write(tmp_path, HEAD + "[[vary]]\nfield = 'plant.noise_seed'\ngrid = {start = 1, stop = 7, num = 4}\n"
                                  "[[vary]]\nfield = 'controller.K_fb'\ngrid = {start = 0.1, stop = 10.0, num = 3, "
                                  "spacing = 'log'}\n")
    study = load_study(path)
    assert study.variations[0].values == (1, 3, 5, 7) and all(type(v) is int for v in study.variations[0].values)
    np.testing.assert_allclose(study.variations[1].values, [0.1, 1.0, 10.0], rtol=1e-12)
    assert len(plan_runs(study)) == 12


def test_run_document_sets_fields_by_path_and_leaves_the_base_alone():
    base = {"scenario": {"stop_time": 1.0}, "road": [{"surface": "ice", "at_time": 0.5}], "fmus": {"plant": "x"}}
    changed = apply_overrides(base, {"plant.M": 0.09, "road[0].surface": "snow", "scenario.stop_time": 2.0})
    assert changed == {"scenario": {"stop_time": 2.0}, "road": [{"surface": "snow", "at_time": 0.5}],
                       "fmus": {"plant": "x"}, "plant": {"M": 0.09}}
    assert base["road"][0]["surface"] == "ice" and "plant" not in base
    with pytest.raises(FieldPathError, match="before 'x' is not a table"):
        apply_overrides(base, {"scenario.stop_time.x": 1})
    study = load_study(STUDIES / "modes_masses_gains.toml")
    assert "fmus" not in run_document(study, {"plant.M": 0.05})


def test_journal_drops_a_line_cut_by_a_kill_and_refuses_duplicates(tmp_path):
    path = tmp_path / "runs.jsonl"
    journal = Journal(path)
    journal.append({"run_id": "0000", "status": "ok"})
    journal.append({"run_id": "0001", "status": "failed"})
    with open(path, "a") as handle:
        handle.write('{"run_id": "0002", "sta')  # the driver was killed while writing
    reopened = Journal(path)
    assert list(reopened.rows) == ["0000", "0001"]
    reopened.append({"run_id": "0002", "status": "ok"})
    assert [json.loads(line)["run_id"] for line in path.read_text().splitlines()] == ["0000", "0001", "0002"]
    with pytest.raises(ValueError, match="in the journal already"):
        reopened.append({"run_id": "0001", "status": "ok"})
    path.write_text(path.read_text() + '{"run_id": "0001", "status": "ok"}\n')
    with pytest.raises(StudyError, match="line 4: run 0001 is written twice"):
        Journal(path)


def test_journal_lets_a_lost_run_be_written_again_once(tmp_path):
    path = tmp_path / "runs.jsonl"
    journal = Journal(path)
    journal.append({"run_id": "0000", "status": "lost", "error": "KilledWorker: ..."})
    journal.append({"run_id": "0001", "status": "failed"})
    assert [k for k in ("0000", "0001") if Journal(path).may_write(k)] == ["0000"]  # a failed run stays failed
    reopened = Journal(path)
    reopened.append({"run_id": "0000", "status": "ok"})
    assert Journal(path).rows["0000"]["status"] == "ok"  # the later line takes the lost one's place
    with pytest.raises(ValueError, match="in the journal already"):
        reopened.append({"run_id": "0000", "status": "ok"})
    path.write_text(path.read_text() + '{"run_id": "0000", "status": "ok"}\n')
    with pytest.raises(StudyError, match="line 4: run 0000 is written twice"):
        Journal(path)


def test_an_output_folder_belongs_to_one_study(tmp_path):
    check_manifest(tmp_path / "out", {"runs": [{"run_id": "0000", "values": {"plant.M": 0.05}}]}, "a.toml")
    check_manifest(tmp_path / "out", {"runs": [{"run_id": "0000", "values": {"plant.M": 0.05}}]}, "a.toml")
    with pytest.raises(StudyError, match="holds the results of a different study"):
        check_manifest(tmp_path / "out", {"runs": [{"run_id": "0000", "values": {"plant.M": 0.06}}]}, "b.toml")


def test_summary_table_marks_failed_and_missing_cells_and_unknown_metrics():
    """Synthetic records: a cell whose runs all failed reads 'failed', a combination without a run '-',
    a row without any run is left out, and a metric that no run reports reads nan with a note."""
    from antislip_fmu.studies.pivot import summary_table
    from antislip_fmu.studies.study import TableSpec

    records = [
        {"status": "ok", "m": "a", "u": 0.3, "s": "ice", "distance": 1.23456},
        {"status": "failed", "m": "b", "u": 0.3, "s": "ice"},
        {"status": "ok", "m": "a", "u": 1.0, "s": "ice", "distance": 2.0},
        {"status": "ok", "m": "a", "u": 1.0, "s": "ice", "distance": 2.5},
        {"status": "ok", "m": "b", "u": 1.0, "s": "snow", "distance": 3.0},
    ]
    spec = TableSpec(name="t", rows=("u", "s"), columns="m", cells=("distance", "slip"), digits=(2, 1))
    text, notes = summary_table(spec, records, "study")
    assert text.splitlines()[:3] == ["# study: t", "", "cells: distance / slip; columns: m"]
    assert [line for line in text.splitlines() if line.startswith("|")] == [
        "| u | s | a | b |", "|---|---|---|---|",
        "| 0.3 | ice | 1.23 / nan | failed |",
        "| 1 | ice | 2.00..2.50 / nan | - |",
        "| 1 | snow | - | 3.00 / nan |",
    ]  # (0.3, snow) has no run: no row
    assert notes == ["table t: no run has the metric 'slip'; its entries read nan"]
    only_a = TableSpec(name="t", rows=("s",), cells=("distance",), digits=(1,), where={"m": "a"})
    lines = summary_table(only_a, records)[0].splitlines()
    assert lines[0] == "# t (m = a)" and lines[-1] == "| ice | 1.2..2.5 |"


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[1] / "scenarios" / "studies").glob("*.toml")),
                         ids=lambda p: p.stem)
def test_every_shipped_study_loads_and_plans(path):
    """The shipped study files are valid: their base scenario, fields, values, figures and tables."""
    study = load_study(path)
    runs = plan_runs(study)
    assert len(runs) == int(np.prod([len(v.values) for v in study.variations]))


def test_the_metrics_a_study_may_name_are_those_compute_metrics_may_report(monkeypatch):
    """running.metrics.METRICS is the one list: compute_metrics refuses to report a name it lacks
    (so a new metric cannot be missed by the study files' check), and reports only names in it."""
    from antislip_fmu.running import metrics as metrics_module

    time = np.arange(101) * 1e-3
    result = np.zeros(101, dtype=[(name, float) for name in ("time", "plant.slip", "plant.v", "plant.x",
                                                              "controller.v_hat")])
    result["time"], result["plant.v"], result["plant.x"] = time, 0.1 + time, time
    assert set(metrics_module.compute_metrics(result, {})) <= set(metrics_module.METRICS)
    monkeypatch.delitem(metrics_module.METRICS, "distance")
    with pytest.raises(KeyError, match="distance not declared in METRICS"):
        metrics_module.compute_metrics(result, {})
