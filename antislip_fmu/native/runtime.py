"""The Python runtime an FMU carries, so that it runs on a Linux machine without Python.

Each FMU holds, in ``binaries/linux64/<model>/pythonX.Y/``, the interpreter that built it:

* ``libpythonX.Y.so.1.0``: its shared library, stripped;
* ``pythonXY.zip``: bytecode of the standard-library modules the models and the interpreter's
  start-up import, found by running the models (:func:`traced_modules`), plus the whole
  ``encodings`` package; stored uncompressed, since unpacking a deflated entry would need ``zlib``,
  an extension module that needs a library outside glibc (the FMU archive compresses it anyway);
* ``lib-dynload/``: the extension modules among them, only those that need nothing but glibc (the
  others, such as ``zlib`` or ``_lzma``, are imported by the standard library as optional);
* and, in the FMU's ``documentation/licenses/``, the licence texts of what it bundles.

No absolute path of the build machine stays inside: bytecode names its source relative to the
archive, and the build folders compiled into the binaries (their library search path, the
interpreter's configured prefix, its build folder) are rewritten: a library search path becomes
``$ORIGIN`` (the library's own folder), and in every other such string the folders are replaced by
a neutral name. The layer always sets the interpreter's home and search path, so those compiled-in
defaults are never read.
"""

from __future__ import annotations

import importlib.metadata
import io
import json
import os
import py_compile
import re
import shutil
import struct
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import BuildError

#: Libraries of glibc itself (and its loader): an extension module that needs only these is bundled.
GLIBC_LIBRARIES = frozenset({"libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "librt.so.1",
                             "libutil.so.1", "ld-linux-x86-64.so.2"})
#: Modules never bundled although the models import them: they embed third-party code with
#: licences of their own (expat in pyexpat), and the models parse no XML at run time (ElementTree
#: works without them).
EXCLUDED_MODULES = frozenset({"pyexpat", "_elementtree"})
#: Packages bundled whole, whatever the trace saw (codecs are looked up by name at run time).
WHOLE_PACKAGES = ("encodings",)
#: The zip entries' fixed time stamp, so two builds of the same code give the same bytes.
ZIP_TIME = (1980, 1, 1, 0, 0, 0)

#: The script run by :func:`traced_modules` in an isolated interpreter (argument: a JSON list of
#: [folder, package, module, class] of each bundle). It imports every bundled module, the modules
#: that bundled functions import locally, runs one life cycle of each model (instantiate, set up,
#: initialise, step, read every variable, a rejected value and its formatted traceback, free) and
#: prints the names in ``sys.modules`` as JSON.
TRACE_SCRIPT = r'''
import ast, importlib, importlib.util, json, sys, traceback
from pathlib import Path

def local_imports(folder):
    names = set()
    for source in Path(folder).rglob("*.py"):
        for node in ast.walk(ast.parse(source.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for inner in ast.walk(node):
                    if isinstance(inner, ast.Import):
                        names.update(a.name for a in inner.names)
                    elif isinstance(inner, ast.ImportFrom) and inner.level == 0 and inner.module:
                        names.add(inner.module)
    return names

for folder, package, module, model in json.loads(sys.argv[1]):
    root = Path(folder) / package
    spec = importlib.util.spec_from_file_location(package, root / "__init__.py",
                                                  submodule_search_locations=[str(root)])
    entry = importlib.util.module_from_spec(spec)
    sys.modules[package] = entry
    spec.loader.exec_module(entry)
    for source in sorted(root.rglob("*.py")):
        if source.name != "__init__.py" or source.parent != root:
            parts = source.relative_to(root).with_suffix("").parts
            importlib.import_module(".".join((package,) + (parts[:-1] if parts[-1] == "__init__" else parts)))
    for name in sorted(local_imports(root)):
        if not name.startswith("_antislip_"):
            try:
                importlib.import_module(name)
            except ImportError:
                pass  # not in the standard library: not reached inside an FMU
    slave, table = entry.instantiate(module, model, "trace", folder, False)
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    step = slave.default_experiment.step_size if slave.default_experiment else 1e-3
    for k in range(20):
        slave.do_step(k * step, step)
    for kind, getter in ((b"R", slave.get_real), (b"I", slave.get_integer), (b"B", slave.get_boolean),
                         (b"S", slave.get_string)):
        refs = [vr for vr in range(len(table) // 3) if table[3 * vr:3 * vr + 1] == kind]
        if refs:
            getter(refs)
    reals = [vr for vr in range(len(table) // 3) if table[3 * vr:3 * vr + 2] == b"Rp"]
    try:
        slave.set_real(reals[:1], [float("nan")])
        slave.exit_initialization_mode()
    except Exception as error:
        "".join(traceback.format_exception(type(error), error, error.__traceback__))
    slave.terminate()
    del slave
    entry.release()
print(json.dumps(sorted(sys.modules)))
'''


