"""Shared fixtures: the project's FMUs built once per test session into a temporary folder."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # tests/reference.py and friends


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> dict[str, Path]:
    """Model name -> path of the freshly built FMU (``antislip build`` into a temporary folder)."""
    from antislip_fmu.build import build_all

    dest = tmp_path_factory.mktemp("fmus")
    return {path.stem: path for path in build_all(dest_dir=dest)}


@pytest.fixture(scope="session")
def plant_fmu(built_fmus) -> Path:
    """Path of the freshly built AntiSlipPlant.fmu."""
    return built_fmus["AntiSlipPlant"]
