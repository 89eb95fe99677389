"""From a scenario to a configured master: the FMUs are read and every name is checked, once.

:func:`make_master` reads each instance's model description (no binary is loaded), builds the
:class:`~antislip_fmu.cosim.System` and the :class:`~antislip_fmu.cosim.Master` (the parameter values
of the project's own models were checked against their declarations when the scenario was loaded). The system and the
master check connections, parameters, events, the command's target and the recorded variables
against the FMUs; each of their errors says which argument was wrong, and is reported here as a
:class:`~antislip_fmu.errors.ScenarioError` naming the scenario file and its field -- so every
problem of a scenario reaches the user the same way, before any FMU is stepped.
"""

from __future__ import annotations

import os
from typing import Any, Callable, Mapping

from ..cosim import Master, System
from ..cosim.config import default_record
from ..errors import ConfigurationError
from ..scenario import Scenario, check_fmu_file

__all__ = ["make_master"]


def make_master(scenario: Scenario, fmu_paths: Mapping[str, str | os.PathLike],
                progress: Callable[[int, int], None] | None = None, profile: bool = False,
                stream_to: str | os.PathLike | None = None) -> Master:
    """The configured master for ``scenario``.

    Args:
        fmu_paths: instance name -> FMU file for the instances whose file the scenario does not give
            (the project's built FMUs).
        progress: ``progress(k, n_steps)`` callback of the run.
        profile: time the FMI calls of the stepping loop (``result.metadata.profile``).
        stream_to: a CSV file to stream the rows to while running (memory independent of the run's
            length; ``result.metadata.result_file``).

    Raises:
        ScenarioError: a file is missing or not an FMI 2.0 CS FMU, or a parameter, connection,
            event, command target or output does not fit the FMUs.
    """
    system = System()
    for instance in scenario.instances:
        where = f"fmus.{instance.name}"
        path = check_fmu_file(scenario.fail, where,
                              instance.fmu if instance.fmu is not None else fmu_paths.get(instance.name))
        try:
            system.add_fmu(instance.name, path)
        except ConfigurationError as exc:
            raise scenario.fail(where, str(exc)) from None
        if instance.fmu is None and system.model_description(instance.name).modelName != instance.model:
            raise scenario.fail(where, f"{str(path)!r} runs the model "
                                       f"{system.model_description(instance.name).modelName!r}, not {instance.model!r}")
        try:
            system.set_parameters(instance.name, instance.parameters)
        except ConfigurationError as exc:
            raise scenario.fail(_field(scenario, exc, ()), str(exc)) from None
    for k, (source, target) in enumerate(scenario.connections):
        try:
            system.connect(source, target)
        except ConfigurationError as exc:
            end = exc.argument[1] if exc.argument and exc.argument[0] == "connect" else None
            raise scenario.fail(f"connections[{k}]" + (f".{end}" if end else ""), str(exc)) from None
    fields = [where for where, _event in scenario.run_events()]
    events = [event for _where, event in scenario.run_events()]
    external: dict[str, Any] = {}
    record = scenario.output
    if scenario.command is not None:
        external[scenario.command_target] = scenario.command  # a signal: sampled as the run reaches it
        if record is None:  # every output, and the command the run was driven by
            record = default_record(system) + (scenario.command_target,)
    try:
        return Master(system, step_size=scenario.step_size, stop_time=scenario.stop_time,
                      algorithm=scenario.algorithm, order=scenario.order, events=events,
                      external_inputs=external, record=record, progress=progress,
                      profile=profile, stream_to=stream_to)
    except ConfigurationError as exc:
        raise scenario.fail(_field(scenario, exc, fields), str(exc)) from None


def _field(scenario: Scenario, error: ConfigurationError, event_fields: list[str]) -> str:
    """The scenario field behind a master or system argument (``error.argument``)."""
    name, key = error.argument or (None, None)
    if name == "events":
        return event_fields[key]
    if name == "record":
        return f"output.variables[{key}]" if key is not None else "output.variables"
    if name == "external_inputs":
        return "command.target"
    if name == "parameters":
        return key
    if name in ("order", "algorithm", "stop_time"):
        return f"scenario.{name}"
    return "scenario"
