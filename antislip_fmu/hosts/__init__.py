"""Other FMI hosts that run the project's FMUs, each in a process of its own.

Every host runs the FMUs (or the exported SSP of a scenario) as its own users would, and records
the plant at every communication point as a :class:`Trajectory`: ``time, w, v, slip, i`` (plant
outputs), ``u`` (the plant's input as the host reports it) and ``controller_u`` (the controller's
output as the host reports it). The hosts:

* ``fmpy``: FMPy alone couples the two FMUs (Gauss-Seidel, plant first; :data:`FMPY_CLOSED_LOOP`),
  in any Python that has FMPy (also one without this project);
* ``ecos``: Ecos in-process through ecospy, from the SSP (:data:`ECOS_SCRIPT`);
* ``libcosim``: libcosim through libcosimpy, from the SSP (:data:`LIBCOSIM_SCRIPT`);
* ``ecos-cli``: the standalone ``ecos`` program shipped in the ecospy wheel, from a bare
  environment (``env -i PATH=/usr/bin:/bin HOME=...``), from the SSP;
* ``c``: a C program (:data:`FMU_HOST_SOURCE`) that dlopens one FMU and steps it alone.

A host that is not installed raises :class:`HostUnavailable`; one that is installed but fails
raises :class:`HostFailed` with the end of its output. Each run happens in a child process, so
the calling process is not affected by what a host does to its own process.
"""

from __future__ import annotations

import csv
import importlib.util
import os
import shutil
import stat
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import AntislipError
from ..locations import PACKAGE_DIR

HOSTS_DIR = Path(__file__).resolve().parent
#: FMPy-only closed loop: ``python fmpy_closed_loop.py PLANT.fmu CONTROLLER.fmu STEPS [OUT.csv]``.
FMPY_CLOSED_LOOP = HOSTS_DIR / "fmpy_closed_loop.py"
#: Ecos in-process: ``python ecos_inprocess.py SYSTEM.ssp STEPS STEP_SIZE OUT.csv``.
ECOS_SCRIPT = HOSTS_DIR / "ecos_inprocess.py"
#: libcosim: ``python libcosim_run.py SYSTEM.ssp STEPS STEP_SIZE OUT.csv``.
LIBCOSIM_SCRIPT = HOSTS_DIR / "libcosim_run.py"
#: A minimal C host: ``fmu_host LIBRARY RESOURCE_URI GUID STEPS STEP_SIZE [VR ...]``.
FMU_HOST_SOURCE = PACKAGE_DIR / "native" / "fmu_host.c"
#: Environment of a process that inherits nothing from this one (no venv, no PYTHON*, no LD_*).
BARE_ENV = {"PATH": "/usr/bin:/bin"}
#: Columns of a :class:`Trajectory` after ``time``.
COLUMNS = ("w", "v", "slip", "i", "u", "controller_u")
#: Plant outputs compared between hosts.
PLANT_OUTPUTS = ("w", "v", "slip", "i")
#: Longest a host may take for one run [s].
TIMEOUT = 900


class HostUnavailable(AntislipError):
    """The host is not installed here (the message says what to install)."""


class HostFailed(AntislipError, RuntimeError):
    """The host is installed but could not load or run the FMUs (the message quotes its output)."""


@dataclass
class Trajectory:
    """One host's record of a run.

    Attributes:
        host: the host's name (``fmpy``, ``ecos``, ``libcosim``, ``ecos-cli``).
        data: structured array, ``time`` [s] then :data:`COLUMNS` (``w`` [rad/s], ``v`` [m/s],
            ``slip`` [-], ``i`` [A], ``u`` and ``controller_u`` [V]), one row per communication point.
        wall_time: wall-clock time of the host's process [s] (start-up, loading and the run).
    """

    host: str
    data: np.ndarray
    wall_time: float


def read_trajectory(path: str | os.PathLike) -> np.ndarray:
    """A ``time,w,v,slip,i,u,controller_u`` CSV as written by the host scripts (structured array)."""
    return np.atleast_1d(np.genfromtxt(path, delimiter=",", names=True, deletechars=""))


