"""From a study to its runs: grids and lists combined, random values drawn, each value checked.

:func:`plan_runs` is deterministic: the same study file gives the same runs, ids and values on
every machine and every call (random draws come from ``numpy.random.default_rng(seed)``), which
is what lets an interrupted study resume by run id.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..scenario import ScenarioError, load_scenario
from ..scenario.fields import FieldPathError, apply_overrides
from .study import Study, StudyError, Variation


@dataclass(frozen=True)
class PlannedRun:
    """One run of a study.

    Attributes:
        run_id: zero-padded position in the study (``"0007"``), unique and stable.
        overrides: varied field path -> value of this run, in the study's order.
        sample: index of the random draw (None when no field is random).
    """

    run_id: str
    overrides: dict
    sample: int | None = None


def draw_random_values(study: Study) -> dict[str, list]:
    """Field path -> ``study.samples`` values for every random field (file order, one generator)."""
    rng = np.random.default_rng(study.seed)
    draws: dict[str, list] = {}
    for variation in study.variations:
        if variation.kind != "random":
            continue
        s, n = variation.settings, study.samples
        if variation.distribution == "uniform":
            draws[variation.field] = [float(x) for x in rng.uniform(s["low"], s["high"], n)]
        elif variation.distribution == "normal":
            draws[variation.field] = [float(x) for x in rng.normal(s["mean"], s["std"], n)]
        elif variation.distribution == "integers":
            draws[variation.field] = [int(x) for x in rng.integers(s["low"], s["high"], n)]
        else:
            draws[variation.field] = [s["values"][int(k)] for k in rng.integers(0, len(s["values"]), n)]
    return draws


def run_document(study: Study, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario document of one run: the base scenario with ``overrides`` set, without its
    ``[fmus]`` table (each worker points it at its own copy of the study's FMUs)."""
    base = {key: value for key, value in study.base_document.items() if key != "fmus"}
    return apply_overrides(base, overrides)


def scenario_message(error: ScenarioError) -> str:
    """The message of a scenario error on a scenario document, without the ``<mapping>:`` label."""
    text = str(error)
    return text.split(": ", 1)[1] if text.startswith("<mapping>: ") else text


def plan_runs(study: Study) -> list[PlannedRun]:
    """All runs of the study, in order: the Cartesian product of the list and grid fields (first
    field outermost), each point with every random draw (innermost).

    Every value is checked first on its own against the base scenario, so a value that can never
    run (an unknown parameter, a surface that does not exist) stops the study before any run.

    Raises:
        StudyError: naming the study file, the ``[[vary]]`` entry and the scenario's own message.
    """
    draws = draw_random_values(study)
    for variation in study.variations:
        _check_values(study, variation, draws.get(variation.field))
    fixed = [v for v in study.variations if v.kind != "random"]
    n_samples = study.samples if study.is_random else 1
    total = n_samples * int(np.prod([len(v.values) for v in fixed], dtype=np.int64))
    width = max(4, len(str(total - 1)))
    runs = []
    for point in itertools.product(*(v.values for v in fixed)):
        chosen = dict(zip((v.field for v in fixed), point))
        for sample in range(n_samples):
            overrides = {v.field: chosen[v.field] if v.kind != "random" else draws[v.field][sample]
                         for v in study.variations}
            runs.append(PlannedRun(f"{len(runs):0{width}d}", overrides, sample if study.is_random else None))
    return runs


def _check_values(study: Study, variation: Variation, drawn: list | None) -> None:
    """Apply each value of one varied field alone to the base scenario and validate the result."""
    if drawn is None:
        labelled = [(f"{variation.where}.values[{j}]" if variation.kind == "values" else
                     f"{variation.where}.grid (value {value!r})", value) for j, value in enumerate(variation.values)]
    else:
        labelled = [(f"{variation.where}.random (draw {k}: {value!r})", value) for k, value in enumerate(drawn)]
    checked: set[tuple[str, str]] = set()
    for where, value in labelled:
        key = (type(value).__name__, repr(value))
        if key in checked:
            continue  # a random draw that came up before
        checked.add(key)
        try:
            load_scenario(run_document(study, {variation.field: value}), name=study.name)
        except FieldPathError as exc:
            raise StudyError(f"{study.source}: {variation.where}.field: {exc}") from None
        except ScenarioError as exc:
            raise StudyError(f"{study.source}: {where}: {variation.field} = {value!r} does not fit the base "
                             f"scenario {study.base_path.name}: {scenario_message(exc)}") from None
