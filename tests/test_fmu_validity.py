"""Both FMUs pass FMPy's validation, through the API and the ``fmpy validate`` command."""

import subprocess

import pytest
from fmpy.validation import validate_fmu

from fmu_helpers import FMPY


@pytest.mark.parametrize("model", ["AntiSlipPlant", "AntiSlipController"])
@pytest.mark.slow
def test_fmpy_validate_reports_no_problem(built_fmus, model):
    path = built_fmus[model]
    assert validate_fmu(str(path)) == []
    run = subprocess.run(FMPY + ["validate", str(path)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "No problems found" in run.stdout
