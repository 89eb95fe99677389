"""Figures of a run that mirror the paper's Figs. 6-12, a zoom on the start, and a comparison.

Every function returns matplotlib figures and never shows them (the Agg backend is used, so no
display is needed); :func:`save_figures` writes PNG files atomically and closes them.

What the figures promise:

* a panel is drawn only if its columns were recorded (a reduced ``[output]`` gives fewer panels,
  never empty ones); a run of other FMUs gets one panel of signals per instance;
* the friction-peak line follows the surface (the recorded ``plant.slip_peak``), and every fired
  event -- surface changes included -- is marked by a dotted vertical line and named;
* the command ``u_r`` and the drive voltage ``u`` have their own panel;
* an estimate that never left its initial guess is written "not estimated" instead of drawn as a
  flat 100 % line inside the +-3 % band;
* ``start`` zooms on the first 0.1 s, where the wheel spins up.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from ..files.atomic import atomic_write  # noqa: E402
from .metrics import ESTIMATES, was_estimated  # noqa: E402

#: Length of the zoom on the start of a run [s].
START_WINDOW = 0.1


def _has(result, *names: str) -> bool:
    return any(name in result.dtype.names for name in names)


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


def mark_events(ax, result, until: float | None = None) -> None:
    """A dotted vertical line and a short label at every fired event (surface changes included),
    up to the time ``until`` [s] (default: all)."""
    metadata = getattr(result, "metadata", None)
    for event in getattr(metadata, "events", None) or ():
        if until is not None and event["time"] > until:
            continue
        target, value = event.get("target", ""), event.get("value", "")
        label = f"{value}" if target == "plant.surface" else f"{target.split('.', 1)[-1]} = {value}"
        ax.axvline(event["time"], color="black", linestyle=":", linewidth=0.8, alpha=0.7)
        note = ax.annotate(label, (event["time"], 1.0), xycoords=("data", "axes fraction"), xytext=(2, -2),
                           textcoords="offset points", fontsize="x-small", rotation=90, va="top", ha="left")
        note.set_in_layout(False)


def draw_speeds(ax, result) -> None:
    """Wheel speed r w, vehicle speed v and its estimate v_hat [m/s] (paper Figs. 6 and 10)."""
    _plot(ax, result, "plant.v_w", "wheel speed $v_w = r\\omega$")
    _plot(ax, result, "plant.v", "vehicle speed $v$")
    _plot(ax, result, "controller.v_hat", "estimated vehicle speed $\\hat v$", linestyle="--")
    _finish(ax, "speed [m/s]", "Wheel and vehicle speed")


def draw_slip(ax, result, slip_peak: float | None = None) -> None:
    """Slip ratio of the plant and the controller's estimate [-] (paper Figs. 7 and 11), with the
    slip of the friction peak of the surface in use at each time."""
    _plot(ax, result, "plant.slip", "slip ratio $\\lambda$")
    _plot(ax, result, "controller.slip_hat", "estimated slip $\\hat\\lambda$", linestyle="--", alpha=0.8)
    if _has(result, "plant.slip_peak"):
        ax.plot(result["time"], result["plant.slip_peak"], color="grey", linestyle=":", drawstyle="steps-post",
                label="friction peak of the surface")
    elif slip_peak is not None:
        ax.axhline(slip_peak, color="grey", linestyle=":", label=f"friction peak $\\lambda$ = {slip_peak:.3f}")
    _finish(ax, "slip ratio $\\lambda$ [-]", "Slip ratio")


def draw_voltages(ax, result) -> None:
    """The command u_r and the drive voltage u = u_r - K_fb (r w - v_hat) sent to the amplifier [V]."""
    _plot(ax, result, "controller.u_r", "command $u_r$", drawstyle="steps-post")
    _plot(ax, result, "controller.u", "drive voltage $u$", alpha=0.85)
    _finish(ax, "voltage [V]", "Command and drive voltage")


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
    """Estimated parameters relative to their true values [%] (paper Fig. 12); the ones that never
    left their initial guess are listed as "not estimated" instead of drawn."""
    not_estimated = []
    for estimate, name in ESTIMATES:
        column = f"controller.{estimate}"
        if not _has(result, column) or not true.get(name):
            continue
        values = np.asarray(result[column], dtype=float)
        if was_estimated(values):
            ax.plot(result["time"], 100.0 * values / true[name], label=f"$\\hat {name} / {name}$")
        else:
            not_estimated.append(f"$\\hat {name}$")
    if ax.get_lines():
        ax.axhspan(97, 103, color="green", alpha=0.1, label="$\\pm$3 %")
    else:
        ax.set_xticks([])
        ax.set_yticks([])
    if not_estimated:
        ax.text(0.5, 0.5 if not ax.get_lines() else 0.08, f"not estimated: {', '.join(not_estimated)}\n"
                "(kept at the initial guess)", transform=ax.transAxes, ha="center", va="center", fontsize="medium",
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "grey"})
    _finish(ax, "estimate / true value [%]", "Estimated parameters")


def _panels(result, plant_parameters: Mapping[str, Any]) -> dict[str, Callable[[Any], None]]:
    """The panels whose columns the result has: file stem -> draw(ax)."""
    panels: dict[str, Callable[[Any], None]] = {}
    if _has(result, "plant.v_w", "plant.v", "controller.v_hat"):
        panels["speeds"] = lambda ax: draw_speeds(ax, result)
    if _has(result, "plant.slip", "controller.slip_hat"):
        panels["slip"] = lambda ax: draw_slip(ax, result, plant_parameters.get("slip_peak"))
    if _has(result, "controller.u_r", "controller.u"):
        panels["voltages"] = lambda ax: draw_voltages(ax, result)
    if _has(result, "plant.i") and "Kt" in plant_parameters:
        panels["torque"] = lambda ax: draw_torque(ax, result, float(plant_parameters["Kt"]))
    if _has(result, "plant.tau_f", "controller.tau_f_hat"):
        panels["disturbance"] = lambda ax: draw_disturbance(ax, result)
    if any(_has(result, f"controller.{e}") and plant_parameters.get(n) for e, n in ESTIMATES):
        panels["estimates"] = lambda ax: draw_estimates(ax, result, plant_parameters)
    if not panels:  # other FMUs: every recorded signal, one panel per instance
        instances = sorted({name.split(".", 1)[0] for name in result.dtype.names[1:]})
        for instance in instances:
            panels[f"signals_{instance}"] = lambda ax, i=instance: _draw_instance(ax, result, i)
    return panels


def _draw_instance(ax, result, instance: str) -> None:
    units = getattr(getattr(result, "metadata", None), "units", {}) or {}
    for name in result.dtype.names[1:]:
        if name.startswith(f"{instance}."):
            unit = units.get(name)
            _plot(ax, result, name, f"{name}" + (f" [{unit}]" if unit else ""))
    _finish(ax, "value", f"Signals of {instance}")


def _zoom(ax, window: float) -> None:
    """Show ``0 <= t <= window`` [s] with the value axis fitted to the lines in that window."""
    ax.set_xlim(0.0, window)
    values = [np.asarray(line.get_ydata(), float)[np.asarray(line.get_xdata(), float) <= window]
              for line in ax.get_lines() if len(line.get_xdata()) > 1]
    values = [v[np.isfinite(v)] for v in values if v.size]
    if values:
        low, high = min(float(v.min()) for v in values), max(float(v.max()) for v in values)
        margin = 0.05 * (high - low) or 0.05 * max(abs(high), 1e-12)
        ax.set_ylim(low - margin, high + margin)


def _grid(panels: Mapping[str, Callable[[Any], None]], result, title: str, window: float | None = None):
    rows = (len(panels) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(12, 3.4 * rows), layout="constrained", squeeze=False)
    for ax, draw in zip(axes.flat, panels.values()):
        draw(ax)
        mark_events(ax, result, window)
        if window is not None:
            _zoom(ax, window)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title)
    return fig


def scenario_figures(result, plant_parameters: Mapping[str, Any], title: str = "") -> dict[str, Any]:
    """One figure per panel (see the module docstring), an overview with all of them, and ``start``,
    the overview of the first 0.1 s.

    Args:
        result: recorded result with ``time`` and ``<instance>.<variable>`` columns.
        plant_parameters: the true plant parameters (``Kt``, ``J``, ``B``, ``M``, ``slip_peak``);
            empty for other FMUs.
        title: scenario name shown on every figure.

    Returns:
        ``{file stem: figure}``.
    """
    panels = _panels(result, plant_parameters)
    figures = {}
    for stem, draw in panels.items():
        fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
        draw(ax)
        mark_events(ax, result)
        if title:
            fig.suptitle(title)
        figures[stem] = fig
    figures["overview"] = _grid(panels, result, title)
    duration = float(result["time"][-1]) if len(result) else 0.0
    if duration > START_WINDOW:
        figures["start"] = _grid(panels, result, f"{title}: the first {START_WINDOW:g} s".lstrip(": "), START_WINDOW)
    return figures


def comparison_figure(results: Mapping[str, Any], plant_parameters: Mapping[str, Any]):
    """Side-by-side columns (one per result label) of speeds, slip, voltages and drive torque."""
    labels = list(results)
    drawers = (lambda ax, r: draw_speeds(ax, r), lambda ax, r: draw_slip(ax, r, plant_parameters.get("slip_peak")),
               lambda ax, r: draw_voltages(ax, r), lambda ax, r: draw_torque(ax, r, float(plant_parameters["Kt"])))
    fig, axes = plt.subplots(len(drawers), len(labels), figsize=(6 * len(labels), 13), layout="constrained",
                             sharex=True, squeeze=False)
    for column, label in enumerate(labels):
        for row, draw in enumerate(drawers):
            draw(axes[row, column], results[label])
            mark_events(axes[row, column], results[label])
        axes[0, column].set_title(f"{label}: wheel and vehicle speed")
    for row in range(len(drawers)):  # same scale across a row, so the columns compare at a glance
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