@dataclass(frozen=True)
class RuntimeFiles:
    """What an FMU carries of its Python runtime.

    Attributes:
        files: path inside the runtime folder (``libpython3.11.so.1.0``, ``python311.zip``,
            ``lib-dynload/math.cpython-311-x86_64-linux-gnu.so``) -> content.
        licences: file name inside ``documentation/licenses/`` -> text.
        modules: the standard-library modules in the zip.
        extension_modules: the extension modules in ``lib-dynload/``.
        left_out: extension modules the models import but the FMU does not carry, with why.
    """

    files: dict[str, bytes]
    licences: dict[str, str]
    modules: tuple[str, ...]
    extension_modules: tuple[str, ...]
    left_out: dict[str, str]


def stdlib_zip_name(version: str) -> str:
    """File name of the zipped standard library: ``python311.zip`` for ``"3.11"``."""
    return "python" + version.replace(".", "") + ".zip"


# ---- which modules ---------------------------------------------------------------------------

def traced_modules(bundles: list[tuple[Path, str, str, str]]) -> list[str]:
    """Modules in ``sys.modules`` after the models ran in an isolated interpreter of this build.

    Args:
        bundles: for each model, (folder holding its private package, package name, adapter module,
            model class).

    Raises:
        BuildError: the models failed in the isolated interpreter (an import from outside the
            standard library and the bundle, or any other exception); its output is in the message.
    """
    argument = json.dumps([[str(folder), package, module, model] for folder, package, module, model in bundles])
    done = subprocess.run([sys.executable, "-I", "-S", "-c", TRACE_SCRIPT, argument], capture_output=True,
                          text=True, cwd=tempfile.gettempdir())
    if done.returncode != 0:
        raise BuildError("running the models in an isolated interpreter (the standard library only, as inside "
                         "an FMU) failed:\n" + done.stderr[-3000:])
    return json.loads(done.stdout.splitlines()[-1])


def _stdlib_source(stdlib: Path, name: str) -> tuple[Path, str] | None:
    """A module's source in the standard library and its path inside the zip, or None."""
    parts = name.split(".")
    for candidate, inside in ((stdlib.joinpath(*parts, "__init__.py"), "/".join(parts) + "/__init__.py"),
                              (stdlib.joinpath(*parts[:-1], parts[-1] + ".py"), "/".join(parts) + ".py")):
        if candidate.is_file():
            return candidate, inside
    return None


def _package_modules(stdlib: Path, package: str) -> list[str]:
    """``package`` and every module inside it (one level, as ``encodings`` is laid out)."""
    folder = stdlib / package
    return [package] + sorted(f"{package}.{source.stem}" for source in folder.glob("*.py") if source.stem != "__init__")


# ---- ELF: what a library needs, and the build paths inside it -------------------------------

DT_NEEDED, DT_STRTAB, DT_RPATH, DT_RUNPATH, DT_SONAME = 1, 5, 15, 29, 14
PT_LOAD, PT_DYNAMIC, SHT_DYNSYM = 1, 2, 11


