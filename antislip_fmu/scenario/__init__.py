"""Scenarios: the one description of a run, the TOML file it comes from, and its command signals.

* :mod:`.reader` -- a scenario file (or mapping) checked field by field and made a :class:`Scenario`;
* :mod:`.objects` -- the typed objects it becomes (:class:`Scenario`, :class:`Instance`);
* :mod:`.signals` -- the ``[command]`` signal types.

A :class:`Scenario` runs through the FMUs (:func:`antislip_fmu.running.runner.run_scenario`) or, for
the AntiSlip pair, in-process (:func:`antislip_fmu.running.inprocess.run_in_process`): one
description, two executors.
"""

from ..errors import ScenarioError
from ..pair.road import RoadChange
from .objects import Instance, Scenario, ScenarioEvent
from .reader import check_fmu_file, check_model_parameters, load_scenario, load_scenario_file

__all__ = ["Scenario", "Instance", "ScenarioEvent", "RoadChange", "ScenarioError", "load_scenario",
           "load_scenario_file", "check_model_parameters", "check_fmu_file"]
