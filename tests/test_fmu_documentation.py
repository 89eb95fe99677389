"""What each FMU carries besides its model: documentation, its reference result, tolerance handling."""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmu_helpers import FMPY, logged_fmu

FMU_SOURCES = Path(__file__).resolve().parents[1] / "fmus"
#: How each reference result was made (the readme says the same); the model's inputs come from the file.
REFERENCE_RUNS = {
    "AntiSlipPlant": [],
    "AntiSlipController": ["--input-file", str(FMU_SOURCES / "AntiSlipController_example_input.csv")],
}


@pytest.mark.parametrize("model", sorted(REFERENCE_RUNS))
def test_documentation_describes_the_interface_and_how_to_run_it(built_fmus, model):
    with zipfile.ZipFile(built_fmus[model]) as fmu:
        page = fmu.read("documentation/index.html").decode()
        assert fmu.read(f"documentation/{model}_ref.csv") == (FMU_SOURCES / f"{model}_ref.csv").read_bytes()
    description = read_model_description(str(built_fmus[model]))
    assert f"<h1>{model}</h1>" in page and "<h2>Equations</h2>" in page and "fmpy simulate" in page
    for variable in description.modelVariables:
        assert f"<td>{variable.name}</td>" in page
        if variable.unit:
            assert f"<td>{variable.unit}</td>" in page
    assert description.guid in page


@pytest.mark.parametrize("model", sorted(REFERENCE_RUNS))
def test_the_fmu_reproduces_its_reference_result(built_fmus, tmp_path, model):
    out = tmp_path / "result.csv"
    done = subprocess.run([*FMPY, "simulate", str(built_fmus[model]), *REFERENCE_RUNS[model], "--output-interval",
                           "0.01", "--output-file", str(out)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    result = np.genfromtxt(out, delimiter=",", names=True)
    reference = np.genfromtxt(FMU_SOURCES / f"{model}_ref.csv", delimiter=",", names=True)
    assert result.dtype.names == reference.dtype.names and len(result) == len(reference)
    for name in reference.dtype.names:
        scale = max(np.max(np.abs(reference[name])), 1e-12)
        np.testing.assert_allclose(result[name], reference[name], rtol=0, atol=1e-6 * scale, err_msg=name)


@pytest.mark.slow
def test_a_hosts_tolerance_tightens_the_plants_integration_and_the_description_says_so(built_fmus):
    """A host's tolerance looser than rtol (1e-3) leaves the run as without one; a tighter one (1e-10)
    applies. The parameter rtol keeps its value either way."""
    finals = {}
    for tolerance in (None, 1e-3, 1e-10):
        with logged_fmu(built_fmus["AntiSlipPlant"]) as fmu:
            fmu.fmu.setupExperiment(tolerance=tolerance, startTime=0.0)
            fmu.fmu.enterInitializationMode()
            assert fmu.get("rtol") == [1e-7]
            fmu.fmu.exitInitializationMode()
            for k in range(300):
                fmu.fmu.doStep(k * 1e-3, 1e-3)
            finals[tolerance] = fmu.get("w")[0]
    assert finals[1e-3] == finals[None] != finals[1e-10]
    assert abs(finals[None] - finals[1e-10]) < 1e-5 * abs(finals[1e-10])
    description = read_model_description(str(built_fmus["AntiSlipPlant"]))
    assert "tighter of its parameter rtol and the tolerance of fmi2SetupExperiment" in description.description


def test_the_controller_says_why_it_ignores_the_tolerance(built_fmus):
    description = read_model_description(str(built_fmus["AntiSlipController"]))
    assert "tolerance of fmi2SetupExperiment does not apply" in description.description
