"""Run a scenario through the co-simulation master and write its results.

:func:`run_scenario` is the Python API behind ``antislip run``: it turns a :class:`~.scenario.Scenario`
into a :class:`~.cosim.System` of the two FMUs, runs it with the master at the scenario's step and
returns the master's :class:`~.cosim.Result` (structured array + metadata). :func:`write_run`
writes ``result.csv``, ``metrics.json`` and the figures.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, Callable, Mapping

from . import __version__
from .build import MODEL_NAMES, build_all
from .locations import FMU_SOURCE_DIR, PACKAGE_DIR, default_fmu_dir
from .cosim import Master, Result, SimulationError, System, ThresholdEvent, TimedEvent, write_csv
from .cosim.recording import atomic_write
from .metrics import compute_metrics
from .physics.limit import TractionLimit, traction_limit
from .physics.plant import PlantParameters
from .physics.tyre import peak
from .scenario import Scenario, ScenarioError, check_against_fmus, load_scenario

#: Instance name -> model name of the FMU it runs.
MODELS = {"plant": "AntiSlipPlant", "controller": "AntiSlipController"}


def ensure_fmus(fmu_dir: str | os.PathLike | None = None) -> dict[str, Path]:
    """Paths of the built FMUs in ``fmu_dir`` (default ``fmus/``), building them if missing or stale.

    Stale means older than any adapter script or package source file.

    Returns:
        instance name -> FMU path.
    """
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    paths = {instance: fmu_dir / f"{model}.fmu" for instance, model in MODELS.items()}
    sources = list(PACKAGE_DIR.rglob("*.py")) + [FMU_SOURCE_DIR / f"{m}.py" for m in MODEL_NAMES]
    newest = max(p.stat().st_mtime for p in sources if p.exists())
    if any(not p.exists() or p.stat().st_mtime < newest for p in paths.values()):
        build_all(dest_dir=fmu_dir)
    return paths


def true_plant_parameters(scenario: Scenario) -> dict[str, Any]:
    """The plant parameters of a run: the defaults with the scenario's overrides, plus the
    friction peak (``slip_peak``, ``mu_peak``) of its initial surface."""
    params = PlantParameters(**scenario.plant)
    values = asdict(params)
    values["slip_peak"], values["mu_peak"] = peak(params.magic_formula(), params.mf_form)
    return values


def scenario_limit(scenario: Scenario) -> TractionLimit:
    """The physical traction limit of a scenario: its plant, command (held over each step) and road.

    Events other than road changes are not part of the limit.
    """
    def command(t: float) -> float:
        return float(scenario.command.sample([t])[0])

    return traction_limit(PlantParameters(**scenario.plant), command, scenario.stop_time, scenario.step_size,
                          scenario.road)


def make_master(scenario: Scenario, fmu_paths: Mapping[str, str | os.PathLike],
                progress: Callable[[int, int], None] | None = None) -> Master:
    """The configured master for a scenario (FMUs at ``fmu_paths``, instance name -> path).

    Raises:
        ScenarioError: a connection, event or output names a variable the FMUs do not have.
    """
    from fmpy import read_model_description

    paths = {name: str(scenario.fmus.get(name, fmu_paths[name])) for name in MODELS}
    for name, path in paths.items():
        if not Path(path).is_file():
            raise ScenarioError(f"{scenario.source}: fmus.{name}: FMU file {path!r} does not exist")
    check_against_fmus(scenario, {name: read_model_description(path) for name, path in paths.items()})
    system = System()
    for name in MODELS:
        system.add_fmu(name, paths[name], dict(getattr(scenario, name)))
    for source, target in scenario.connections:
        system.connect(source, target)
    events: list = []
    for change in scenario.road:
        if change.at_time is not None:
            events.append(TimedEvent(change.at_time, "plant.surface", change.surface))
        else:
            events.append(ThresholdEvent("plant.x", ">=", change.at_distance, "plant.surface", change.surface))
    for event in scenario.events:
        if event.time is not None:
            events.append(TimedEvent(event.time, event.target, event.value))
        else:
            events.append(ThresholdEvent.from_condition(event.condition, event.target, event.value))
    times = [k * scenario.step_size for k in range(scenario.n_steps + 1)]
    command = (times, scenario.command.sample(times).tolist())
    connected_inputs = {target for _s, target in scenario.connections}
    external = {"controller.u_r": command} if "controller.u_r" not in connected_inputs else {}
    return Master(system, step_size=scenario.step_size, stop_time=scenario.stop_time,
                  algorithm=scenario.algorithm, order=scenario.order, events=events,
                  external_inputs=external, record=scenario.output, progress=progress)


def run_scenario(source: str | os.PathLike | Mapping[str, Any] | Scenario, fmu_dir: str | os.PathLike | None = None,
                 progress: Callable[[int, int], None] | None = None) -> Result:
    """Run a scenario (a TOML path, a mapping in the same schema, or a loaded :class:`Scenario`).

    The FMUs come from the scenario's ``[fmus]`` table, else from ``fmu_dir`` (default ``fmus/``,
    built there if missing or stale).

    Returns:
        the master's result: ``result["plant.slip"]`` etc., ``result.metadata`` (algorithm, order,
        step size, versions, wall time, completeness) and ``result.scenario``.

    Raises:
        ScenarioError: the scenario is invalid.
        SimulationError: an FMU failed; ``error.result`` holds the partial result (incomplete).
    """
    scenario = source if isinstance(source, Scenario) else load_scenario(source)
    fmu_paths = ensure_fmus(fmu_dir) if set(MODELS) - set(scenario.fmus) else {}
    master = make_master(scenario, fmu_paths, progress)
    try:
        result = master.run()
    except SimulationError as error:
        if error.result is not None:
            error.result.scenario = scenario
        raise
    result.scenario = scenario
    return result


def run_metadata(result: Result) -> dict[str, Any]:
    """Everything about how a result was made, JSON-serialisable (master metadata + versions)."""
    import fmpy
    import numpy
    import pythonfmu

    scenario: Scenario = result.scenario
    data = result.metadata.to_dict()
    data.update(scenario=scenario.name, scenario_source=scenario.source, antislip_fmu=__version__,
                python=platform.python_version(), numpy=numpy.__version__, fmpy=fmpy.__version__,
                pythonfmu=pythonfmu.__version__ if hasattr(pythonfmu, "__version__") else "",
                platform=sys.platform)
    return data


def write_run(result: Result, out_dir: str | os.PathLike, figures: bool = True) -> list[Path]:
    """Write ``result.csv``, ``metrics.json`` and (optionally) the PNG figures into ``out_dir``.

    Every file is written atomically. An incomplete result is written as ``result.incomplete.csv``
    with ``metadata.json`` and no metrics or figures, so it never looks like a finished run.

    Returns:
        the written paths.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metadata = run_metadata(result)
    if not result.complete:
        write_csv(result, out_dir / "result.incomplete.csv")
        _write_json(out_dir / "metadata.json", metadata)
        return [out_dir / "result.incomplete.csv", out_dir / "metadata.json"]
    written = [out_dir / "result.csv", out_dir / "metrics.json"]
    write_csv(result, written[0])
    true = true_plant_parameters(result.scenario)
    metrics = compute_metrics(result, true, limit=scenario_limit(result.scenario))
    _write_json(written[1], {"scenario": result.scenario.name, "metrics": metrics,
                             "metadata": metadata})
    if figures:
        from .plots import save_figures, scenario_figures

        written += save_figures(scenario_figures(result, true, result.scenario.name), out_dir)
    return written


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    with atomic_write(path, "w") as handle:
        json.dump(data, handle, indent=2, default=_jsonable)
        handle.write("\n")


def _jsonable(value: Any) -> Any:
    if hasattr(value, "item"):
        return value.item()
    if isinstance(value, (set, tuple)):
        return list(value)
    if hasattr(value, "__dataclass_fields__"):
        return {f.name: getattr(value, f.name) for f in fields(value)}
    return str(value)
