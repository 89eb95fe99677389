"""Compile the FMUs' native layer (``fmi2_layer.c`` + ``interpreter.c``) for one FMU.

The layer links the shared libpython of the interpreter that runs the build and records that
interpreter's home, so the FMU starts the same Python in a host that runs none (an environment
variable, ``ANTISLIP_PYTHONHOME``, overrides the home). The FMI 2.0 headers come from the installed
FMPy (``fmpy/c-code``), so no copy of them lives in this project.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

from ..errors import BuildError

NATIVE_DIR = Path(__file__).resolve().parent
#: The C sources of the layer, compiled together into one shared library.
SOURCES = ("fmi2_layer.c", "interpreter.c")
#: Warnings are errors: the layer must compile clean.
WARNINGS = ("-Wall", "-Wextra", "-Werror")
#: FMI platform folder of this machine (only Linux x86-64 is built here).
PLATFORM = "linux64"


@dataclass(frozen=True)
class PythonRuntime:
    """The interpreter an FMU is built for.

    Attributes:
        home: its prefix (``sys.base_prefix``), where ``lib/pythonX.Y`` holds the standard library.
        version: ``"major.minor"``.
        include_dir: its C headers.
        library_dir: the folder of its shared libpython.
        soname: the shared libpython's file name, e.g. ``libpython3.11.so.1.0``.
    """

    home: str
    version: str
    include_dir: str
    library_dir: str
    soname: str

    @property
    def link_name(self) -> str:
        """``python3.11`` for ``-lpython3.11``."""
        return "python" + self.version + (sys.abiflags or "")


def build_runtime() -> PythonRuntime:
    """The interpreter running this build, checked to provide a shared libpython and its headers.

    Raises:
        BuildError: no shared libpython (a statically linked interpreter) or no C headers.
    """
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    library_dir = sysconfig.get_config_var("LIBDIR") or ""
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    include_dir = sysconfig.get_paths()["include"]
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or not (Path(library_dir) / soname).is_file():
        raise BuildError(f"the FMUs link libpython, but this Python ({sys.executable}) has no shared libpython "
                         f"({Path(library_dir) / soname} not found); build with a Python configured with "
                         f"--enable-shared (pyenv: PYTHON_CONFIGURE_OPTS=--enable-shared)")
    if not (Path(include_dir) / "Python.h").is_file():
        raise BuildError(f"the FMUs' native layer needs the Python {version} C headers: {include_dir}/Python.h "
                         f"not found (Debian: apt-get install python{version}-dev)")
    return PythonRuntime(home=sys.base_prefix, version=version, include_dir=include_dir,
                         library_dir=library_dir, soname=soname)


def fmi_header_dir() -> Path:
    """The FMI 2.0 headers shipped with FMPy."""
    import fmpy

    folder = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (folder / "fmi2Functions.h").is_file():
        raise BuildError(f"FMI 2.0 headers not found in {folder} (is FMPy installed completely?)")
    return folder


def c_compiler() -> str:
    """The C compiler: ``$CC``, else ``cc`` or ``gcc`` on PATH."""
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not compiler:
        raise BuildError("no C compiler found (set CC, or install gcc): the FMUs' native layer is compiled at build")
    return compiler


def _c_string(value: str) -> str:
    """``value`` as a C string literal for a ``-D`` definition."""
    escaped = value.replace("\\", "\\\\").replace('"', '\\"')
    return f'"{escaped}"'


def compile_layer(output: Path, *, model_identifier: str, module: str, package: str, guid: str,
                  runtime: PythonRuntime | None = None) -> Path:
    """Compile the native layer of one FMU into ``output`` (the ``<model>.so`` file).

    Args:
        output: path of the shared library to write.
        model_identifier: the model identifier, also the ``Fmi2Slave`` class name.
        module: name of the adapter module inside the private package.
        package: the FMU's private package name.
        guid: the GUID of the FMU's model description.
        runtime: the interpreter to link and record (default: :func:`build_runtime`).

    Raises:
        BuildError: the compiler failed (its output is in the message).
    """
    runtime = runtime or build_runtime()
    definitions = {
        "ANTISLIP_MODEL_IDENTIFIER": model_identifier, "ANTISLIP_MODULE": module, "ANTISLIP_PACKAGE": package,
        "ANTISLIP_GUID": guid, "ANTISLIP_PYTHON_HOME": runtime.home, "ANTISLIP_PYTHON_VERSION": runtime.version,
        "ANTISLIP_LIBPYTHON": runtime.soname,
    }
    command = [c_compiler(), "-std=gnu11", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", *WARNINGS,
               f"-I{runtime.include_dir}", f"-I{fmi_header_dir()}", f"-I{NATIVE_DIR}",
               *(f"-D{name}={_c_string(value)}" for name, value in definitions.items()),
               *(str(NATIVE_DIR / source) for source in SOURCES),
               "-o", str(output), f"-L{runtime.library_dir}", f"-l{runtime.link_name}",
               f"-Wl,-rpath,{runtime.library_dir}", "-ldl", "-lpthread"]
    output.parent.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0 or done.stderr.strip():
        raise BuildError(f"compiling the native layer of {model_identifier} failed:\n{shlex.join(command)}\n"
                         f"{done.stdout}{done.stderr}")
    return output
