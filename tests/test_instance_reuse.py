"""Reused FMU instances (cosim.instances.InstanceStore) and shared traction limits (pair.truth.PhysicalLimits)
give exactly what fresh instances and a fresh limit give; a failed run's instance and one whose reset fails
are not reused."""

from __future__ import annotations

import copy
import logging
import tempfile
import tomllib
from pathlib import Path

import numpy as np
import pytest

from antislip_fmu.cosim import Master, SimulationError, System
from antislip_fmu.cosim.instances import InstanceStore
from antislip_fmu.pair.truth import PhysicalLimits, physical_limit
from antislip_fmu.running.evaluation import scenario_truth
from antislip_fmu.running.runner import run_scenario
from antislip_fmu.scenario import load_scenario
from antislip_fmu.studies import run_study
from antislip_fmu.studies.table import read_table
from antislip_fmu.timegrid import TimeGrid

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
STUDIES = Path(__file__).resolve().parent / "studies"
STOP_H = 0.001


@pytest.fixture
def private_tempdir(tmp_path, monkeypatch):
    """The runs' private temporary folder inside this test's folder."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def assert_same_columns(fresh, reused):
    """Every recorded column bit for bit equal (np.array_equal), the same columns in the same order."""
    assert fresh.data.dtype.names == reused.data.dtype.names
    for name in fresh.data.dtype.names:
        assert np.array_equal(fresh.data[name], reused.data[name]), name


def traction_document(plant_fmu, controller_fmu, mode, surface):
    """The traction_snow scenario, 0.5 s, with the built FMUs, a controller mode and a surface."""
    document = tomllib.loads((SCENARIOS / "traction_snow.toml").read_text())
    document = copy.deepcopy(document)
    document["scenario"]["stop_time"] = 0.5
    document.setdefault("controller", {})["mode"] = mode
    document.setdefault("plant", {})["surface"] = surface
    document["fmus"] = {"plant": str(plant_fmu), "controller": str(controller_fmu)}
    return document


@pytest.mark.slow
def test_project_fmus_reused_give_the_columns_of_fresh_instances(plant_fmu, controller_fmu, private_tempdir):
    documents = [traction_document(plant_fmu, controller_fmu, "traction", "paper_snow"),
                 traction_document(plant_fmu, controller_fmu, "adaptive", "ice"),
                 traction_document(plant_fmu, controller_fmu, "traction", "paper_snow")]
    fresh = [run_scenario(load_scenario(document)) for document in documents]
    with InstanceStore() as store:
        reused = [run_scenario(load_scenario(document), instances=store) for document in documents]
        assert (store.fresh, store.reused) == (2, 4)  # loaded once, reset twice each
    for before, after in zip(fresh, reused):
        assert_same_columns(before, after)
    assert not np.array_equal(reused[0]["plant.x"], reused[1]["plant.x"])  # the runs do differ
    assert not any(private_tempdir.rglob("*.so"))  # closing the store removed the extracted files


def stop_system(fmus, **parameters):
    system = System()
    system.add_fmu("stop", fmus["Stop"], parameters)
    return system


def run_stop(fmus, store=None, **parameters):
    return Master(stop_system(fmus, **parameters), step_size=STOP_H, stop_time=0.01).run(instances=store)


def test_foreign_fmu_with_incomplete_reset_starts_as_a_fresh_instance(cosim_fmus, private_tempdir):
    """CosimStop's fmi2Reset leaves its parameters as set: the store sets back what the previous run set."""
    runs = [{"t_end": 0.008, "warn_until": 0.003}, {}, {"t_end": 0.008, "warn_until": 0.003}]
    fresh = [run_stop(cosim_fmus, **parameters) for parameters in runs]
    with InstanceStore() as store:
        reused = [run_stop(cosim_fmus, store, **parameters) for parameters in runs]
        assert (store.fresh, store.reused) == (1, 2)
    for before, after in zip(fresh, reused):
        assert_same_columns(before, after)
        assert after.metadata.warnings == before.metadata.warnings
        assert after.metadata.end_reason == before.metadata.end_reason == "terminated by stop"
    assert len(reused[1]) == 6 and len(reused[0]) == 9  # t_end 0.005 s (its start value) and 0.008 s


