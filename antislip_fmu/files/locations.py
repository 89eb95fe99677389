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
#: The shipped study files.
STUDY_DIR = SCENARIO_DIR / "studies"


def shipped_files(folder: Path) -> dict[str, Path]:
    """Name -> path of the shipped TOML files in ``folder`` (:data:`SCENARIO_DIR` or :data:`STUDY_DIR`),
    in name order; a file's name is its file name without ``.toml`` (``paper_adaptive``)."""
    return {path.stem: path for path in sorted(folder.glob("*.toml"))}


def default_fmu_dir() -> Path:
    """Where ``antislip build`` writes, and runs look for, the built FMUs by default."""
    return FMU_SOURCE_DIR if FMU_SOURCE_DIR == _CHECKOUT / "fmus" else Path.cwd() / "fmus"
