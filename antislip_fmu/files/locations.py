"""Where the project's shipped files are, in a source checkout and in an installed package.

In a checkout the FMU adapter scripts and the scenarios are the top-level ``fmus/`` and
``scenarios/`` folders; a wheel installs the same files inside the package as
``antislip_fmu/fmu_sources/`` and ``antislip_fmu/scenarios/`` (pyproject's package-dir mapping).
Built FMUs go to ``fmus/`` in a checkout, and to ``./fmus`` (in the working directory) otherwise.
"""

from __future__ import annotations

from pathlib import Path

#: The installed (or checked-out) package.
PACKAGE_DIR = Path(__file__).resolve().parents[1]
_CHECKOUT = PACKAGE_DIR.parent


def _shipped(installed: str, checkout: str) -> Path:
    inside = PACKAGE_DIR / installed
    return inside if inside.is_dir() else _CHECKOUT / checkout


#: The FMU adapter scripts (``AntiSlipPlant.py``, ``AntiSlipController.py``).
FMU_SOURCE_DIR = _shipped("fmu_sources", "fmus")
#: The shipped scenario files.
SCENARIO_DIR = _shipped("scenarios", "scenarios")


def default_fmu_dir() -> Path:
    """Where ``antislip build`` writes, and runs look for, the built FMUs by default."""
    return FMU_SOURCE_DIR if FMU_SOURCE_DIR == _CHECKOUT / "fmus" else Path.cwd() / "fmus"
