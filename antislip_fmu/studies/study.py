"""Study files (TOML): the schema of a parameter study, loading and validation with clear errors.

A study names a base scenario file and the fields to vary; each run is the base scenario with one
combination of values set::

    [study]
    name = "modes_on_surfaces"        # default: the file name
    description = "..."
    base = "../paper_adaptive.toml"   # the base scenario, relative to the study file
    samples = 20                      # random draws (Monte Carlo) per grid point; default 1
    seed = 2026                       # seed of the random draws; required when any field is random

    [[vary]]                          # one entry per field; the runs are all combinations
    field = "controller.mode"         # a field path of the scenario file (plant.M, command.amplitude,
    values = ["open_loop", "adaptive"]  # scenario.stop_time, road[0].surface, ...)

    [[vary]]
    field = "plant.M"
    grid = { start = 0.03, stop = 0.09, num = 7 }    # num values, both ends included;
                                                     # spacing = "linear" (default) or "log"
    [[vary]]
    field = "plant.noise_seed"
    random = { distribution = "integers", low = 1, high = 100000 }   # high excluded
    # uniform: low, high; normal: mean, std; choice: values = [...]

    [[figures]]                       # summary figures of the result table
    name = "slip_vs_mass"             # file name of the PNG
    x = "plant.M"                     # a varied field on the x axis
    y = ["peak_slip_after_0.1s", "distance"]   # metrics (running.metrics.METRICS), one row of panels each
    lines = "plant.surface"           # optional: one line per value of this varied field
    panels = "controller.mode"        # optional: one panel per value, side by side
    where = { "command.amplitude" = 0.3 }      # optional: only the runs with these values

    [[tables]]                        # summary tables of the result table (Markdown)
    name = "driving"                  # file name of the table (driving.md)
    rows = ["command.amplitude", "plant.surface"]  # varied fields: a row per combination, first outermost
    columns = "controller.mode"       # optional: a varied field, a column per value
    cells = ["distance_vs_limit", "peak_slip_after_0.1s"]   # metrics in each cell, joined by " / "
    digits = [1, 3]                   # optional: decimals per metric; default 3
    where = { "plant.M" = 0.06 }      # optional: only the runs with these values

Grid and list fields combine as a Cartesian product; random fields are drawn ``samples`` times and
every grid point gets the same draws (common random numbers, so grid points differ by their values,
not by their noise). Every problem raises :class:`StudyError` naming the file, the field and what is
allowed; the base scenario is validated with the scenario rules. The values themselves are checked
against the base scenario by :func:`antislip_fmu.studies.expand.plan_runs`.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import closest_name, type_name
from ..files.tomlfiles import read_toml
from ..running.metrics import METRICS
from ..scenario import Scenario, ScenarioError, load_scenario_file
from ..scenario.fields import FieldPathError, parse_field_path

DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "integers": ("low", "high"),
                 "choice": ("values",)}
SPACINGS = ("linear", "log")
_TOP_LEVEL = ("study", "vary", "figures", "tables")
_STUDY_FIELDS = ("name", "description", "base", "samples", "seed")
_VARY_FIELDS = ("field", "values", "grid", "random")
_FIGURE_FIELDS = ("name", "x", "y", "lines", "panels", "where")
_TABLE_FIELDS = ("name", "rows", "columns", "cells", "digits", "where")
#: Top-level tables whose values a study cannot vary: the FMUs are the study's, sent to every worker.
FIXED_TABLES = ("fmus",)
#: A summary's name is the name of its file in the output folder.
_FILE_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]*$")
#: Decimals of a table's numbers unless ``digits`` says otherwise, and the most allowed.
DEFAULT_DIGITS, MAX_DIGITS = 3, 12


class StudyError(ScenarioError):
    """A study file that cannot run: the message names the file, the field and what is allowed.

    A kind of :class:`~antislip_fmu.scenario.reader.ScenarioError` (bad input, exit code 2 on the command line).
    """


@dataclass(frozen=True)
class Variation:
    """One varied field: its list of values (``values`` and ``grid``), or a random distribution.

    Attributes:
        field: the field path in the scenario document (``plant.M``).
        kind: ``"values"``, ``"grid"`` or ``"random"``.
        values: the values of a list or grid, in order (empty for random fields).
        distribution: for random fields, one of :data:`DISTRIBUTIONS`, with its ``settings``.
        where: the entry in the study file (``vary[2]``), for messages.
    """

    field: str
    kind: str
    values: tuple = ()
    distribution: str | None = None
    settings: dict = field(default_factory=dict)
    where: str = ""


@dataclass(frozen=True)
class FigureSpec:
    """A summary figure: metrics ``y`` against the varied field ``x``, one line per value of
    ``lines``, one panel per value of ``panels``, over the runs matching ``where``."""

    name: str
    x: str
    y: tuple[str, ...]
    lines: str | None = None
    panels: str | None = None
    where: dict = field(default_factory=dict)


@dataclass(frozen=True)
class TableSpec:
    """A summary table: a row per combination of the varied fields ``rows`` (first outermost), a column
    per value of the varied field ``columns`` (or one column), and in each cell the metrics ``cells``
    with ``digits`` decimals each, over the runs matching ``where``."""

    name: str
    rows: tuple[str, ...]
    cells: tuple[str, ...]
    digits: tuple[int, ...]
    columns: str | None = None
    where: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Study:
    """A validated study file (see the module docstring).

    Attributes:
        base_document: the base scenario file as parsed TOML (the runs' starting point).
        base_scenario: the same, validated (its ``fmus`` paths resolved from its folder).
    """

    name: str
    source: str
    base_path: Path
    base_document: dict
    base_scenario: Scenario
    variations: tuple[Variation, ...]
    samples: int = 1
    seed: int | None = None
    description: str = ""
    figures: tuple[FigureSpec, ...] = ()
    tables: tuple[TableSpec, ...] = ()

    @property
    def varied_fields(self) -> tuple[str, ...]:
        """The varied field paths, in file order (the table's value columns)."""
        return tuple(v.field for v in self.variations)

    @property
    def is_random(self) -> bool:
        """True when any field is drawn at random."""
        return any(v.kind == "random" for v in self.variations)


def load_study(path: str | os.PathLike) -> Study:
    """Load and validate a study file; the base scenario is loaded and validated too.

    Raises:
        StudyError: the study file is missing, not TOML, or a field is wrong.
        ScenarioError: the base scenario is invalid (the message names the base file).
    """
    path = Path(path)
    label = str(path)
    data = read_toml(path, StudyError, "study")
    return _StudyChecker(label, path.parent).study(data, path.stem)


class _StudyChecker:
    """Checks one study document; every error names the file and the field."""

    def __init__(self, label: str, folder: Path):
        self.label, self.folder = label, folder

    def fail(self, where: str, message: str):
        raise StudyError(f"{self.label}: {where}: {message}")

    def keys(self, value: Any, where: str, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> dict:
        if not isinstance(value, Mapping):
            self.fail(where, f"must be a table, got {type_name(value)}")
        for key in value:
            if key not in allowed:
                self.fail(f"{where}.{key}" if where else key, f"unknown field; allowed: {', '.join(allowed)}")
        for key in required:
            if key not in value:
                self.fail(f"{where}.{key}" if where else key, "is required")
        return dict(value)

    def real(self, value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(where, f"must be a finite number, got {type_name(value)} {value!r}")
        return value

    def integer(self, value: Any, where: str, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            self.fail(where, f"must be an integer >= {minimum}, got {type_name(value)} {value!r}")
        return value

    def text(self, value: Any, where: str) -> str:
        if not isinstance(value, str):
            self.fail(where, f"must be a string, got {type_name(value)} {value!r}")
        return value

    def study(self, data: Mapping[str, Any], default_name: str) -> Study:
        doc = self.keys(data, "", _TOP_LEVEL, ("study", "vary"))
        head = self.keys(doc["study"], "study", _STUDY_FIELDS, ("base",))
        base_path = Path(self.text(head["base"], "study.base"))
        base_path = base_path if base_path.is_absolute() else self.folder / base_path
        if not base_path.is_file():
            self.fail("study.base", f"base scenario file {str(base_path)!r} does not exist")
        base_scenario, base_document = load_scenario_file(base_path)  # its errors name the base file and field
        if not isinstance(doc["vary"], list) or not doc["vary"]:
            self.fail("vary", f"must be a non-empty array of tables ([[vary]]), got {type_name(doc['vary'])}")
        variations = tuple(self.variation(item, f"vary[{k}]") for k, item in enumerate(doc["vary"]))
        seen: dict[str, str] = {}
        for variation in variations:
            if variation.field in seen:
                self.fail(f"{variation.where}.field", f"{variation.field!r} is varied already in {seen[variation.field]}")
            seen[variation.field] = variation.where
        samples = self.integer(head.get("samples", 1), "study.samples", 1)
        is_random = any(v.kind == "random" for v in variations)
        if samples > 1 and not is_random:
            self.fail("study.samples", "more than 1 sample needs a [[vary]] entry with random values "
                                       "(the runs would repeat each other)")
        seed = None
        if is_random:
            if "seed" not in head:
                self.fail("study.seed", "is required when a [[vary]] entry draws random values "
                                        "(so the study can be repeated and resumed)")
            seed = self.integer(head["seed"], "study.seed", 0)
        figures = self.summaries(doc, "figures", self.figure, seen)
        tables = self.summaries(doc, "tables", self.table, seen)
        return Study(name=self.text(head.get("name", default_name), "study.name"), source=self.label,
                     base_path=base_path, base_document=base_document, base_scenario=base_scenario,
                     variations=variations, samples=samples, seed=seed,
                     description=self.text(head.get("description", ""), "study.description"), figures=figures,
                     tables=tables)

    def variation(self, item: Any, where: str) -> Variation:
        entry = self.keys(item, where, _VARY_FIELDS, ("field",))
        path = self.text(entry["field"], f"{where}.field")
        try:
            table = parse_field_path(path)[0][0]
        except FieldPathError as exc:
            self.fail(f"{where}.field", str(exc))
        if table in FIXED_TABLES:
            self.fail(f"{where}.field", f"{path!r}: the FMUs of a study are fixed (they are sent to every worker); "
                                        f"vary parameters instead")
        given = [key for key in ("values", "grid", "random") if key in entry]
        if len(given) != 1:
            self.fail(where, "needs exactly one of values (a list), grid (start, stop, num) or "
                             "random (a distribution)")
        kind = given[0]
        if kind == "values":
            return Variation(path, kind, self.values(entry["values"], f"{where}.values"), where=where)
        if kind == "grid":
            return Variation(path, kind, self.grid(entry["grid"], f"{where}.grid"), where=where)
        distribution, settings = self.random(entry["random"], f"{where}.random")
        return Variation(path, kind, distribution=distribution, settings=settings, where=where)

    def values(self, value: Any, where: str) -> tuple:
        if not isinstance(value, list) or not value:
            self.fail(where, f"must be a non-empty array of values, got {type_name(value)} {value!r}")
        for j, item in enumerate(value):
            if item in value[:j]:
                self.fail(f"{where}[{j}]", f"{item!r} repeats an earlier value; each value runs once")
        return tuple(value)

    def grid(self, value: Any, where: str) -> tuple:
        entry = self.keys(value, where, ("start", "stop", "num", "spacing"), ("start", "stop", "num"))
        start, stop = self.real(entry["start"], f"{where}.start"), self.real(entry["stop"], f"{where}.stop")
        num = self.integer(entry["num"], f"{where}.num", 2)
        spacing = entry.get("spacing", "linear")
        if spacing not in SPACINGS:
            self.fail(f"{where}.spacing", f"{spacing!r} is not allowed; allowed: {', '.join(SPACINGS)}")
        if start == stop:
            self.fail(f"{where}.stop", f"must differ from start ({start!r})")
        if spacing == "log":
            if not (start > 0 and stop > 0):
                self.fail(where, f"log spacing needs start and stop > 0, got {start!r} and {stop!r}")
            return tuple(float(x) for x in np.geomspace(start, stop, num))
        if all(isinstance(v, int) for v in (start, stop)) and (stop - start) % (num - 1) == 0:
            return tuple(range(start, stop + (1 if stop > start else -1), (stop - start) // (num - 1)))
        return tuple(float(x) for x in np.linspace(start, stop, num))

    def random(self, value: Any, where: str) -> tuple[str, dict]:
        head = self.keys(value, where, ("distribution", "low", "high", "mean", "std", "values"), ("distribution",))
        distribution = head.pop("distribution")
        if distribution not in DISTRIBUTIONS:
            self.fail(f"{where}.distribution", f"{distribution!r} is not allowed; allowed: {', '.join(DISTRIBUTIONS)}")
        settings = self.keys(head, where, DISTRIBUTIONS[distribution], DISTRIBUTIONS[distribution])
        if distribution == "choice":
            settings["values"] = list(self.values(settings["values"], f"{where}.values"))
            return distribution, settings
        if distribution == "integers":
            low, high = (self.integer(settings[k], f"{where}.{k}", -2**63) for k in ("low", "high"))
        else:
            low, high = (self.real(settings[k], f"{where}.{k}") for k in DISTRIBUTIONS[distribution])
        if distribution == "normal":
            if not high > 0:
                self.fail(f"{where}.std", f"must be > 0, got {high!r}")
        elif not high > low:
            self.fail(f"{where}.high", f"must be above low ({low!r}), got {high!r}")
        return distribution, settings

    def summaries(self, doc: Mapping[str, Any], key: str, check, varied: Mapping[str, str]) -> tuple:
        """The checked entries of the array of tables ``[[key]]`` (figures or tables), names distinct."""
        entries = doc.get(key, [])
        if not isinstance(entries, list):
            self.fail(key, f"must be an array of tables ([[{key}]]), got {type_name(entries)}")
        specs = tuple(check(item, f"{key}[{k}]", varied) for k, item in enumerate(entries))
        names = [spec.name for spec in specs]
        for k, name in enumerate(names):
            if not _FILE_NAME.match(name):
                self.fail(f"{key}[{k}].name", f"{name!r} is not a file name: use letters, digits, '_', '-' and '.', "
                                              f"not starting with '.'")
            if name in names[:k]:
                self.fail(f"{key}[{k}].name", f"{name!r} is the name of another entry of {key}; names must differ")
        return specs

    def varied_field(self, value: Any, where: str, varied: Mapping[str, str]) -> str:
        name = self.text(value, where)
        if name not in varied:
            self.fail(where, f"{name!r} is not a varied field; varied: {', '.join(varied)}")
        return name

    def metric_names(self, value: Any, where: str) -> tuple[str, ...]:
        """The metrics of a figure's ``y`` or a table's ``cells``: names a run can report (METRICS)."""
        names = value if isinstance(value, list) else [value]
        if not names or not all(isinstance(metric, str) for metric in names):
            self.fail(where, f"must be a metric name or a non-empty array of them, got {value!r}")
        for k, name in enumerate(names):
            if name not in METRICS:
                self.fail(f"{where}[{k}]" if isinstance(value, list) else where,
                          f"{name!r} is not a metric of a run{closest_name(name, METRICS)}; metrics: "
                          f"{', '.join(METRICS)}")
        return tuple(names)

    def table(self, item: Any, where: str, varied: Mapping[str, str]) -> TableSpec:
        entry = self.keys(item, where, _TABLE_FIELDS, ("rows", "cells"))
        rows = entry["rows"] if isinstance(entry["rows"], list) else [entry["rows"]]
        if not rows:
            self.fail(f"{where}.rows", "must name at least one varied field")
        rows = [self.varied_field(name, f"{where}.rows[{k}]", varied) for k, name in enumerate(rows)]
        columns = self.varied_field(entry["columns"], f"{where}.columns", varied) if "columns" in entry else None
        for k, name in enumerate(rows):
            if name in rows[:k]:
                self.fail(f"{where}.rows[{k}]", f"{name!r} is already a row field of this table")
        if columns in rows:
            self.fail(f"{where}.columns", f"{columns!r} is already a row field of this table")
        cells = self.metric_names(entry["cells"], f"{where}.cells")
        digits = entry.get("digits", [DEFAULT_DIGITS] * len(cells))
        if not isinstance(digits, list) or len(digits) != len(cells):
            self.fail(f"{where}.digits", f"must be an array of {len(cells)} integers, one per metric of cells, "
                                         f"got {digits!r}")
        for k, value in enumerate(digits):
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_DIGITS:
                self.fail(f"{where}.digits[{k}]", f"must be an integer from 0 to {MAX_DIGITS}, got {value!r}")
        where_values = self.keys(entry.get("where", {}), f"{where}.where", tuple(varied))
        return TableSpec(name=self.text(entry.get("name", "_".join(cells)), f"{where}.name"), rows=tuple(rows),
                         cells=cells, digits=tuple(digits), columns=columns, where=where_values)

    def figure(self, item: Any, where: str, varied: Mapping[str, str]) -> FigureSpec:
        entry = self.keys(item, where, _FIGURE_FIELDS, ("x", "y"))
        roles = {}
        for role in ("x", "lines", "panels"):
            if role in entry:
                name = self.varied_field(entry[role], f"{where}.{role}", varied)
                if name in roles.values():
                    self.fail(f"{where}.{role}", f"{name!r} already has another role in this figure")
                roles[role] = name
        y = self.metric_names(entry["y"], f"{where}.y")
        where_values = self.keys(entry.get("where", {}), f"{where}.where", tuple(varied))
        return FigureSpec(name=self.text(entry.get("name", f"{'_'.join(y)}_vs_{roles['x']}"), f"{where}.name"),
                          x=roles["x"], y=tuple(y), lines=roles.get("lines"), panels=roles.get("panels"),
                          where=where_values)