def project_trajectory(result) -> np.ndarray:
    """The same columns from a result of this project's master.

    ``u`` and ``controller_u`` are both the recorded ``controller.u``: the value the connection
    carries to the plant for the step from that point.
    """
    data = np.zeros(len(result.data), dtype=[("time", float)] + [(name, float) for name in COLUMNS])
    data["time"] = result["time"]
    for name in PLANT_OUTPUTS:
        data[name] = result[f"plant.{name}"]
    data["u"] = data["controller_u"] = result["controller.u"]
    return data


def max_relative_difference(data: np.ndarray, reference: np.ndarray, names=PLANT_OUTPUTS) -> float:
    """max over ``names`` of max_k |data - reference| / max_k |reference| (rows matched by index)."""
    if len(data) != len(reference):
        raise ValueError(f"{len(data)} rows against {len(reference)} in the reference")
    return max(float(np.max(np.abs(data[n] - reference[n])) / max(np.max(np.abs(reference[n])), 1e-300))
               for n in names)


def _run(host: str, command: list[str], env: dict | None = None, cwd: Path | None = None):
    """Run a host's command; returns (completed process, wall time [s]); raises :class:`HostFailed`."""
    start = time.perf_counter()
    try:
        done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=cwd, timeout=TIMEOUT)
    except subprocess.TimeoutExpired as error:
        raise HostFailed(f"{host}: no result within {TIMEOUT} s ({' '.join(command)})") from error
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise HostFailed(f"{host}: exit code {done.returncode} from {' '.join(command)}:\n"
                         f"{(done.stderr or done.stdout)[-2000:]}")
    return done, wall


def _require_module(host: str, module: str, python: str | os.PathLike) -> None:
    if Path(python) == Path(sys.executable):
        found = importlib.util.find_spec(module) is not None
    else:
        found = subprocess.run([str(python), "-c", f"import importlib.util, sys; "
                                f"sys.exit(importlib.util.find_spec({module!r}) is None)"]).returncode == 0
    if not found:
        raise HostUnavailable(f"{host}: the Python module {module} is not installed in {python} "
                              f"(pip install {module})")


def run_fmpy_loop(plant: str | os.PathLike, controller: str | os.PathLike, steps: int, workdir: str | os.PathLike,
                  python: str | os.PathLike = sys.executable) -> Trajectory:
    """FMPy alone couples the two FMUs for ``steps`` steps of 1 ms (Gauss-Seidel, plant first)."""
    _require_module("fmpy", "fmpy", python)
    out = Path(workdir) / "fmpy.csv"
    _done, wall = _run("fmpy", [str(python), str(FMPY_CLOSED_LOOP), str(plant), str(controller), str(steps),
                                str(out)])
    return Trajectory("fmpy", read_trajectory(out), wall)


def _run_ssp_script(host: str, module: str, script: Path, ssp, steps: int, step_size: float, workdir,
                    python) -> Trajectory:
    _require_module(host, module, python)
    out = Path(workdir) / f"{host}.csv"
    _done, wall = _run(host, [str(python), str(script), str(ssp), str(steps), repr(step_size), str(out)])
    return Trajectory(host, read_trajectory(out), wall)


def run_ecos(ssp: str | os.PathLike, steps: int, step_size: float, workdir: str | os.PathLike,
             python: str | os.PathLike = sys.executable) -> Trajectory:
    """Ecos in-process (ecospy) runs the SSP for ``steps`` steps of ``step_size`` [s]."""
    return _run_ssp_script("ecos", "ecospy", ECOS_SCRIPT, ssp, steps, step_size, workdir, python)


def run_libcosim(ssp: str | os.PathLike, steps: int, step_size: float, workdir: str | os.PathLike,
                 python: str | os.PathLike = sys.executable) -> Trajectory:
    """libcosim (libcosimpy) runs the SSP for ``steps`` steps of ``step_size`` [s]."""
    return _run_ssp_script("libcosim", "libcosimpy", LIBCOSIM_SCRIPT, ssp, steps, step_size, workdir, python)


def ecos_program_in_wheel() -> Path:
    """The ``ecos`` program shipped in the installed ecospy wheel (``ecospy/binaries/ecos``)."""
    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        raise HostUnavailable("ecos-cli: the ecos program ships in the ecospy wheel, which is not installed "
                              "(pip install ecospy)")
    program = Path(list(spec.submodule_search_locations)[0]) / "binaries" / "ecos"
    if not program.is_file():
        raise HostUnavailable(f"ecos-cli: {program} is missing from the installed ecospy")
    return program


