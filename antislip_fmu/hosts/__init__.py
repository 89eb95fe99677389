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
* ``c``: a C program (:data:`FMU_HOST_SOURCE`) that dlopens one FMU and steps it alone;
* ``omsimulator-api``: OMSimulator's Python API, from the SSP (:data:`OMSIMULATOR_API_SCRIPT`);
* ``omsimulator``: OMSimulator's executable, from a bare environment, on the SSP alone or through a
  Lua script that also sets the SSP's String parameters (:func:`omsimulator_lua`).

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
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from ..errors import AntislipError
from ..files.locations import PACKAGE_DIR
from . import isolation

HOSTS_DIR = Path(__file__).resolve().parent
#: FMPy-only closed loop: ``python fmpy_closed_loop.py PLANT.fmu CONTROLLER.fmu STEPS [OUT.csv]``.
FMPY_CLOSED_LOOP = HOSTS_DIR / "fmpy_closed_loop.py"
#: Ecos in-process: ``python ecos_inprocess.py SYSTEM.ssp STEPS STEP_SIZE OUT.csv``.
ECOS_SCRIPT = HOSTS_DIR / "ecos_inprocess.py"
#: libcosim: ``python libcosim_run.py SYSTEM.ssp STEPS STEP_SIZE OUT.csv``.
LIBCOSIM_SCRIPT = HOSTS_DIR / "libcosim_run.py"
#: OMSimulator's Python API: ``python omsimulator_api.py SYSTEM.ssp STEPS STEP_SIZE STOP_TIME OUT.csv TMPDIR``.
OMSIMULATOR_API_SCRIPT = HOSTS_DIR / "omsimulator_api.py"
#: OMSimulator built for this machine (``bin/OMSimulator``, ``lib/``): ``shared/tools/omsimulator`` beside
#: the checkout, unless ``$ANTISLIP_OMSIMULATOR`` names another folder.
OMSIMULATOR_HOME = PACKAGE_DIR.parent.parent / "shared" / "tools" / "omsimulator"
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
        log: what the host printed, where a caller needs it (OMSimulator's executable).
    """

    host: str
    data: np.ndarray
    wall_time: float
    log: str = ""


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


def bare_command(host: str, command: list[str], home: Path, hide_python: bool = False) -> list[str]:
    """``command`` to run from an empty environment (``PATH=/usr/bin:/bin`` and ``HOME=home``), and
    with ``hide_python`` also with every Python installation of this machine hidden
    (:mod:`antislip_fmu.hosts.isolation`).

    Raises:
        HostUnavailable: ``hide_python`` where a private mount namespace cannot be made.
    """
    if not hide_python:
        return ["env", "-i", "PATH=/usr/bin:/bin", f"HOME={home}", *command]
    try:
        return isolation.without_python(command, home=home)
    except isolation.NamespaceUnavailable as why:
        raise HostUnavailable(f"{host}: {why}") from None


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


def run_ecos_cli(ssp: str | os.PathLike, steps: int, step_size: float, workdir: str | os.PathLike,
                 hide_python: bool = False) -> Trajectory:
    """The standalone ``ecos`` program runs the SSP from a bare environment (with ``hide_python``,
    also with no Python installation visible: :func:`bare_command`); its CSV as a trajectory.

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
    command = [str(program), "simulate", "--path", str(ssp), "--stopTime", repr((steps + 0.5) * step_size),
               "--stepSize", repr(step_size), "--parameterSet", "scenario"]
    _done, wall = _run("ecos-cli", bare_command("ecos-cli", command, home, hide_python), env=BARE_ENV, cwd=workdir)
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


def omsimulator_home() -> Path:
    """The OMSimulator build to use (:data:`OMSIMULATOR_HOME` or ``$ANTISLIP_OMSIMULATOR``).

    Raises:
        HostUnavailable: it has no ``bin/OMSimulator`` or no ``lib/OMSimulator`` (its Python API).
    """
    home = Path(os.environ.get("ANTISLIP_OMSIMULATOR", OMSIMULATOR_HOME))
    if not ((home / "bin" / "OMSimulator").is_file() and (home / "lib" / "OMSimulator").is_dir()):
        raise HostUnavailable(f"omsimulator: no OMSimulator build (bin/OMSimulator, lib/OMSimulator) in {home}; "
                              f"set ANTISLIP_OMSIMULATOR to one")
    return home


def run_omsimulator_api(ssp: str | os.PathLike, steps: int, step_size: float, stop_time: float,
                        workdir: str | os.PathLike, python: str | os.PathLike = sys.executable) -> Trajectory:
    """OMSimulator's Python API runs the SSP (:data:`OMSIMULATOR_API_SCRIPT`) in ``workdir`` (where it
    also writes its default result file, ``model_res.mat``): ``steps + 2`` rows, the last after its
    final step to ``stop_time`` [s]."""
    lib = omsimulator_home() / "lib"
    _require_module("omsimulator-api", "lxml", python)
    workdir = Path(workdir)
    out = workdir / "omsimulator-api.csv"
    env = {**{k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}, "PYTHONPATH": str(lib)}
    _done, wall = _run("omsimulator-api", [str(python), str(OMSIMULATOR_API_SCRIPT), str(ssp), str(steps),
                                           repr(step_size), repr(stop_time), str(out), str(workdir / "temp")],
                      env=env, cwd=workdir)
    return Trajectory("omsimulator-api", read_trajectory(out), wall)


def ssp_string_parameters(ssp: str | os.PathLike) -> tuple[str, list[tuple[str, str, str]]]:
    """The system's name and the String values of the SSP's inline parameter sets, as
    ``(component, parameter, value)``."""
    with zipfile.ZipFile(ssp) as archive:
        root = ET.fromstring(archive.read("SystemStructure.ssd"))
    ssd, ssv = "{http://ssp-standard.org/SSP1/SystemStructureDescription}", \
        "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"
    system = root.find(f"{ssd}System")
    values = [(component.get("name"), parameter.get("name"), string.get("value"))
              for component in system.iter(f"{ssd}Component")
              for parameter in component.iter(f"{ssv}Parameter")
              for string in parameter.findall(f"{ssv}String")]
    return system.get("name"), values


def _lua_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def omsimulator_lua(ssp: str | os.PathLike, stop_time: float, result_file: str) -> str:
    """A Lua script for OMSimulator's executable that runs the SSP to ``stop_time`` [s] with its String
    parameters, which the executable cannot set from an SSP's parameter set: it imports the SSP, sets
    each with ``oms_setString`` after ``oms_instantiate`` (where the executable passes it to the FMU;
    set before, it is dropped), then initialises and simulates, writing ``result_file``."""
    system, strings = ssp_string_parameters(ssp)
    lines = ["-- runs an SSP with the String values of its parameter set (OMSimulator cannot read them from it)",
             "local function check(status, call)",
             "  if status ~= 0 then error(call .. ' failed with status ' .. status) end",
             "end",
             f"model = oms_importFile({_lua_string(str(Path(ssp).resolve()))})",
             "check(oms_setResultFile(model, " + _lua_string(result_file) + "), 'oms_setResultFile')",
             f"check(oms_setStopTime(model, {float(stop_time)!r}), 'oms_setStopTime')",
             "check(oms_instantiate(model), 'oms_instantiate')"]
    for component, name, value in strings:
        cref = f"{system}.{component}.{name}"
        lines.append(f"check(oms_setString(model .. {_lua_string('.' + cref)}, {_lua_string(value)}), "
                     f"{_lua_string('oms_setString ' + cref)})")
    lines += ["check(oms_initialize(model), 'oms_initialize')", "check(oms_simulate(model), 'oms_simulate')",
              "check(oms_terminate(model), 'oms_terminate')", "check(oms_delete(model), 'oms_delete')"]
    return "\n".join(lines) + "\n"


def run_omsimulator_cli(ssp: str | os.PathLike, stop_time: float, workdir: str | os.PathLike,
                        strings: bool = True, hide_python: bool = False) -> Trajectory:
    """OMSimulator's executable runs the SSP to ``stop_time`` [s] from a bare environment
    (``env -i PATH=/usr/bin:/bin HOME=...``), in ``workdir``: through :func:`omsimulator_lua` (``strings``),
    or on the SSP alone (``OMSimulator --stopTime=... SYSTEM.ssp``, the FMUs' start values for String
    parameters). With ``hide_python``, no Python installation is visible either (:func:`bare_command`).
    Its result file as a trajectory (:func:`read_omsimulator_csv`), its output as ``log``."""
    program = omsimulator_home() / "bin" / "OMSimulator"
    workdir = Path(workdir)
    home = workdir / "home"
    home.mkdir(exist_ok=True)
    result = "omsimulator_res.csv"
    if strings:
        script = workdir / "run.lua"
        script.write_text(omsimulator_lua(ssp, stop_time, result))
        arguments = [str(script)]
    else:
        arguments = [f"--stopTime={float(stop_time)!r}", f"--resultFile={result}", str(Path(ssp).resolve())]
    done, wall = _run("omsimulator", bare_command("omsimulator", [str(program), *arguments], home, hide_python),
                      env=BARE_ENV, cwd=workdir)
    return Trajectory("omsimulator", read_omsimulator_csv(workdir / result), wall, done.stdout + done.stderr)


def read_omsimulator_csv(path: str | os.PathLike) -> np.ndarray:
    """OMSimulator's CSV result (values with 12 significant digits) as a trajectory, one row per step.

    It writes a row after initialisation, two after every step (as the step left the values, then
    after passing the outputs on to the inputs) and one at the stop time; the trajectory holds the
    first and each step's second row: ``1 + steps`` rows, the last at the stop time.

    Raises:
        HostFailed: the file lacks a column or does not have that layout.
    """
    suffixes = {".plant.w": "w", ".plant.v": "v", ".plant.slip": "slip", ".plant.i": "i", ".plant.u": "u",
                ".controller.u": "controller_u"}
    with open(path, newline="") as handle:
        reader = csv.reader(handle, skipinitialspace=True)
        header = next(reader)
        rows = [[float(x) for x in row] for row in reader]
    index = {"time": header.index("time")} if "time" in header else {}
    index.update({name: k for k, column in enumerate(header) for suffix, name in suffixes.items()
                  if column.endswith(suffix)})
    missing = sorted({"time", *suffixes.values()} - set(index))
    if missing:
        raise HostFailed(f"omsimulator: {path} has no column for {', '.join(missing)}")
    if len(rows) % 2 or any(rows[k][index["time"]] != rows[k - 1][index["time"]] for k in range(2, len(rows) - 1, 2)):
        raise HostFailed(f"omsimulator: {path} has not one row after initialisation, two per step and one at the end")
    kept = rows[0:len(rows) - 1:2]
    return np.array([tuple(row[index[n]] for n in ("time", *COLUMNS)) for row in kept],
                    dtype=[("time", float)] + [(n, float) for n in COLUMNS])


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
