"""Compile the FMUs' native layer: three small libraries per FMU (see ``layer.h``).

* ``<model>.so`` (``fmi2_entry.c``): what a host loads; links only the C library;
* ``<model>/layer.so`` (``fmi2_layer.c``): the FMI functions, on Python's stable ABI; it links no
  libpython, its Python symbols bind to the interpreter that runs when the entry loads it;
* ``<model>/runtime.so`` (``runtime.c``): starts the interpreter the FMU carries; compiled against
  that interpreter's headers, it links no libpython either.

The FMI 2.0 headers come from the installed FMPy (``fmpy/c-code``), so no copy of them lives in
this project. The build needs a C compiler and the headers and shared libpython of the Python that
runs it (the FMU carries that libpython, see :mod:`antislip_fmu.native.runtime`).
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
from .runtime import stdlib_zip_name

NATIVE_DIR = Path(__file__).resolve().parent
#: The libraries of an FMU's native layer: archive path (``{model}`` is the model identifier) -> its
#: C source, and whether it calls Python's C API (then its Python symbols stay unresolved at link).
LIBRARIES = {"{model}.so": ("fmi2_entry.c", False), "{model}/layer.so": ("fmi2_layer.c", True),
             "{model}/runtime.so": ("runtime.c", False)}
#: Warnings are errors: the layer must compile clean.
WARNINGS = ("-Wall", "-Wextra", "-Werror")
#: FMI platform folder of this machine (only Linux x86-64 is built here).
PLATFORM = "linux64"


@dataclass(frozen=True)
class PythonRuntime:
    """The interpreter an FMU is built for.

    Attributes:
        version: ``"major.minor"``.
        include_dir: its C headers.
        library_dir: the folder of its shared libpython.
        soname: the shared libpython's file name, e.g. ``libpython3.11.so.1.0``.
    """

    version: str
    include_dir: str
    library_dir: str
    soname: str

    @property
    def library(self) -> Path:
        """The shared libpython."""
        return Path(self.library_dir) / self.soname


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
    return PythonRuntime(version=version, include_dir=include_dir,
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


def compile_layer(output_dir: Path, *, model_identifier: str, module: str, package: str, guid: str,
                  runtime: PythonRuntime | None = None) -> dict[str, Path]:
    """Compile the native layer of one FMU (:data:`LIBRARIES`) into ``output_dir``.

    Args:
        output_dir: folder to write the libraries into, laid out as in ``binaries/linux64/``.
        model_identifier: the model identifier, also the ``Fmi2Slave`` class name.
        module: name of the adapter module inside the private package.
        package: the FMU's private package name.
        guid: the GUID of the FMU's model description.
        runtime: the interpreter whose headers are used and which the FMU carries (default:
            :func:`build_runtime`).

    Returns:
        archive path inside ``binaries/linux64/`` -> the compiled library.

    Raises:
        BuildError: the compiler failed or warned (its output is in the message).
    """
    runtime = runtime or build_runtime()
    definitions = {
        "ANTISLIP_MODEL_IDENTIFIER": model_identifier, "ANTISLIP_MODULE": module, "ANTISLIP_PACKAGE": package,
        "ANTISLIP_GUID": guid, "ANTISLIP_PYTHON_VERSION": runtime.version, "ANTISLIP_LIBPYTHON": runtime.soname,
        "ANTISLIP_STDLIB_ZIP": stdlib_zip_name(runtime.version),
    }
    built = {}
    for name, (source, uses_python) in LIBRARIES.items():
        path = name.format(model=model_identifier)
        output = output_dir / path
        output.parent.mkdir(parents=True, exist_ok=True)
        # the layer binds its Python symbols at load time, and to its own functions first (-Bsymbolic);
        # the other two must resolve everything they call without Python (--no-undefined)
        linking = ["-Wl,-Bsymbolic"] if uses_python else ["-Wl,--no-undefined"]
        command = [c_compiler(), "-std=gnu11", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", *WARNINGS,
                   f"-ffile-prefix-map={NATIVE_DIR}=.", f"-I{runtime.include_dir}", f"-I{fmi_header_dir()}",
                   f"-I{NATIVE_DIR}", *(f"-D{key}={_c_string(value)}" for key, value in definitions.items()),
                   str(NATIVE_DIR / source), "-o", str(output), *linking, "-ldl", "-lpthread"]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0 or done.stderr.strip():
            raise BuildError(f"compiling the native layer of {model_identifier} failed:\n{shlex.join(command)}\n"
                             f"{done.stdout}{done.stderr}")
        built[path] = output
    return built
