"""Figures of a closed-loop result that mirror the paper's Figs. 6-12, and a side-by-side comparison.

Every function returns matplotlib figures and never shows them (the Agg backend is used, so no
display is needed); :func:`save_figures` writes PNG files atomically. Callers close the figures
(``matplotlib.pyplot.close(fig)``) when done; :func:`save_figures` does it for them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from .cosim.recording import atomic_write  # noqa: E402


def _has(result, name: str) -> bool:
    names = result.dtype.names if hasattr(result, "dtype") else result.names
    return name in names


def _plot(ax, result, name: str, label: str, scale: float = 1.0, **style) -> None:
    if _has(result, name):
        ax.plot(result["time"], np.asarray(result[name]) * scale, label=label, **style)


def _finish(ax, ylabel: str, title: str | None = None) -> None:
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")


def draw_speeds(ax, result) -> None:
    """Wheel speed r w, vehicle speed v and its estimate v_hat [m/s] (paper Figs. 6 and 10)."""
    _plot(ax, result, "plant.v_w", "wheel speed $v_w = r\\omega$")
    _plot(ax, result, "plant.v", "vehicle speed $v$")
    _plot(ax, result, "controller.v_hat", "estimated vehicle speed $\\hat v$", linestyle="--")
    _finish(ax, "speed [m/s]", "Wheel and vehicle speed")


def draw_slip(ax, result, slip_peak: float | None = None) -> None:
    """Slip ratio of the plant and the controller's estimate [-] (paper Figs. 7 and 11)."""
    _plot(ax, result, "plant.slip", "slip ratio $\\lambda$")
    _plot(ax, result, "controller.slip_hat", "estimated slip $\\hat\\lambda$", linestyle="--", alpha=0.8)
    if slip_peak is not None:
        ax.axhline(slip_peak, color="grey", linestyle=":", label=f"friction peak $\\lambda$ = {slip_peak:.3f}")
    _finish(ax, "slip ratio $\\lambda$ [-]", "Slip ratio")


def draw_torque(ax, result, Kt: float) -> None:
    """Drive torque K_t i [N m] (paper Fig. 8)."""
    _plot(ax, result, "plant.i", "drive torque $\\tau = K_t i$", scale=Kt)
    _finish(ax, "torque [N m]", "Drive torque")


def draw_disturbance(ax, result) -> None:
    """Disturbance torque tau_f and the observer's estimate [N m] (paper Fig. 9)."""
    _plot(ax, result, "plant.tau_f", "disturbance $\\tau_f$")
    _plot(ax, result, "controller.tau_f_hat", "observer estimate $\\hat\\tau_f$", linestyle="--", alpha=0.8)
    _finish(ax, "torque [N m]", "Disturbance torque")


def draw_estimates(ax, result, true: Mapping[str, float]) -> None:
    """Estimated parameters relative to their true values [%] (paper Fig. 12)."""
    for estimate, name, symbol in (("controller.J_hat", "J", "\\hat J"), ("controller.B_hat", "B", "\\hat B"),
                                   ("controller.M_hat", "M", "\\hat M")):
        if _has(result, estimate) and true.get(name):
            ax.plot(result["time"], 100.0 * np.asarray(result[estimate]) / true[name], label=f"${symbol} / {name}$")
    ax.axhspan(97, 103, color="green", alpha=0.1, label="$\\pm$3 %")
    _finish(ax, "estimate / true value [%]", "Estimated parameters")


def scenario_figures(result, plant_parameters: Mapping[str, Any], title: str = "") -> dict[str, Any]:
    """One figure per quantity of the paper's Figs. 6-12, plus an overview with all of them.

    Args:
        result: recorded result with ``time``, ``plant.*``, ``controller.*`` columns.
        plant_parameters: the true plant parameters (``Kt``, ``J``, ``B``, ``M``; ``slip_peak``
            optional, for the reference line on the slip figure).
        title: scenario name shown on every figure.

    Returns:
        ``{file stem: figure}``: ``speeds``, ``slip``, ``torque``, ``disturbance``, ``estimates``,
        ``overview``.
    """
    slip_peak = plant_parameters.get("slip_peak")
    drawers = {
        "speeds": lambda ax: draw_speeds(ax, result),
        "slip": lambda ax: draw_slip(ax, result, slip_peak),
        "torque": lambda ax: draw_torque(ax, result, float(plant_parameters["Kt"])),
        "disturbance": lambda ax: draw_disturbance(ax, result),
        "estimates": lambda ax: draw_estimates(ax, result, plant_parameters),
    }
    figures = {}
    for stem, draw in drawers.items():
        fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
        draw(ax)
        if title:
            fig.suptitle(title)
        figures[stem] = fig
    fig, axes = plt.subplots(3, 2, figsize=(12, 10), layout="constrained")
    for ax, draw in zip(axes.flat, drawers.values()):
        draw(ax)
    axes.flat[-1].set_visible(False)
    if title:
        fig.suptitle(title)
    figures["overview"] = fig
    return figures


def comparison_figure(results: Mapping[str, Any], plant_parameters: Mapping[str, Any]):
    """Side-by-side columns (one per result label) of speeds, slip and drive torque."""
    labels = list(results)
    fig, axes = plt.subplots(3, len(labels), figsize=(6 * len(labels), 10), layout="constrained",
                             sharex=True, squeeze=False)
    for column, label in enumerate(labels):
        result = results[label]
        draw_speeds(axes[0, column], result)
        draw_slip(axes[1, column], result, plant_parameters.get("slip_peak"))
        draw_torque(axes[2, column], result, float(plant_parameters["Kt"]))
        axes[0, column].set_title(f"{label}: wheel and vehicle speed")
    for row in range(3):  # same scale across a row, so the columns compare at a glance
        low = min(ax.get_ylim()[0] for ax in axes[row])
        high = max(ax.get_ylim()[1] for ax in axes[row])
        for ax in axes[row]:
            ax.set_ylim(low, high)
    return fig


def save_figures(figures: Mapping[str, Any], folder: str | os.PathLike, dpi: int = 110) -> list[Path]:
    """Write each figure to ``folder/<stem>.png`` atomically, close it, and return the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem, fig in figures.items():
        path = folder / f"{stem}.png"
        with atomic_write(path, "wb") as handle:
            fig.savefig(handle, format="png", dpi=dpi)
        plt.close(fig)
        paths.append(path)
    return paths
