"""Figures that tell the truth: the friction peak follows the surface, events are marked, u_r and u
are drawn, estimates that never moved read "not estimated", no empty panels, a zoom on the start."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest

from antislip_fmu.cosim import Result, ResultMetadata
from antislip_fmu.running.metrics import compute_metrics
from antislip_fmu.running.plots import START_WINDOW, scenario_figures

TRUE = {"Kt": 0.07154, "J": 4e-5, "B": 2.48e-5, "M": 0.06, "N": 0.7, "slip_peak": 0.0995}


def synthetic(columns: dict[str, np.ndarray], events=()) -> Result:
    """A result of 1 s at 1 ms with the given columns and fired events."""
    time = np.arange(1001) * 1e-3
    data = np.zeros(len(time), dtype=[("time", float)] + [(name, float) for name in columns])
    data["time"] = time
    for name, values in columns.items():
        data[name] = values
    metadata = ResultMetadata("gauss-seidel", ("plant", "controller"), 1e-3, 0.0, 1.0, 1000, n_rows=1001,
                              complete=True, end_reason="stop time", events=list(events))
    return Result(data, metadata)


@pytest.fixture
def figures_of():
    made = []

    def make(result, true=TRUE):
        figures = scenario_figures(result, true, "test")
        made.extend(figures.values())
        return figures

    yield make
    for figure in made:
        plt.close(figure)


def test_the_friction_peak_follows_the_surface_and_events_are_marked(figures_of):
    t = np.arange(1001) * 1e-3
    peak = np.where(t < 0.6, 0.0995, 0.39)
    result = synthetic({"plant.slip": 0.05 + 0 * t, "plant.slip_peak": peak},
                       [{"time": 0.6, "kind": "timed", "event": "at t=0.6 s set plant.surface = 'ice'",
                         "target": "plant.surface", "value": "ice"}])
    ax = figures_of(result)["slip"].axes[0]
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == "friction peak of the surface"]
    np.testing.assert_array_equal(line.get_ydata(), peak)
    assert any(text.get_text() == "ice" for text in ax.texts)
    marks = [ln for ln in ax.get_lines() if list(ln.get_xdata()) == [0.6, 0.6]]
    assert len(marks) == 1


def test_command_and_drive_voltage_have_their_own_panel(figures_of):
    t = np.arange(1001) * 1e-3
    figures = figures_of(synthetic({"controller.u_r": 0.3 + 0 * t, "controller.u": 0.25 + 0 * t}))
    labels = {ln.get_label() for ln in figures["voltages"].axes[0].get_lines()}
    assert labels == {"command $u_r$", "drive voltage $u$"}


def test_estimates_that_never_moved_read_not_estimated(figures_of):
    t = np.arange(1001) * 1e-3
    columns = {"controller.J_hat": 4e-5 + 0 * t, "controller.B_hat": 2.48e-5 * (1 - 0.1 * t),
               "controller.M_hat": 0.06 + 0 * t}
    result = synthetic(columns)
    ax = figures_of(result)["estimates"].axes[0]
    assert [ln.get_label() for ln in ax.get_lines()] == ["$\\hat B / B$"]  # no flat 100 % lines
    assert any("not estimated" in text.get_text() and "\\hat J" in text.get_text() for text in ax.texts)
    metrics = compute_metrics(result, TRUE)
    assert metrics["not_estimated"] == ["J_hat", "M_hat"]
    assert "final_error_J_hat" not in metrics and metrics["final_error_B_hat"] == pytest.approx(-10.0)


def test_a_reduced_output_gives_fewer_panels_never_empty_ones(figures_of):
    t = np.arange(1001) * 1e-3
    figures = figures_of(synthetic({"plant.v": t, "plant.v_w": 1.1 * t}))
    assert set(figures) == {"speeds", "overview", "start"}
    visible = [ax for ax in figures["overview"].axes if ax.get_visible()]
    assert len(visible) == 1 and visible[0].get_lines()


def test_the_start_figure_zooms_on_the_first_tenth_of_a_second(figures_of):
    t = np.arange(1001) * 1e-3
    figures = figures_of(synthetic({"plant.v": t, "plant.v_w": 1.1 * t}))
    ax = [ax for ax in figures["start"].axes if ax.get_visible()][0]
    assert ax.get_xlim() == (0.0, START_WINDOW)
    low, high = ax.get_ylim()
    assert low < 0.0 + 1e-9 and 0.11 <= high < 0.2  # fitted to the window, not to the whole run


def test_other_fmus_get_one_panel_of_signals_per_instance(figures_of):
    t = np.arange(1001) * 1e-3
    figures = figures_of(synthetic({"src.y": t, "integ.x": t * t}), true={})
    assert set(figures) == {"signals_integ", "signals_src", "overview", "start"}
