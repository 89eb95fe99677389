"""Run a scenario through the co-simulation master and write its results.

:func:`run_scenario` is the Python API behind ``antislip run``: scenario -> the FMUs (the project's
built ones unless the scenario gives files) -> a checked master (:mod:`antislip_fmu.preparation`)
-> the :class:`~antislip_fmu.cosim.Result`, which carries its scenario and metadata.
:func:`write_run` writes ``result.csv``, ``metrics.json`` and the figures into a fresh folder that
then replaces the output folder as a whole.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, Callable, Mapping

from .build import MODEL_NAMES, build_all
from .cosim import Master, Result, write_csv
from .cosim.recording import atomic_write
from .locations import FMU_SOURCE_DIR, PACKAGE_DIR, default_fmu_dir
from .metrics import compute_metrics
from .models import DEFAULT_COMMAND_TARGET, DEFAULT_INSTANCES
from .outputs import replaced_folder
from .preparation import make_master
from .scenario import Scenario, load_scenario

__all__ = ["ensure_fmus", "true_plant_parameters", "run_metrics", "scenario_limit", "make_master", "scenario_master",
           "run_scenario", "run_metadata", "write_run"]


def ensure_fmus(fmu_dir: str | os.PathLike | None = None) -> dict[str, Path]:
    """Paths of the built FMUs in ``fmu_dir`` (default ``fmus/``), building them if missing or stale.

    Stale means older than any adapter script or package source file.

    Returns:
        default instance name (``plant``, ``controller``) -> FMU path.
    """
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    paths = {instance: fmu_dir / f"{model}.fmu" for instance, model in DEFAULT_INSTANCES.items()}
    sources = list(PACKAGE_DIR.rglob("*.py")) + [FMU_SOURCE_DIR / f"{m}.py" for m in MODEL_NAMES]
    newest = max(p.stat().st_mtime for p in sources if p.exists())
    if any(not p.exists() or p.stat().st_mtime < newest for p in paths.values()):
        build_all(dest_dir=fmu_dir)
    return paths


def true_plant_parameters(scenario: Scenario) -> dict[str, Any]:
    """The AntiSlip plant parameters of a run: the defaults with the scenario's values, plus the
    friction peak (``slip_peak``, ``mu_peak``) of its initial surface; empty without such a plant."""
    from .physics.plant import PlantParameters
    from .physics.tyre import peak

    instance = scenario.instance("plant")
    if instance is None or not set(instance.parameters) <= set(PlantParameters.__dataclass_fields__):
        return {}
    params = PlantParameters(**instance.parameters)
    values = asdict(params)
    values["slip_peak"], values["mu_peak"] = peak(params.magic_formula(), params.mf_form)
    return values


def run_metrics(result: Result) -> dict[str, Any]:
    """The metrics of a complete run (:func:`~antislip_fmu.metrics.compute_metrics`), measured against
    its scenario's true plant parameters and its physical traction limit (what ``metrics.json`` holds
    and what a study row holds)."""
    scenario = result.scenario
    if scenario is None:
        return compute_metrics(result, {})
    true = true_plant_parameters(scenario)
    return compute_metrics(result, true, limit=scenario_limit(scenario, true))


def scenario_limit(scenario: Scenario, true: Mapping[str, Any] | None = None):
    """The physical traction limit (:class:`~antislip_fmu.physics.limit.TractionLimit`) of a scenario:
    its AntiSlip plant, its command held over each step, and its road; None when the scenario has no
    such plant or no command for the controller's ``u_r``. Events other than road changes are not
    part of the limit. ``true``: the scenario's :func:`true_plant_parameters`, if the caller has them."""
    from .physics.limit import traction_limit
    from .physics.plant import PlantParameters

    true = true_plant_parameters(scenario) if true is None else true
    if not true or scenario.command is None or scenario.command_target != DEFAULT_COMMAND_TARGET:
        return None

    samples = scenario.command.sample(scenario.grid.times())  # once, at the run's points, as the master does
    step = scenario.step_size

    def command(t: float) -> float:
        return float(samples[round(t / step)])

    return traction_limit(PlantParameters(**scenario.plant), command, scenario.stop_time, scenario.step_size,
                          scenario.road)