def run_ecos_cli(ssp: str | os.PathLike, steps: int, step_size: float, workdir: str | os.PathLike) -> Trajectory:
    """The standalone ``ecos`` program runs the SSP from a bare environment; its CSV as a trajectory.

    The wheel ships the program without its executable bit, so it is copied into ``workdir`` and
    made executable there. It runs with only ``PATH=/usr/bin:/bin`` and ``HOME`` set (no
    ``LD_PRELOAD``, no Python variables), in ``workdir``, where it writes ``<ssp name>.csv``
    (values printed with 6 decimals). The program adds ``h`` to its clock at every step and stops
    before a step that would pass the stop time on that clock, so a stop time of exactly
    ``steps * h`` loses the last step whenever the sum runs above the decimal value (0.1 s, 0.5 s
    and 1 s at 1 ms do; 2 s does not); the stop time passed is therefore ``(steps + 1/2) h``.
    """
    workdir = Path(workdir)
    program = workdir / "ecos"
    shutil.copyfile(ecos_program_in_wheel(), program)
    program.chmod(program.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    home = workdir / "home"
    home.mkdir(exist_ok=True)
    ssp = Path(ssp).resolve()
    _done, wall = _run("ecos-cli", ["env", "-i", "PATH=/usr/bin:/bin", f"HOME={home}", str(program), "simulate",
                                    "--path", str(ssp), "--stopTime", repr((steps + 0.5) * step_size), "--stepSize",
                                    repr(step_size), "--parameterSet", "scenario"], env=BARE_ENV, cwd=workdir)
    return Trajectory("ecos-cli", read_ecos_csv(workdir / f"{ssp.stem}.csv"), wall)


def read_ecos_csv(path: str | os.PathLike) -> np.ndarray:
    """The ecos program's CSV (``iterations, time, <instance>::<variable>[TYPE], ...``) as a trajectory."""
    names = {"time": "time", **{f"plant::{n}[REAL]": n for n in ("w", "v", "slip", "i", "u")},
             "controller::u[REAL]": "controller_u"}
    with open(path, newline="") as handle:
        reader = csv.reader(handle, skipinitialspace=True)
        header = next(reader)
        index = {names[column]: k for k, column in enumerate(header) if column in names}
        missing = sorted(set(names.values()) - set(index))
        if missing:
            raise HostFailed(f"ecos-cli: {path} has no column for {', '.join(missing)}")
        rows = [[float(row[index[n]]) for n in ("time", *COLUMNS)] for row in reader]
    return np.array([tuple(r) for r in rows], dtype=[("time", float)] + [(n, float) for n in COLUMNS])


def compile_c_host(dest: str | os.PathLike) -> Path:
    """Compile the C host (:data:`FMU_HOST_SOURCE`) into ``dest``; return the executable.

    Raises:
        HostUnavailable: no C compiler (``$CC``, ``cc`` or ``gcc``).
        HostFailed: the compiler rejected the source.
    """
    from ..native.compiler import fmi_header_dir

    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not compiler:
        raise HostUnavailable("c: no C compiler (set CC, or install gcc)")
    exe = Path(dest) / "fmu_host"
    _run("c", [compiler, "-Wall", "-Wextra", "-Werror", f"-I{fmi_header_dir()}", str(FMU_HOST_SOURCE), "-o",
               str(exe), "-ldl"])
    return exe


def c_host_command(host: str | os.PathLike, library: str | os.PathLike, resource_uri: str, guid: str, steps: int,
                   step_size: float, value_references: list[int]) -> list[str]:
    """The command line of the C host: load ``library``, step ``steps`` times, print ``vr=value`` lines."""
    return [str(host), str(library), resource_uri, guid, str(steps), repr(step_size),
            *(str(vr) for vr in value_references)]


def parse_c_host_output(stdout: str) -> dict[int, float]:
    """The C host's ``vr=value`` lines: value reference -> value."""
    values = {}
    for line in stdout.splitlines():
        vr, sep, value = line.partition("=")
        if sep and vr.isdigit():
            values[int(vr)] = float(value)
    return values
