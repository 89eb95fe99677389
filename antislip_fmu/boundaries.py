"""Each FMU's inputs as a co-simulation fed them, for replaying one FMU alone (``--record-boundaries``).

For every FMU instance of a run, the values its inputs received at each communication point are
written as an FMPy input file (``boundaries/<instance>_inputs.csv``: a ``time`` column, one column
per input), next to ``boundaries/replay.sh`` with the ``fmpy simulate`` command that replays it
(same step size, stop time and parameter values). A connected input receives, at ``t_k``, the
source output recorded at ``t_k`` (under Gauss-Seidel and Jacobi alike: the master records the
values it passes on), so the source must be recorded; the command ``u_r`` is the scenario's
command sampled at ``t_k``.

The replayed FMU goes through the same states: the plant's outputs equal the co-simulated ones to
rounding, and so do the controller's outputs that depend on its state only (``J_hat``, ``M_hat``,
the ``theta`` estimates, the forgetting factors). Two things a replay does not reproduce are
written into ``replay.sh`` as comments: events (a surface change or a parameter set during the run;
FMPy's input files carry inputs only), and FMPy's recording of direct-feedthrough outputs:
``fmpy simulate`` records each point's outputs right after the step, while the previous point's
inputs are still set, so the controller's ``u`` and its observer outputs in that file are those of
the new state with the previous inputs, not the values the co-simulation passed on.
"""

from __future__ import annotations

import os
import shlex
from pathlib import Path
from typing import Any

import numpy as np

from .cosim.recording import atomic_write

FOLDER = "boundaries"


def boundary_inputs(result, scenario) -> dict[str, dict[str, np.ndarray]]:
    """instance -> {input name: the values it received at each recorded point}.

    Raises:
        ValueError: a connection's source output was not recorded (see the scenario's ``[output]``).
    """
    times = np.asarray(result["time"], dtype=float)
    inputs: dict[str, dict[str, np.ndarray]] = {}
    for source, target in scenario.connections:
        if source not in result.names:
            raise ValueError(f"cannot write the boundary of {target}: its source {source} was not recorded")
        instance, variable = target.split(".", 1)
        inputs.setdefault(instance, {})[variable] = np.asarray(result[source], dtype=float)
    connected = {target for _source, target in scenario.connections}
    if "controller.u_r" not in connected:
        inputs.setdefault("controller", {})["u_r"] = np.asarray(scenario.command.sample(times), dtype=float)
    return inputs


def _replay_notes(scenario, instance: str, feedthrough: bool) -> list[str]:
    notes = []
    for change in scenario.road:
        if instance == "plant":
            when = f"t = {change.at_time} s" if change.at_time is not None else f"x = {change.at_distance} m"
            notes.append(f"the road changes to {change.surface} at {when}: an event, not replayed")
    for event in scenario.events:
        if event.target.startswith(instance + "."):
            notes.append(f"the event {event.target} = {event.value!r} is not replayed")
    if feedthrough:
        notes.append("fmpy records outputs after each step with the previous inputs still set: outputs that "
                     "depend directly on the inputs (u, the observer's) differ from the co-simulated ones; "
                     "outputs of the state (J_hat, M_hat, theta*, lambda_f*) are identical")
    return notes


def write_boundaries(result, scenario, out_dir: str | os.PathLike, fmu_paths: dict[str, Any],
                     feedthrough: frozenset[str] = frozenset({"controller"})) -> list[Path]:
    """Write ``boundaries/<instance>_inputs.csv`` for each FMU and ``boundaries/replay.sh``.

    Args:
        result: the run's result (its ``time`` column and recorded outputs).
        scenario: the scenario that produced it.
        out_dir: the run's output folder.
        fmu_paths: instance -> the FMU file it ran.
        feedthrough: instances with outputs that depend directly on their inputs.

    Returns:
        the files written.
    """
    folder = Path(out_dir) / FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    times = np.asarray(result["time"], dtype=float)
    written, script = [], ["#!/bin/sh", "# Replay each FMU alone with the inputs it received in the co-simulation.",
                           "cd \"$(dirname \"$0\")\""]
    for instance, columns in boundary_inputs(result, scenario).items():
        path = folder / f"{instance}_inputs.csv"
        header = ",".join(f'"{name}"' for name in ("time", *columns))
        rows = np.column_stack([times, *columns.values()])
        with atomic_write(path, "w") as handle:
            handle.write(header + "\n")
            handle.writelines(",".join(repr(float(x)) for x in row) + "\n" for row in rows)
        written.append(path)
        parameters = [str(part) for name, value in getattr(scenario, instance, {}).items() for part in (name, value)]
        command = ["fmpy", "simulate", str(Path(fmu_paths[instance]).resolve()), "--input-file", path.name,
                   "--step-size", repr(scenario.step_size), "--output-interval", repr(scenario.step_size), "--stop-time", repr(float(times[-1])),
                   "--output-file", f"{instance}_replayed.csv", *(["--start-values", *parameters] if parameters else [])]
        script += [f"# {note}" for note in _replay_notes(scenario, instance, instance in feedthrough)]
        script.append(shlex.join(command))
    replay = folder / "replay.sh"
    with atomic_write(replay, "w") as handle:
        handle.write("\n".join(script) + "\n")
    replay.chmod(0o755)
    return [*written, replay]
