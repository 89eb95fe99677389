"""``antislip doctor``: can the built FMUs run here, and in which hosts?

For the FMUs at hand it reports

* the Python runtime each FMU starts in a host that runs no Python (home and version, as the
  build recorded them in ``resources/antislip_build.json``) and whether that home holds the
  standard library;
* whether the FMU's libpython resolves (``ldd`` on its binary, from a bare environment);
* for each host (:mod:`antislip_fmu.hosts`): FMPy (the two FMUs coupled in one process), Ecos
  in-process, the ``ecos`` program and libcosim (the SSP of the paper's adaptive scenario), and a
  C program that dlopens each FMU (compiled on the fly when a C compiler exists): whether it loads
  and steps them (:data:`CHECK_STEPS` steps of 1 ms). A host that is not installed is reported as
  ``not installed``, which is not a failure.

:func:`diagnose` returns the checks; :func:`format_table` prints them; any ``FAILED`` row makes the
command exit with 1.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from . import hosts

#: Steps of 1 ms each host runs.
CHECK_STEPS = 100
H = 1e-3
OK, FAILED, NOT_INSTALLED = "ok", "FAILED", "not installed"


@dataclass(frozen=True)
class Check:
    """One row of the doctor's table: what was checked, its status (ok, FAILED, not installed), details."""

    subject: str
    status: str
    detail: str


def build_record(fmu: Path) -> dict | None:
    """The runtime record the build wrote into the FMU (``resources/antislip_build.json``), if any."""
    from .build import BUILD_RECORD

    with zipfile.ZipFile(fmu) as archive:
        if BUILD_RECORD not in archive.namelist():
            return None
        return json.loads(archive.read(BUILD_RECORD))


def check_runtime(model: str, fmu: Path) -> Check:
    """The Python runtime an FMU starts in a host without Python, and whether its standard library is there."""
    record = build_record(fmu)
    if record is None:
        return Check(f"{model}: Python runtime", FAILED, "no resources/antislip_build.json: rebuild the FMU "
                                                         "(antislip build)")
    home, version = record["python_home"], record["python_version"]
    stdlib = Path(home) / "lib" / f"python{version}" / "os.py"
    override = os.environ.get("ANTISLIP_PYTHONHOME")
    where = f"Python {version} at {home}" + (f" (overridden by ANTISLIP_PYTHONHOME={override})" if override else "")
    if not override and not stdlib.is_file():
        return Check(f"{model}: Python runtime", FAILED, f"{where}: standard library missing ({stdlib} not found); "
                                                         f"set ANTISLIP_PYTHONHOME to a Python {version} prefix")
    return Check(f"{model}: Python runtime", OK, where)


def check_libpython(model: str, fmu: Path, workdir: Path) -> Check:
    """Whether the dynamic loader resolves the FMU binary's libpython (``ldd`` from a bare environment)."""
    from .native.compiler import PLATFORM

    record = build_record(fmu) or {}
    soname = record.get("libpython", "libpython")
    member = f"binaries/{PLATFORM}/{model}.so"
    with zipfile.ZipFile(fmu) as archive:
        library = Path(archive.extract(member, workdir / model))
    try:
        done = subprocess.run(["ldd", str(library)], capture_output=True, text=True, env=hosts.BARE_ENV, timeout=60)
    except FileNotFoundError:
        return Check(f"{model}: libpython", FAILED, "ldd not found (install libc-bin)")
    lines = [line.strip() for line in done.stdout.splitlines() if "libpython" in line]
    if done.returncode != 0 or not lines:
        return Check(f"{model}: libpython", FAILED, f"ldd {member}: {(done.stderr or done.stdout).strip()[-300:]}")
    if any("not found" in line for line in lines):
        return Check(f"{model}: libpython", FAILED, f"{'; '.join(lines)} (install Python {record.get('python_version')} "
                                                    f"with a shared libpython, or rebuild the FMUs here)")
    resolved = lines[0].split("=>")[-1].split("(")[0].strip()
    return Check(f"{model}: libpython", OK, f"{soname} => {resolved}")


def _host_check(name: str, run: Callable[[], str]) -> Check:
    try:
        return Check(f"host {name}", OK, run())
    except hosts.HostUnavailable as missing:
        return Check(f"host {name}", NOT_INSTALLED, str(missing))
    except (hosts.HostFailed, OSError, ValueError) as failure:
        return Check(f"host {name}", FAILED, " ".join(str(failure).split())[:400])