def _dynamic(data: bytes | bytearray) -> tuple[int, list[tuple[int, int]]]:
    """(file offset of the dynamic string table, the dynamic section's (tag, value) entries) of an
    ELF64 little-endian shared library.

    Raises:
        BuildError: not such a library.
    """
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise BuildError("not a 64-bit little-endian ELF library")
    phoff, = struct.unpack_from("<Q", data, 0x20)
    phentsize, phnum = struct.unpack_from("<HH", data, 0x36)
    segments = [struct.unpack_from("<IIQQQQQQ", data, phoff + k * phentsize) for k in range(phnum)]
    dynamic = next((s for s in segments if s[0] == PT_DYNAMIC), None)
    if dynamic is None:
        raise BuildError("an ELF library without a dynamic section")
    entries, offset = [], dynamic[2]
    while True:
        tag, value = struct.unpack_from("<qQ", data, offset)
        if tag == 0:
            break
        entries.append((tag, value))
        offset += 16
    address = next(value for tag, value in entries if tag == DT_STRTAB)
    load = next(s for s in segments if s[0] == PT_LOAD and s[3] <= address < s[3] + s[5])
    return address - load[3] + load[2], entries


def _c_string(data: bytes | bytearray, offset: int) -> bytes:
    return bytes(data[offset:data.index(b"\0", offset)])


def needed_libraries(data: bytes) -> list[str]:
    """The ``DT_NEEDED`` entries of a shared library (the libraries it links)."""
    strtab, entries = _dynamic(data)
    return [_c_string(data, strtab + value).decode() for tag, value in entries if tag == DT_NEEDED]