def failing_system(fmus, t_fail):
    system = System()
    system.add_fmu("src", fmus["Source"])
    system.add_fmu("breaker", fmus["Failing"], {"t_fail": t_fail})
    system.connect("src.y", "breaker.u")
    return system


def test_instances_of_a_failed_run_are_dropped_not_reused(cosim_fmus, private_tempdir):
    with InstanceStore() as store:
        first = Master(failing_system(cosim_fmus, 1e300), step_size=0.01, stop_time=0.1).run(instances=store)
        with pytest.raises(SimulationError, match="failed deliberately"):
            Master(failing_system(cosim_fmus, 0.05), step_size=0.01, stop_time=0.1).run(instances=store)
        assert (store.fresh, store.reused) == (2, 2)  # the failed run reset both
        after = Master(failing_system(cosim_fmus, 1e300), step_size=0.01, stop_time=0.1).run(instances=store)
        assert (store.fresh, store.reused) == (4, 2)  # both instances of the failed run were freed
    assert_same_columns(first, after)


def test_fmu_whose_reset_fails_is_replaced_by_a_fresh_instance(cosim_fmus, private_tempdir, caplog):
    fresh = run_stop(cosim_fmus, fail_reset=True)
    with InstanceStore() as store:
        run_stop(cosim_fmus, store, fail_reset=True)
        with caplog.at_level(logging.WARNING, logger="antislip_fmu.cosim.fmu"):
            reused = run_stop(cosim_fmus, store, fail_reset=True)
        assert (store.fresh, store.reused) == (2, 0)
    assert "stop: not reused, a fresh instance takes its place: FMU instance 'stop' (CosimStop): fmi2Reset " \
           "returned fmi2Error" in caplog.text
    assert_same_columns(fresh, reused)


def test_store_without_reuse_loads_every_run_afresh(cosim_fmus, private_tempdir):
    with InstanceStore(reuse=False) as store:
        run_stop(cosim_fmus, store)
        run_stop(cosim_fmus, store)
        assert (store.fresh, store.reused) == (2, 0)


def test_shared_limit_is_the_limit_of_its_inputs(plant_fmu, controller_fmu):
    """The limit of a run equals physical_limit of its inputs; runs differing only in the controller
    share it, a different surface or command does not."""
    limits = PhysicalLimits()
    scenarios = [load_scenario(traction_document(plant_fmu, controller_fmu, mode, surface))
                 for mode, surface in (("traction", "snow"), ("open_loop", "snow"), ("traction", "ice"))]
    shared = [scenario_truth(scenario, limits)[1] for scenario in scenarios]
    assert (limits.computed, limits.shared) == (2, 1)
    assert shared[0] is shared[1] and shared[2] is not shared[0]
    for scenario, limit in zip(scenarios, shared):
        alone = scenario_truth(scenario)[1]
        for name in ("time", "x", "v", "w", "F", "mu_peak", "tyre_limited"):
            assert np.array_equal(getattr(alone, name), getattr(limit, name)), name
        assert alone.N == limit.N
    grid = TimeGrid.checked(0.0, 0.1, 0.001)
    command = np.full(grid.n_steps + 1, 0.3)
    limits.limit({"M": 0.06}, command, grid)
    limits.limit({"M": 0.06}, np.nextafter(command, 1.0), grid)  # a command one bit away: a limit of its own
    limits.limit({"M": 0.06}, command.copy(), grid)  # the same samples in another array: shared
    assert (limits.computed, limits.shared) == (4, 2)
    assert np.array_equal(limits.limit({"M": 0.06}, command, grid).x, physical_limit({"M": 0.06}, command, grid).x)
    with pytest.raises(ValueError):
        shared[0].x[0] = 1.0  # shared arrays are read-only


@pytest.mark.slow
def test_study_rows_equal_with_and_without_reuse(fmu_dir, tmp_path):
    rows = {}
    for reuse in (False, True):
        report = run_study(STUDIES / "two_modes.toml", tmp_path / f"reuse_{reuse}", workers=1, fmu_dir=fmu_dir,
                           reuse=reuse)
        assert report.ran == report.total and not report.failed
        rows[reuse] = [{k: v for k, v in row.items() if k != "wall_time"}
                       for row in read_table(tmp_path / f"reuse_{reuse}" / "results.parquet")]
    assert repr(rows[True]) == repr(rows[False])
