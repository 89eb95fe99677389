"""Build the project's FMUs with PythonFMU and complete their model descriptions.

``build_fmu(script, dest_dir)`` packs one adapter script from ``fmus/`` together with this package
(as PythonFMU project files, so the FMU needs nothing installed beside a Python interpreter), then
rewrites ``modelDescription.xml``:

* SI units on every Real variable that has one, with the matching ``UnitDefinitions``;
* ``ModelStructure``: ``Outputs`` with their real input dependencies (empty for the plant, whose
  outputs depend on its state only; the controller's ``u`` depends on its inputs), and the
  ``InitialUnknowns`` that PythonFMU 0.7 leaves out (every output is calculated at initialisation),
  so that ``fmpy validate`` finds no problem.

The FMU is written to a temporary file and moved into place, so a failed build never leaves a
half-written ``.fmu`` behind.
"""

from __future__ import annotations

import importlib.util
import inspect
import os
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.dom import minidom
from xml.etree import ElementTree as ET

# Imported here, at the top: a process that later runs a PythonFMU FMU in-process gets the FMU's
# resources folder (with a bundled copy of pythonfmu, without the binaries) put first on sys.path;
# a pythonfmu imported after that would build FMUs with no binaries.
import pythonfmu
from pythonfmu.builder import FmuBuilder

from .cosim.recording import atomic_write

PACKAGE_DIR = Path(__file__).resolve().parent
#: The adapter scripts, next to the package in a source checkout.
FMU_SOURCE_DIR = PACKAGE_DIR.parent / "fmus"
#: Model names of the project's FMUs, in build order.
MODEL_NAMES = ("AntiSlipPlant", "AntiSlipController")


class BuildError(RuntimeError):
    """An FMU could not be built (the message names the script and the reason)."""


def _load_adapter(script: Path):
    """Import an adapter script and return its ``Fmi2Slave`` subclass defined there."""
    from pythonfmu import Fmi2Slave

    spec = importlib.util.spec_from_file_location(f"_antislip_adapter_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    classes = [obj for _n, obj in inspect.getmembers(module, inspect.isclass)
               if issubclass(obj, Fmi2Slave) and obj is not Fmi2Slave and obj.__module__ == module.__name__]
    if len(classes) != 1:
        raise BuildError(f"{script}: expected exactly one Fmi2Slave subclass, found {[c.__name__ for c in classes]}")
    return classes[0]


def complete_model_description(xml_text: bytes, units: dict[str, str],
                               output_dependencies: dict[str, list[str]]) -> bytes:
    """Add units, unit definitions, output dependencies and initial unknowns to a model description.

    Args:
        xml_text: ``modelDescription.xml`` as written by PythonFMU.
        units: variable name -> unit symbol.
        output_dependencies: output name -> names of the inputs it depends on directly.

    Returns:
        the completed XML document (UTF-8).
    """
    root = ET.fromstring(xml_text)
    variables = root.find("ModelVariables").findall("ScalarVariable")
    index = {sv.get("name"): k + 1 for k, sv in enumerate(variables)}
    for sv in variables:
        unit = units.get(sv.get("name"))
        real = sv.find("Real")
        if unit and real is not None:
            real.set("unit", unit)

    used = sorted(set(units.values()))
    if used:
        definitions = ET.Element("UnitDefinitions")
        for unit in used:
            ET.SubElement(definitions, "Unit", name=unit)
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, definitions)

    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = [sv.get("name") for sv in variables if sv.get("causality") == "output"]
    if outputs:
        outputs_node = ET.SubElement(structure, "Outputs")
        for name in outputs:
            deps = " ".join(str(index[d]) for d in output_dependencies.get(name, []))
            ET.SubElement(outputs_node, "Unknown", index=str(index[name]), dependencies=deps)
        initial = ET.SubElement(structure, "InitialUnknowns")
        for name in outputs:
            ET.SubElement(initial, "Unknown", index=str(index[name]))
    pretty = minidom.parseString(ET.tostring(root, encoding="utf-8")).toprettyxml(indent="  ", encoding="UTF-8")
    return b"\n".join(line for line in pretty.splitlines() if line.strip())


def build_fmu(script: str | os.PathLike, dest_dir: str | os.PathLike) -> Path:
    """Build one FMU from an adapter script into ``dest_dir``; return the path of the ``.fmu``.

    Raises:
        BuildError: the script is missing, PythonFMU fails, or it has no binary for this platform.
    """
    if not FmuBuilder.has_binary():
        raise BuildError(f"pythonfmu was imported from {Path(pythonfmu.__file__).parent}, which has no FMU binary "
                         f"for this platform: a PythonFMU FMU ran in this process before the build and put its "
                         f"resources folder first on sys.path; build in a fresh process (antislip build) or "
                         f"import antislip_fmu.build before running FMUs")
    script = Path(script).resolve()
    if not script.is_file():
        raise BuildError(f"FMU script {script} does not exist")
    dest_dir = Path(dest_dir)
    dest_dir.mkdir(parents=True, exist_ok=True)
    adapter = _load_adapter(script)
    instance = adapter(instance_name="build", resources=str(script.parent))
    with tempfile.TemporaryDirectory(prefix="antislip_build_") as work:
        work = Path(work)
        package_copy = work / "antislip_fmu"
        _copy_package(package_copy)
        try:
            raw = Path(FmuBuilder.build_FMU(script, dest=work / "raw", project_files=[package_copy]))
        except Exception as exc:  # PythonFMU raises plain exceptions of many kinds
            raise BuildError(f"PythonFMU could not build {script.name}: {exc}") from exc
        finally:
            sys.modules.pop(script.stem, None)
        target = dest_dir / raw.name
        with zipfile.ZipFile(raw) as zipped:
            if not any(name.startswith("binaries/") for name in zipped.namelist()):
                raise BuildError(f"PythonFMU built {raw.name} without binaries (pythonfmu imported from "
                                 f"{Path(pythonfmu.__file__).parent})")
        with zipfile.ZipFile(raw) as source, atomic_write(target, "wb") as handle, \
                zipfile.ZipFile(handle, "w", zipfile.ZIP_DEFLATED) as out:
            for item in source.infolist():
                data = source.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = complete_model_description(data, instance.variables.units,
                                                      instance.variables.output_dependencies)
                out.writestr(item, data)
    return target


def _copy_package(destination: Path) -> None:
    """Copy this package's Python sources (no caches) to ``destination``."""
    for source in PACKAGE_DIR.rglob("*.py"):
        if "__pycache__" in source.parts:
            continue
        target = destination / source.relative_to(PACKAGE_DIR)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(source.read_bytes())


def build_all(dest_dir: str | os.PathLike | None = None, source_dir: str | os.PathLike | None = None) -> list[Path]:
    """Build every adapter script found in ``source_dir`` (default ``fmus/``) into ``dest_dir``.

    Returns:
        the paths of the built FMUs, in :data:`MODEL_NAMES` order.

    Raises:
        BuildError: no adapter scripts found, or a build failed.
    """
    source_dir = Path(source_dir) if source_dir is not None else FMU_SOURCE_DIR
    dest_dir = Path(dest_dir) if dest_dir is not None else source_dir
    scripts = [source_dir / f"{name}.py" for name in MODEL_NAMES if (source_dir / f"{name}.py").is_file()]
    if not scripts:
        raise BuildError(f"no FMU scripts ({', '.join(n + '.py' for n in MODEL_NAMES)}) in {source_dir}")
    return [build_fmu(script, dest_dir) for script in scripts]
