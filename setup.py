"""Packaging beyond pyproject.toml: the FMU adapter scripts and the scenarios go into the package,
and the master's C stepping loop is compiled.

A wheel installs the top-level ``fmus/`` and ``scenarios/`` folders as ``antislip_fmu/fmu_sources``
and ``antislip_fmu/scenarios`` (see ``antislip_fmu/files/locations.py``), so an installed package builds
FMUs and runs the shipped scenarios from any folder. pyproject.toml cannot map extra folders next
to the packages it finds; everything else about the package is declared there.

``antislip_fmu/cosim/stepping.c`` (its structures in ``stepping.h``) becomes the extension
``antislip_fmu.cosim._stepping``: the co-simulation master's loop (exchange, recording, doStep)
without a Python call between two FMI calls (``antislip_fmu/cosim/kernel.py``). It needs a C
compiler and the Python headers at install time, as building the FMUs does at run time.
"""

from setuptools import Extension, find_packages, setup

#: Package name inside the wheel -> folder in the source tree.
DATA_FOLDERS = {"antislip_fmu.fmu_sources": "fmus", "antislip_fmu.scenarios": "scenarios"}

#: The master's C stepping loop (warnings on; the tests compile it with -Werror as well). Its header
#: ``stepping.h`` (the structures) is a dependency: a change rebuilds the extension, and an sdist ships it.
STEPPING_LOOP = Extension("antislip_fmu.cosim._stepping", ["antislip_fmu/cosim/stepping.c"],
                          depends=["antislip_fmu/cosim/stepping.h"], extra_compile_args=["-O2", "-Wall", "-Wextra"])

setup(packages=find_packages(include=["antislip_fmu", "antislip_fmu.*"]) + list(DATA_FOLDERS),
      package_dir=DATA_FOLDERS, ext_modules=[STEPPING_LOOP])
