"""Packaging beyond pyproject.toml: the FMU adapter scripts and the scenarios go into the package.

A wheel installs the top-level ``fmus/`` and ``scenarios/`` folders as ``antislip_fmu/fmu_sources``
and ``antislip_fmu/scenarios`` (see ``antislip_fmu/locations.py``), so an installed package builds
FMUs and runs the shipped scenarios from any folder. pyproject.toml cannot map extra folders next
to the packages it finds; everything else about the package is declared there.
"""

from setuptools import find_packages, setup

#: Package name inside the wheel -> folder in the source tree.
DATA_FOLDERS = {"antislip_fmu.fmu_sources": "fmus", "antislip_fmu.scenarios": "scenarios"}

setup(packages=find_packages(include=["antislip_fmu", "antislip_fmu.*"]) + list(DATA_FOLDERS),
      package_dir=DATA_FOLDERS)