def run_scenario(source: str | os.PathLike | Mapping[str, Any] | Scenario, fmu_dir: str | os.PathLike | None = None,
                 progress: Callable[[int, int], None] | None = None, profile: bool = False,
                 stream_to: str | os.PathLike | None = None) -> Result:
    """Run a scenario (a TOML path, a mapping in the same schema, or a loaded :class:`Scenario`).

    The FMUs come from the scenario's ``[fmus]`` table, else from ``fmu_dir`` (default ``fmus/``,
    built there if missing or stale). ``progress(k, n_steps)`` is called during the run; with
    ``profile`` the FMI calls of the stepping loop are timed (``result.metadata.profile``). With
    ``stream_to`` (a CSV path) the rows go to that file in chunks while the run steps, so memory does
    not grow with the run's length; ``result.data`` then holds only the last chunk and
    ``result.metadata.result_file`` names the file.

    Returns:
        the result: ``result["plant.slip"]`` etc., ``result.metadata`` (algorithm, order, step size,
        versions, wall time, how the run ended) and ``result.scenario``.

    Raises:
        ScenarioError: the scenario is invalid or does not fit the FMUs (nothing has run).
        SimulationError: an FMU failed; ``error.result`` holds the partial result (incomplete).
        RunInterrupted: Ctrl-C; ``error.result`` holds the partial result.
    """
    scenario = source if isinstance(source, Scenario) else load_scenario(source)
    return scenario_master(scenario, fmu_dir, progress=progress, profile=profile, stream_to=stream_to).run(scenario)


def scenario_master(scenario: Scenario, fmu_dir: str | os.PathLike | None = None,
                    progress: Callable[[int, int], None] | None = None, profile: bool = False,
                    stream_to: str | os.PathLike | None = None) -> Master:
    """The configured master of ``scenario`` (:func:`~antislip_fmu.preparation.make_master`), with the
    project's FMUs from ``fmu_dir`` (built there if missing or stale) for the instances that name no
    FMU file; ``progress``, ``profile`` and ``stream_to`` as for :func:`run_scenario`."""
    needs_build = any(instance.fmu is None for instance in scenario.instances)
    return make_master(scenario, ensure_fmus(fmu_dir) if needs_build else {}, progress, profile, stream_to)


def run_metadata(result: Result) -> dict[str, Any]:
    """Everything about how a result was made, JSON-serialisable: the master's metadata, the
    scenario and the versions of what ran it (each once)."""
    import numpy
    import pythonfmu

    data = result.metadata.to_dict()
    if result.scenario is not None:
        data.update(scenario=result.scenario.name, scenario_source=result.scenario.source)
    data.update(python=platform.python_version(), numpy=numpy.__version__,
                pythonfmu=getattr(pythonfmu, "__version__", ""), platform=sys.platform)
    return data


def write_run(result: Result, out_dir: str | os.PathLike, figures: bool = True,
              metrics: Mapping[str, Any] | None = None) -> list[Path]:
    """Write ``result.csv``, ``metrics.json`` and (optionally) the PNG figures as ``out_dir``.

    ``metrics``: the result's :func:`run_metrics` when the caller has computed them already (they
    hold a simulation of the traction limit), else they are computed here.

    The files are written into a fresh folder that then replaces ``out_dir`` as a whole, so the
    folder never mixes two runs. A result that did not end cleanly (error or interrupt) is written
    as ``result.incomplete.csv`` with ``metadata.json`` (``end_reason``, ``error``) and no metrics
    or figures, so it never looks like a finished run. A streamed result
    (``metadata.result_file``) moves its file in as ``result.csv``; its metrics and figures, which
    need every row in memory, are not made (``metrics.json`` says so and holds the metadata).

    Returns:
        the written paths (inside ``out_dir``).

    Raises:
        OutputFolderError: ``out_dir`` is a file, cannot be written, or another run is writing there.
    """
    out_dir = Path(out_dir)
    metadata = run_metadata(result)
    streamed = result.metadata.result_file
    with replaced_folder(out_dir) as folder:
        if streamed is not None:
            names = ["result.csv", "metrics.json"] if result.complete else ["result.incomplete.csv", "metadata.json"]
            os.replace(streamed, folder / names[0])
            metadata["result_file"] = names[0]
            _write_json(folder / names[1], {"metrics": None, "metadata": metadata,
                                            "note": "streamed run: metrics and figures are not computed"}
                        if result.complete else metadata)
        elif not result.complete:
            names = ["result.incomplete.csv", "metadata.json"]
            write_csv(result, folder / names[0])
            _write_json(folder / names[1], metadata)
        else:
            names = ["result.csv", "metrics.json"]
            write_csv(result, folder / names[0])
            true = true_plant_parameters(result.scenario) if result.scenario is not None else {}
            _write_json(folder / names[1], {"metrics": run_metrics(result) if metrics is None else metrics,
                                            "metadata": metadata})
            if figures:
                from .plots import save_figures, scenario_figures

                title = result.scenario.name if result.scenario is not None else ""
                names += [p.name for p in save_figures(scenario_figures(result, true, title), folder)]
    return [out_dir / name for name in names]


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
