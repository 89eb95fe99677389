"""Hosts that run the built FMUs outside the test process: a C program, clean Python processes.

Shared by the native-layer and interoperability tests. Under ``CI=true`` a host that cannot be
set up is a failure (:func:`require`), never a skip.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import extract, read_model_description

from antislip_fmu import hosts
from antislip_fmu.hosts import BARE_ENV  # noqa: F401  (re-exported for the tests)

HERE = Path(__file__).resolve().parent


def require(condition: bool, why: str) -> None:
    """Skip when ``condition`` is false, except under CI, where it fails."""
    if not condition:
        if os.environ.get("CI") == "true":
            pytest.fail(f"required host not available under CI: {why}")
        pytest.skip(why)


def compile_c_host(dest: Path) -> Path:
    """Compile the C host (``antislip_fmu/native/fmu_host.c``) into ``dest``; return the executable."""
    try:
        return hosts.compile_c_host(dest)
    except hosts.HostUnavailable as missing:
        require(False, str(missing))


def compile_test_host(name: str, dest: Path) -> Path:
    """Compile ``tests/native/<name>.c`` (a C host of the tests) into ``dest``; return the executable."""
    import shutil

    from antislip_fmu.native.compiler import NATIVE_DIR, WARNINGS, fmi_header_dir

    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    require(compiler is not None, "no C compiler (set CC, or install gcc)")
    exe = dest / name
    done = subprocess.run([compiler, *WARNINGS, f"-I{fmi_header_dir()}", f"-I{NATIVE_DIR}", str(HERE / "native" / f"{name}.c"),
                           "-o", str(exe), "-ldl", "-lpthread"], capture_output=True, text=True)
    assert done.returncode == 0 and not done.stderr, done.stderr
    return exe


class ExtractedFMU:
    """An FMU unpacked into a folder: its library, resource URI, GUID and value references."""

    def __init__(self, fmu: Path, folder: Path):
        self.folder = Path(extract(str(fmu), unzipdir=str(folder)))
        self.description = read_model_description(str(fmu))
        self.model = self.description.coSimulation.modelIdentifier
        self.library = self.folder / "binaries" / "linux64" / f"{self.model}.so"
        self.resource_uri = (self.folder / "resources").as_uri()
        self.guid = self.description.guid
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}


def run_c_host(host: Path, fmu: ExtractedFMU, steps: int, step_size: float, names: list[str],
               env: dict | None = None, wrapper: list[str] | None = None, timeout: float = 300):
    """Run the C host on an extracted FMU; return (completed process, {name: value})."""
    command = [*(wrapper or []), *hosts.c_host_command(host, fmu.library, fmu.resource_uri, fmu.guid, steps, step_size,
                                                       [fmu.vr[n] for n in names])]
    done = subprocess.run(command, capture_output=True, text=True, env=env if env is not None else BARE_ENV,
                          timeout=timeout)
    values = hosts.parse_c_host_output(done.stdout)
    return done, {n: values[fmu.vr[n]] for n in names if fmu.vr[n] in values}


def pyenv_python(version: str) -> Path | None:
    """The interpreter of a pyenv-installed Python ``version`` (``"3.10"``), if there is one."""
    root = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    for candidate in sorted(root.glob(f"{version}.*"), reverse=True):
        exe = candidate / "bin" / f"python{version}"
        if exe.is_file():
            return exe
    return None


def fmpy_only_venv(version: str, cache: Path) -> Path:
    """A venv of Python ``version`` with only FMPy installed (not this project); its python.

    Created once under ``cache`` (pip needs the package index) and reused. Two test runs on one
    machine may ask for it at once: creation holds a lock on ``cache/<name>.lock``, and a venv
    counts as ready only once FMPy is installed in it (a marker file written last), so a run never
    uses a venv that another run is still filling.
    """
    import fcntl

    base = pyenv_python(version) if version != "current" else Path(sys.executable)
    require(base is not None, f"no Python {version} (pyenv) on this machine")
    venv = cache / f"fmpy-only-{version}"
    python, ready = venv / "bin" / "python", venv / ".fmpy-installed"
    with open(cache / f"fmpy-only-{version}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not ready.is_file():
            subprocess.run([str(base), "-m", "venv", "--clear", str(venv)], check=True, capture_output=True)
            done = subprocess.run([str(python), "-m", "pip", "install", "-q", "fmpy"], capture_output=True, text=True)
            require(done.returncode == 0, f"pip install fmpy into a Python {version} venv failed: {done.stderr[-500:]}")
            ready.write_text("fmpy installed\n")
    return python