def _dynamic_symbol_names(data: bytes | bytearray, strtab: int) -> set[int]:
    """File offsets of the names of the dynamic symbols (from the section headers, kept by strip)."""
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    names = set()
    for k in range(shnum):
        _name, kind, _flags, _addr, offset, size, _link, _info, _align, entsize = struct.unpack_from(
            "<IIQQQQIIQQ", data, shoff + k * shentsize)
        if kind == SHT_DYNSYM and entsize:
            names.update(strtab + struct.unpack_from("<I", data, offset + j * entsize)[0]
                         for j in range(size // entsize))
    return names


#: What replaces the folders of a build path inside a bundled binary (padded to the same length).
REMOVED_PATH = "/.build-path-removed"


def _neutral_path(text: bytes) -> bytes:
    """``text`` (a path) of the same length, its folders replaced by :data:`REMOVED_PATH` and ``_``,
    its last component kept: the linker shares a string's tail with shorter strings of the same
    ending (``3.11.7``, the version, is the tail of the prefix ``.../versions/3.11.7``), so the tail
    must stay as it was."""
    cut = text.rfind(b"/")
    if cut <= 0:
        return text
    return (REMOVED_PATH.encode() + b"_" * cut)[:cut] + text[cut:]


def without_build_paths(data: bytes, build_paths: list[str]) -> bytes:
    """``data`` (a shared library) with no string that starts with one of ``build_paths``.

    A library search path (``DT_RUNPATH``/``DT_RPATH``) becomes ``$ORIGIN`` (the library's own
    folder); in every other string that starts with a build path, the folders are replaced (see
    :func:`_neutral_path`), its length unchanged.

    Raises:
        BuildError: such a path sits inside a longer string, or a search path shares its bytes with
            another name (then it cannot be rewritten without changing something else).
    """
    patched = bytearray(data)
    strtab, entries = _dynamic(patched)
    shared_names = ({strtab + value for tag, value in entries if tag in (DT_NEEDED, DT_SONAME)}
                    | _dynamic_symbol_names(patched, strtab))
    for tag, value in entries:
        if tag in (DT_RPATH, DT_RUNPATH):
            start = strtab + value
            end = patched.index(b"\0", start)
            if any(start < name < end for name in shared_names) or end - start < len(b"$ORIGIN"):
                raise BuildError("a library search path shares its bytes with another name")
            patched[start:end] = b"$ORIGIN".ljust(end - start, b"\0")
    for path in build_paths:
        for match in re.finditer(re.escape(path.encode()), bytes(patched)):
            start = match.start()
            if start > 0 and patched[start - 1] != 0:
                raise BuildError(f"the build path {path} is part of a longer string in a bundled library")
            end = patched.index(b"\0", start)
            patched[start:end] = _neutral_path(bytes(patched[start:end]))
    return bytes(patched)


def _stripped(path: Path, work: Path) -> bytes:
    """A shared library without its symbol tables and debug information (``strip --strip-unneeded``)."""
    strip = os.environ.get("STRIP") or shutil.which("strip")
    if not strip:
        raise BuildError("no strip found (binutils): the bundled Python runtime is stripped at build")
    target = work / path.name
    done = subprocess.run([strip, "--strip-unneeded", "-o", str(target), str(path)], capture_output=True, text=True)
    if done.returncode != 0:
        raise BuildError(f"strip {path} failed: {done.stderr}")
    return target.read_bytes()


# ---- the runtime ------------------------------------------------------------------------------

def _licences(stdlib: Path) -> dict[str, str]:
    """The licence texts of what an FMU bundles: CPython, PythonFMU and this project."""
    texts = {"CPython.txt": (stdlib / "LICENSE.txt").read_text(encoding="utf-8")}
    for distribution, name in (("pythonfmu", "PythonFMU.txt"), ("antislip-fmu", "antislip-fmu.txt")):
        try:
            files = importlib.metadata.distribution(distribution).files or []
        except importlib.metadata.PackageNotFoundError:
            raise BuildError(f"{distribution} is not installed: its licence cannot be bundled") from None
        found = [f for f in files if Path(str(f)).name.upper().startswith("LICEN") and f.locate().is_file()]
        if not found:
            raise BuildError(f"the licence of {distribution} is not among its installed files")
        texts[name] = found[0].locate().read_text(encoding="utf-8")
    return texts


def build_paths() -> list[str]:
    """Folders of the build machine that a bundled binary may name: the interpreter's prefixes and
    its own build and source folders, longest first."""
    names = {sys.base_prefix, sys.base_exec_prefix, sys.prefix, sysconfig.get_config_var("abs_builddir"),
             sysconfig.get_config_var("abs_srcdir"), sysconfig.get_config_var("prefix"),
             sysconfig.get_config_var("exec_prefix")}
    return sorted({name for name in names if name and len(name) > 1}, key=len, reverse=True)


def bundled_runtime(library: Path, version: str, traced: list[str]) -> RuntimeFiles:
    """Assemble the runtime an FMU carries from the running interpreter.

    Args:
        library: the interpreter's shared libpython.
        version: its ``"major.minor"``.
        traced: module names the models import (:func:`traced_modules`).

    Raises:
        BuildError: strip is missing, or a binary cannot be cleaned of the build's paths.
    """
    stdlib = Path(sysconfig.get_paths()["stdlib"])
    dynload = Path(sysconfig.get_config_var("DESTSHARED") or stdlib / "lib-dynload")  # also from a venv
    suffix = sysconfig.get_config_var("EXT_SUFFIX")
    paths = build_paths()
    names = sorted(set(traced).union(*(_package_modules(stdlib, p) for p in WHOLE_PACKAGES)) - EXCLUDED_MODULES)
    files: dict[str, bytes] = {}
    modules, extensions, left_out = [], [], {}
    buffer = io.BytesIO()
    with tempfile.TemporaryDirectory(prefix="antislip_runtime_") as work, \
            zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        work = Path(work)
        files[library.name] = without_build_paths(_stripped(library, work), paths)
        for name in names:
            top = name.split(".")[0]
            extension = dynload / f"{name}{suffix}"
            if "." not in name and extension.is_file():
                needs = sorted(set(needed_libraries(extension.read_bytes())) - GLIBC_LIBRARIES)
                if needs:
                    left_out[name] = f"needs {', '.join(needs)}"
                    continue
                files[f"lib-dynload/{extension.name}"] = without_build_paths(_stripped(extension, work), paths)
                extensions.append(name)
                continue
            found = _stdlib_source(stdlib, name)
            if found is None or top.startswith("_antislip_"):
                continue  # built in, frozen only, or the FMU's own package
            source, inside = found
            compiled = work / "bytecode.pyc"
            py_compile.compile(str(source), cfile=str(compiled), dfile=inside, doraise=True,
                               invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)
            entry = zipfile.ZipInfo(inside[:-3] + ".pyc", date_time=ZIP_TIME)
            archive.writestr(entry, compiled.read_bytes())
            modules.append(name)
    files[stdlib_zip_name(version)] = buffer.getvalue()
    for name, data in files.items():
        for path in paths:
            if path.encode() in data:
                raise BuildError(f"{name} of the bundled runtime still names the build folder {path}")
    return RuntimeFiles(files=files, licences=_licences(stdlib), modules=tuple(modules),
                        extension_modules=tuple(extensions), left_out=left_out)
