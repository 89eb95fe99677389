"""``antislip export-ssp``: a valid SSP 1.0 archive of a scenario, and honesty about what it lacks."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import pytest
from lxml import etree

from antislip_fmu.running.ssp import PARAMETER_SET, export_ssp
from processes import ROOT

SCENARIOS = ROOT / "scenarios"
SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"
SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"
SSC = "{http://ssp-standard.org/SSP1/SystemStructureCommon}"
OMS = "{https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd}"


@pytest.fixture(scope="module")
def ssd_schema():
    """The SSP 1.0 schema of the system structure description, as FMPy ships it."""
    return etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "ssp" / "schema" /
                                           "SystemStructureDescription.xsd")))


def _document(path: Path):
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        return names, etree.fromstring(archive.read("SystemStructure.ssd"))


@pytest.mark.parametrize("name", ["paper_adaptive", "mass_plus_50", "surface_change", "braking"])
def test_every_shipped_scenario_exports_a_schema_valid_archive(fmu_dir, tmp_path, ssd_schema, name):
    export = export_ssp(SCENARIOS / f"{name}.toml", tmp_path / f"{name}.ssp", fmu_dir=fmu_dir)
    names, document = _document(export.path)
    assert ssd_schema.validate(document), ssd_schema.error_log
    assert {"SystemStructure.ssd", "resources/AntiSlipPlant.fmu", "resources/AntiSlipController.fmu"} <= set(names)
    components = {c.get("name"): c for c in document.iter(f"{SSD}Component")}
    assert {c.get("source") for c in components.values()} == {"resources/AntiSlipPlant.fmu",
                                                               "resources/AntiSlipController.fmu"}
    links = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in document.iter(f"{SSD}Connection")}
    assert links == {("plant", "i", "controller", "i"), ("plant", "w_meas", "controller", "w"),
                     ("controller", "u", "plant", "u")}
    units = {u.get("name") for u in document.iter(f"{SSC}Unit")}
    assert {"A", "V", "rad/s"} <= units
    experiment = document.find(f"{SSD}DefaultExperiment")
    assert float(experiment.get("startTime")) == 0.0 and float(experiment.get("stopTime")) > 0
    # OMSimulator's executable reads a system only with its own annotation first: a fixed-step master
    first = document.find(f"{SSD}System/{SSD}Annotations")[0]
    assert first.get("type") == "org.openmodelica"
    master = first.find(f"{OMS}Annotations/{OMS}SimulationInformation/{OMS}FixedStepMaster")
    assert master.get("description") == "oms-ma" and float(master.get("stepSize")) == 1e-3


def _bound(document, component: str) -> dict[str, str]:
    element = next(c for c in document.iter(f"{SSD}Component") if c.get("name") == component)
    parameter_set = element.find(f".//{SSV}ParameterSet")
    assert parameter_set.get("name") == PARAMETER_SET
    return {p.get("name"): next(iter(p)).get("value") for p in parameter_set.iter(f"{SSV}Parameter")}


def test_the_parameter_set_carries_the_scenarios_values_and_the_command_at_the_start(fmu_dir, tmp_path):
    export = export_ssp(SCENARIOS / "mass_plus_50.toml", tmp_path / "heavy.ssp", fmu_dir=fmu_dir)
    _names, document = _document(export.path)
    assert float(_bound(document, "plant")["M"]) == pytest.approx(0.09)
    controller = _bound(document, "controller")
    assert float(controller["u_r"]) == pytest.approx(0.3) and controller["mode"] == "adaptive"
    assert export.not_expressed == []


@pytest.mark.slow
def test_what_ssp_cannot_express_is_warned_about_and_annotated(fmu_dir, tmp_path):
    out = tmp_path / "road.ssp"
    done = subprocess.run([sys.executable, "-m", "antislip_fmu.cli", "export-ssp", str(SCENARIOS / "surface_change.toml"),
                           "-o", str(out), "--fmu-dir", str(fmu_dir)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if line.startswith("antislip export-ssp: warning:")]
    assert len(warnings) == 2 and all("plant.surface" in w and "not exported" in w for w in warnings), done.stderr
    _names, document = _document(out)
    notes = {n.get("key"): n.text for n in document.iter("{urn:antislip-fmu:ssp-notes}note")}
    assert "plant.surface" in notes["not_expressed"] and "gauss-seidel" in notes["algorithm"]


@pytest.mark.slow
def test_a_bad_scenario_exports_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nstop_time = 1.0\nstep_size = 1e-3\n[plant]\nM = -1.0\n')
    out = tmp_path / "bad.ssp"
    done = subprocess.run([sys.executable, "-m", "antislip_fmu.cli", "export-ssp", str(bad), "-o", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and "plant.M" in done.stderr and not out.exists(), done.stderr
