"""Export a scenario's coupled system as an SSP 1.0 archive (``antislip export-ssp``).

The archive holds ``SystemStructure.ssd`` and both FMUs under ``resources/``. The SSD has one
component per FMU with

* its connectors (every connected input and output, and every bound parameter), with units;
* a parameter set named :data:`PARAMETER_SET` inline in its ``ParameterBindings``: the scenario's
  parameter values, and the value at ``t_0`` of every input the scenario drives from outside (the
  command ``u_r``) and of every event at ``t_0``;

plus the connections, the units (SI base exponents), a ``DefaultExperiment`` (start and stop time),
and annotations: first OMSimulator's (``org.openmodelica``: a fixed-step master at the step size, as
OMSimulator itself writes it; its executable reads a system only when the first annotation is its
own), the step size for libcosim (``com.opensimulationplatform``) and this project's own
(``org.antislip-fmu``) with the scenario, the step size, the algorithm it asked for, and every part
of the experiment SSP 1.0 cannot express.

SSP 1.0 has no time-varying inputs and no events: a command that changes after ``t_0``, a road
that changes surface, or an event after ``t_0`` cannot be written. :func:`export_ssp` then still
writes the system, with each such part listed in :attr:`SspExport.not_expressed` and in the
annotation, so nobody runs a different experiment unknowingly; the CLI prints them as warnings.
Nor does SSP 1.0 fix the master algorithm: SSP hosts run their own (Ecos and libcosim step all FMUs
on the previous outputs, like this project's Jacobi algorithm; OMSimulator feeds each output on to
the inputs in the order of the connections' dependencies, like the Gauss-Seidel algorithm, plant
first). OMSimulator's executable does not apply a String parameter of the parameter set
(docs/hosts.md).
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping
from xml.dom import minidom
from xml.etree import ElementTree as ET

from .. import __version__
from ..cosim.inputs import sampling_of
from ..cosim.variables import REAL
from ..files.atomic import atomic_write

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
#: Name of the parameter set each component binds (Ecos and libcosim select sets by name).
PARAMETER_SET = "scenario"
#: Annotation type of this project's own notes in the SSD, and the namespace of their elements.
ANNOTATION_TYPE = "org.antislip-fmu"
NOTES = "urn:antislip-fmu:ssp-notes"

#: SI base-unit exponents of the units the FMUs use (SSP ``ssc:BaseUnit`` attributes).
BASE_UNITS: dict[str, dict[str, str]] = {
    "V": {"kg": "1", "m": "2", "s": "-3", "A": "-1"},
    "A": {"A": "1"},
    "rad/s": {"rad": "1", "s": "-1"},
    "rad": {"rad": "1"},
    "m/s": {"m": "1", "s": "-1"},
    "m": {"m": "1"},
    "s": {"s": "1"},
    "N": {"kg": "1", "m": "1", "s": "-2"},
    "N.m": {"kg": "1", "m": "2", "s": "-2"},
    "N.m.s/rad": {"kg": "1", "m": "2", "s": "-1", "rad": "-1"},
    "N.s/m": {"kg": "1", "s": "-1"},
    "kg": {"kg": "1"},
    "kg.m2": {"kg": "1", "m": "2"},
    "Ohm": {"kg": "1", "m": "2", "s": "-3", "A": "-2"},
    "H": {"kg": "1", "m": "2", "s": "-2", "A": "-2"},
    "V.s/rad": {"kg": "1", "m": "2", "s": "-2", "A": "-1", "rad": "-1"},
    "N.m/A": {"kg": "1", "m": "2", "s": "-2", "A": "-1"},
    "V/A": {"kg": "1", "m": "2", "s": "-3", "A": "-2"},
    "1": {},
}

_TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String", "Enumeration": "Integer"}


@dataclass
class SspExport:
    """What was written: the archive and the parts of the experiment SSP 1.0 cannot express."""

    path: Path
    not_expressed: list[str] = field(default_factory=list)


def _value_element(parent: ET.Element, kind: str, value: Any) -> None:
    text = ("true" if value else "false") if kind == "Boolean" else (repr(float(value)) if kind == "Real" else
                                                                    str(int(value)) if kind == "Integer" else str(value))
    ET.SubElement(parent, f"{{{SSV}}}{kind}", value=text)


def system_structure(name: str, description: str, components: Mapping[str, Mapping[str, Any]],
                     connections: list[tuple[str, str, str, str]], start_time: float, stop_time: float,
                     step_size: float, notes: Mapping[str, str]) -> bytes:
    """The ``SystemStructure.ssd`` document.

    Args:
        name, description: of the system.
        components: instance name -> ``{"source": archive path of the FMU, "model": its model
            description (FMPy), "values": {variable: value} to bind}``.
        connections: ``(source instance, output, target instance, input)``.
        start_time, stop_time, step_size: the experiment [s].
        notes: entries of this project's annotation (key -> text).
    """
    ET.register_namespace("ssd", SSD)
    ET.register_namespace("ssc", SSC)
    ET.register_namespace("ssv", SSV)
    ET.register_namespace("osp", OSP)
    ET.register_namespace("oms", OMS)
    ET.register_namespace("antislip", NOTES)
    root = ET.Element(f"{{{SSD}}}SystemStructureDescription", version="1.0", name=name,
                      generationTool=f"antislip-fmu {__version__}")
    system = ET.SubElement(root, f"{{{SSD}}}System", name=name, **({"description": description} if description else {}))
    elements = ET.SubElement(system, f"{{{SSD}}}Elements")
    used_units: set[str] = set()
    wired = {(s, o) for s, o, _t, _i in connections} | {(t, i) for _s, _o, t, i in connections}
    for instance, component in components.items():
        model = component["model"]
        element = ET.SubElement(elements, f"{{{SSD}}}Component", name=instance, type="application/x-fmu-sharedlibrary",
                                source=component["source"])
        connectors = ET.SubElement(element, f"{{{SSD}}}Connectors")
        values = component["values"]
        for variable in model.modelVariables:
            if (instance, variable.name) not in wired and variable.name not in values:
                continue
            kind = "parameter" if variable.causality == "parameter" else variable.causality
            if kind not in ("input", "output", "parameter"):
                continue
            connector = ET.SubElement(connectors, f"{{{SSD}}}Connector", name=variable.name, kind=kind)
            type_element = ET.SubElement(connector, f"{{{SSC}}}{_TYPES[variable.type]}")
            if variable.type == "Real" and variable.unit:
                type_element.set("unit", variable.unit)
                used_units.add(variable.unit)
        if values:
            bindings = ET.SubElement(element, f"{{{SSD}}}ParameterBindings")
            binding = ET.SubElement(bindings, f"{{{SSD}}}ParameterBinding")
            holder = ET.SubElement(binding, f"{{{SSD}}}ParameterValues")
            parameter_set = ET.SubElement(holder, f"{{{SSV}}}ParameterSet", version="1.0", name=PARAMETER_SET)
            parameters = ET.SubElement(parameter_set, f"{{{SSV}}}Parameters")
            types = {v.name: v.type for v in model.modelVariables}
            for variable_name, value in values.items():
                parameter = ET.SubElement(parameters, f"{{{SSV}}}Parameter", name=variable_name)
                _value_element(parameter, _TYPES[types[variable_name]], value)
    links = ET.SubElement(system, f"{{{SSD}}}Connections")
    for source, output, target, input_ in connections:
        ET.SubElement(links, f"{{{SSD}}}Connection", startElement=source, startConnector=output, endElement=target,
                      endConnector=input_)
    annotations = ET.SubElement(system, f"{{{SSD}}}Annotations")
    # OMSimulator's master, as it exports it (oms-ma: its fixed-step master of a weakly coupled system)
    oms = ET.SubElement(ET.SubElement(annotations, f"{{{SSC}}}Annotation", type="org.openmodelica"),
                        f"{{{OMS}}}Annotations")
    ET.SubElement(ET.SubElement(oms, f"{{{OMS}}}SimulationInformation"), f"{{{OMS}}}FixedStepMaster",
                  description="oms-ma", stepSize=repr(float(step_size)))
    osp = ET.SubElement(annotations, f"{{{SSC}}}Annotation", type="com.opensimulationplatform")
    algorithm = ET.SubElement(osp, f"{{{OSP}}}Algorithm")
    ET.SubElement(algorithm, f"{{{OSP}}}FixedStepAlgorithm", baseStepSize=repr(float(step_size)))
    ours = ET.SubElement(ET.SubElement(annotations, f"{{{SSC}}}Annotation", type=ANNOTATION_TYPE), f"{{{NOTES}}}notes")
    for key, text in notes.items():
        ET.SubElement(ours, f"{{{NOTES}}}note", key=key).text = text
    if used_units:
        units = ET.SubElement(root, f"{{{SSD}}}Units")
        for unit in sorted(used_units):
            unit_element = ET.SubElement(units, f"{{{SSC}}}Unit", name=unit)
            ET.SubElement(unit_element, f"{{{SSC}}}BaseUnit", **BASE_UNITS.get(unit, {}))
    ET.SubElement(root, f"{{{SSD}}}DefaultExperiment", startTime=repr(float(start_time)),
                  stopTime=repr(float(stop_time)))
    pretty = minidom.parseString(ET.tostring(root, encoding="utf-8")).toprettyxml(indent="  ", encoding="UTF-8")
    return b"\n".join(line for line in pretty.splitlines() if line.strip()) + b"\n"


def export_ssp(scenario, target: str | os.PathLike, fmu_dir: str | os.PathLike | None = None) -> SspExport:
    """Write the scenario's coupled system as an SSP 1.0 archive at ``target``.

    The system comes from the master's checked configuration of the scenario (the same path as a
    run: every name is checked against the FMUs first), so any FMUs a scenario names export alike.

    Args:
        scenario: a loaded scenario, or a path or mapping :func:`~antislip_fmu.scenario.reader.load_scenario` takes.
        target: the ``.ssp`` file to write (atomically: a failed export leaves nothing behind).
        fmu_dir: where the project's built FMUs are (built there if missing or stale; default as for runs).

    Returns:
        the archive's path and the parts of the experiment SSP 1.0 cannot express.
    """
    from .runner import scenario_master
    from ..scenario import Scenario, load_scenario

    scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    config = scenario_master(scenario, fmu_dir).config
    system, grid = config.system, config.grid
    t0 = grid.start
    values: dict[str, dict[str, Any]] = {spec.name: dict(spec.parameters) for spec in system.fmus}
    not_expressed: list[str] = []
    for target_name, external in config.external_inputs.items():
        instance, variable = target_name.split(".", 1)
        kind, hold = sampling_of(system.variable(target_name))
        samples = external.sample(grid.times(), kind, hold)  # as the master applies it
        values[instance][variable] = float(samples[0]) if kind == REAL else samples[0]
        if any(sample != samples[0] for sample in samples):
            not_expressed.append(f"the input {target_name} changes after t = {t0} s (SSP 1.0 has no time-varying "
                                 f"input): exported as the constant {values[instance][variable]!r}")
    for scheduled in config.events:
        event = scheduled.event
        if scheduled.step == 0:  # acts as a start value
            instance, variable = event.target.split(".", 1)
            values[instance][variable] = scheduled.value
        else:
            not_expressed.append(f"the event {event.target} = {scheduled.value!r} ({event}; SSP 1.0 has no events): "
                                 f"not exported")
    components = {spec.name: {"source": f"resources/{Path(spec.path).name}", "model": system.model_description(spec.name),
                              "values": values[spec.name]} for spec in system.fmus}
    connections = [(c.source_fmu, c.source_variable, c.target_fmu, c.target_variable) for c in system.connections]
    notes = {"scenario": f"{scenario.name} ({scenario.source})", "step_size": repr(scenario.step_size),
             "algorithm": f"the scenario asks for {config.algorithm} (order {', '.join(config.order)}); SSP 1.0 "
                          f"does not fix the master algorithm, so a host runs its own",
             "not_expressed": "; ".join(not_expressed) or "nothing: the SSP holds the whole experiment"}
    document = system_structure(scenario.name, scenario.description, components, connections, t0,
                                scenario.stop_time, scenario.step_size, notes)
    sources = {Path(spec.path).name: Path(spec.path) for spec in system.fmus}
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(target, "wb") as handle, zipfile.ZipFile(handle, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", document)
        for name, path in sources.items():
            archive.write(path, f"resources/{name}")
    return SspExport(path=target, not_expressed=not_expressed)