def _finite(trajectory: hosts.Trajectory) -> str:
    data = trajectory.data
    if len(data) != CHECK_STEPS + 1 or not all(np.all(np.isfinite(data[n])) for n in hosts.PLANT_OUTPUTS):
        raise hosts.HostFailed(f"{trajectory.host}: {len(data)} rows (expected {CHECK_STEPS + 1}) or non-finite values")
    return (f"{CHECK_STEPS} steps of the closed loop in {trajectory.wall_time:.2f} s, "
            f"plant w(t = {data['time'][-1]:.3g} s) = {data['w'][-1]:.6g} rad/s")


def _c_host(fmus: dict[str, Path], workdir: Path) -> str:
    from fmpy import extract, read_model_description

    from .native.compiler import PLATFORM

    program = hosts.compile_c_host(workdir)
    finals = []
    for model, fmu in fmus.items():
        description = read_model_description(str(fmu))
        folder = Path(extract(str(fmu), unzipdir=str(workdir / f"c_{model}")))
        vr = {v.name: v.valueReference for v in description.modelVariables}
        output = "w" if model == "AntiSlipPlant" else "u"
        command = hosts.c_host_command(program, folder / "binaries" / PLATFORM / f"{model}.so",
                                       (folder / "resources").as_uri(), description.guid, CHECK_STEPS, H, [vr[output]])
        done = subprocess.run(command, capture_output=True, text=True, env=hosts.BARE_ENV, timeout=hosts.TIMEOUT)
        values = hosts.parse_c_host_output(done.stdout)
        if done.returncode != 0 or vr[output] not in values:
            raise hosts.HostFailed(f"c: {model}: exit code {done.returncode}: {done.stderr[-1000:]}")
        finals.append(f"{model}.{output} = {values[vr[output]]:.6g}")
    return f"dlopen, {CHECK_STEPS} steps of each FMU alone from env -i PATH=/usr/bin:/bin: " + ", ".join(finals)


def diagnose(fmu_dir: str | os.PathLike | None = None) -> list[Check]:
    """All checks for the FMUs in ``fmu_dir`` (default as for runs; built there if missing or stale)."""
    from .locations import SCENARIO_DIR
    from .models import DEFAULT_INSTANCES as MODELS
    from .runner import ensure_fmus
    from .ssp import export_ssp

    paths = ensure_fmus(fmu_dir)
    fmus = {MODELS[instance]: Path(path) for instance, path in paths.items()}
    checks: list[Check] = []
    with tempfile.TemporaryDirectory(prefix="antislip_doctor_") as scratch:
        work = Path(scratch)
        for model, fmu in fmus.items():
            checks.append(check_runtime(model, fmu))
            checks.append(check_libpython(model, fmu, work))
        ssp = export_ssp(SCENARIO_DIR / "paper_adaptive.toml", work / "paper_adaptive.ssp", fmu_dir=paths["plant"].parent).path

        def folder(name: str) -> Path:
            path = work / name
            path.mkdir()
            return path

        checks.append(_host_check("fmpy", lambda: _finite(hosts.run_fmpy_loop(
            fmus["AntiSlipPlant"], fmus["AntiSlipController"], CHECK_STEPS, folder("fmpy")))))
        checks.append(_host_check("ecos (in-process)", lambda: _finite(hosts.run_ecos(ssp, CHECK_STEPS, H, folder("ecos")))))
        checks.append(_host_check("ecos (program)", lambda: _finite(hosts.run_ecos_cli(ssp, CHECK_STEPS, H,
                                                                                        folder("ecos-cli")))))
        checks.append(_host_check("libcosim", lambda: _finite(hosts.run_libcosim(ssp, CHECK_STEPS, H, folder("libcosim")))))
        checks.append(_host_check("c (dlopen)", lambda: _c_host(fmus, folder("c"))))
    return checks


def format_table(checks: list[Check]) -> str:
    """The checks as an aligned text table (check | status | detail)."""
    width = max(len(c.subject) for c in checks)
    status_width = max(len(c.status) for c in checks)
    lines = [f"{'check'.ljust(width)}  {'status'.ljust(status_width)}  detail",
             f"{'-' * width}  {'-' * status_width}  {'-' * 6}"]
    lines += [f"{c.subject.ljust(width)}  {c.status.ljust(status_width)}  {c.detail}" for c in checks]
    return "\n".join(lines)


def failed(checks: list[Check]) -> bool:
    """Whether any check failed (``not installed`` is not a failure)."""
    return any(c.status == FAILED for c in checks)
