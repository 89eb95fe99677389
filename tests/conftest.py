"""Shared fixtures: the project's FMUs and the master's test FMUs, each built once per test session."""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings
from hypothesis.configuration import set_hypothesis_home_dir

sys.path.insert(0, str(Path(__file__).parent))  # tests/reference.py and friends

# Tests write only into temporary folders: Hypothesis keeps no example database, and its caches
# (.hypothesis/ in the working directory by default) go to a folder of this session.
_HYPOTHESIS_HOME = tempfile.mkdtemp(prefix="antislip-hypothesis-")
set_hypothesis_home_dir(_HYPOTHESIS_HOME)
settings.register_profile("antislip", database=None)
settings.load_profile("antislip")


def pytest_addoption(parser):
    """``--full``: the whole suite, the tests marked ``slow`` included (CI and the README's test command)."""
    parser.addoption("--full", action="store_true",
                     help="run the whole suite, the tests marked slow included (default: the fast tier)")


def pytest_collection_modifyitems(config, items):
    """The default run is the fast tier: tests marked ``slow`` are deselected (not skipped) unless
    ``--full`` is given or a ``-m`` expression chooses the tests."""
    if config.getoption("--full") or config.getoption("markexpr"):
        return
    slow = [item for item in items if "slow" in item.keywords]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if "slow" not in item.keywords]


def pytest_sessionfinish(session, exitstatus):
    """Remove this session's Hypothesis folder."""
    shutil.rmtree(_HYPOTHESIS_HOME, ignore_errors=True)


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> dict[str, Path]:
    """Model name -> path of the freshly built FMU (``antislip build`` into a temporary folder)."""
    from antislip_fmu.export.build import build_all

    dest = tmp_path_factory.mktemp("fmus")
    return {path.stem: path for path in build_all(dest_dir=dest)}


@pytest.fixture(scope="session")
def plant_fmu(built_fmus) -> Path:
    """Path of the freshly built AntiSlipPlant.fmu."""
    return built_fmus["AntiSlipPlant"]


@pytest.fixture(scope="session")
def controller_fmu(built_fmus) -> Path:
    """Path of the freshly built AntiSlipController.fmu."""
    return built_fmus["AntiSlipController"]


@pytest.fixture(scope="session")
def fmu_dir(built_fmus) -> Path:
    """Folder of the freshly built project FMUs (the ``--fmu-dir`` of a run)."""
    return built_fmus["AntiSlipPlant"].parent


@pytest.fixture(scope="session")
def cosim_fmus(tmp_path_factory) -> dict[str, Path]:
    """Short name -> path of the master's test FMUs (tests/fmus/), built into a temporary folder."""
    from testfmus import build_test_fmus

    return build_test_fmus(tmp_path_factory.mktemp("cosim_fmus"))
