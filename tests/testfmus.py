"""Build the master's test FMUs from their real source files in ``tests/fmus/``.

* ``tests/fmus/Cosim<Name>.py``: one pythonfmu slave class per script, built like the project's own
  FMUs (``antislip_fmu.export.build.build_fmu``: the project's native layer, the script's imports bundled):
  Source, Gain, Integrator, Failing, Echo, Hold (a discrete Real input).
* ``tests/fmus/Cosim<Name>/``: a plain C FMU, ``Cosim<Name>.c`` and ``modelDescription.xml``, compiled
  with the system C compiler against fmpy's FMI 2.0 headers: Stop (asks to end the simulation).

Each script's docstring states the model's equations.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy

FMU_SOURCES = Path(__file__).parent / "fmus"
PYTHON_FMUS = tuple(sorted(p.stem[len("Cosim"):] for p in FMU_SOURCES.glob("Cosim*.py")))
C_FMUS = tuple(sorted(p.name[len("Cosim"):] for p in FMU_SOURCES.glob("Cosim*") if p.is_dir()))


def _build_c_fmu(folder: Path, target: Path) -> None:
    """Compile ``folder/<model>.c`` into ``binaries/<platform>/`` and zip it with the model description."""
    model = folder.name
    headers = Path(fmpy.__file__).parent / "c-code"
    work = target.with_suffix(".build")
    shutil.rmtree(work, ignore_errors=True)
    binary = work / "binaries" / fmpy.platform / f"{model}{fmpy.sharedLibraryExtension}"
    binary.parent.mkdir(parents=True)
    compiler = os.environ.get("CC", "cc")
    subprocess.run([compiler, "-shared", "-fPIC", "-O2", f"-I{headers}", "-o", str(binary), str(folder / f"{model}.c")],
                   check=True, capture_output=True, text=True)
    with zipfile.ZipFile(target, "w") as archive:
        archive.write(folder / "modelDescription.xml", "modelDescription.xml")
        archive.write(binary, binary.relative_to(work).as_posix())
        archive.write(folder / f"{model}.c", f"sources/{model}.c")
    shutil.rmtree(work, ignore_errors=True)


def build_test_fmus(dest: str | os.PathLike, names: tuple[str, ...] | None = None) -> dict[str, Path]:
    """Build the test FMUs into ``dest`` (skipping those already there).

    Parameters:
        dest: output folder.
        names: short names (``"Gain"``, ``"Stop"``, ...); default: all.

    Returns:
        the path of each built ``.fmu`` file by short name (``"Gain"`` -> ``dest/CosimGain.fmu``).
    """
    from antislip_fmu.export.build import build_fmu

    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    built: dict[str, Path] = {}
    for name in names or PYTHON_FMUS + C_FMUS:
        target = dest / f"Cosim{name}.fmu"
        if not target.exists():
            if name in C_FMUS:
                _build_c_fmu(FMU_SOURCES / f"Cosim{name}", target)
            else:
                build_fmu(FMU_SOURCES / f"Cosim{name}.py", dest)
        built[name] = target
    return built
