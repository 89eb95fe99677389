"""``antislip doctor``: can the built FMUs run here, and in which hosts?

For the FMUs at hand it reports

* per FMU, which Python runtime a host uses: in a host without Python the interpreter the FMU
  carries (its version and size, as the build recorded them in ``resources/antislip_build.json``),
  in a Python host that host's own; and the archive's size;
* per FMU, whether it starts with no Python visible: a C program steps it alone from a bare
  environment, with every Python installation of this machine hidden in a private mount namespace
  (:mod:`antislip_fmu.hosts.isolation`; where that cannot be made, not root, it runs from
  ``env -i`` with Python still on disk, and says so);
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
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .. import hosts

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
    from ..export.build import BUILD_RECORD

    with zipfile.ZipFile(fmu) as archive:
        if BUILD_RECORD not in archive.namelist():
            return None
        return json.loads(archive.read(BUILD_RECORD))


def _mib(size: int) -> str:
    return f"{size / 2**20:.1f} MiB"


def check_runtime(model: str, fmu: Path) -> Check:
    """Which Python runtime a host uses for an FMU, its version and size, and the archive's size."""
    record = build_record(fmu)
    if record is None or "runtime" not in record:
        return Check(f"{model}: Python runtime", FAILED, "the FMU carries no Python runtime (built by an older "
                                                         "antislip-fmu): rebuild it (antislip build)")
    with zipfile.ZipFile(fmu) as archive:
        carried = sum(info.file_size for info in archive.infolist() if info.filename.startswith(record["runtime"] + "/"))
    if not carried:
        return Check(f"{model}: Python runtime", FAILED, f"{record['runtime']}/ is missing from the archive")
    glibc = f", glibc >= {record['glibc']}" if record.get("glibc") else ""
    return Check(f"{model}: Python runtime", OK,
                 f"host without Python: the bundled Python {record['python']} ({_mib(carried)} unpacked{glibc}); "
                 f"Python host: the host's own interpreter (3.10 or newer); archive {_mib(fmu.stat().st_size)}")


def _step_alone(program: Path, model: str, fmu: Path, folder: Path, hide_python: bool = False) -> tuple[str, float]:
    """The C host steps one FMU alone (:data:`CHECK_STEPS` steps) from a bare environment, and with
    ``hide_python`` with every Python installation hidden; returns its first output's name and final value.

    Raises:
        HostUnavailable: ``hide_python`` where Python cannot be hidden.
        HostFailed: the C host failed (its output in the message).
    """
    from fmpy import extract, read_model_description

    from ..native.compiler import PLATFORM

    description = read_model_description(str(fmu))
    unpacked = Path(extract(str(fmu), unzipdir=str(folder)))
    vr = {v.name: v.valueReference for v in description.modelVariables}
    output = "w" if model == "AntiSlipPlant" else "u"
    command = hosts.c_host_command(program, unpacked / "binaries" / PLATFORM / f"{model}.so",
                                   (unpacked / "resources").as_uri(), description.guid, CHECK_STEPS, H, [vr[output]])
    if hide_python:
        command = hosts.bare_command("c", command, folder, hide_python=True)
    done = subprocess.run(command, capture_output=True, text=True, env=hosts.BARE_ENV, timeout=hosts.TIMEOUT)
    values = hosts.parse_c_host_output(done.stdout)
    if done.returncode != 0 or vr[output] not in values:
        raise hosts.HostFailed(f"c: {model}: exit code {done.returncode}: " + " ".join(done.stderr.split())[-1000:])
    return output, values[vr[output]]


def check_without_python(model: str, fmu: Path, program: Path, workdir: Path) -> Check:
    """Whether the FMU starts and steps in a C host with no Python visible (see the module docstring)."""
    subject, folder = f"{model}: no Python visible", workdir / f"bare_{model}"
    where = "with every Python installation of this machine hidden"
    start = time.perf_counter()
    try:
        try:
            output, value = _step_alone(program, model, fmu, folder, hide_python=True)
        except hosts.HostUnavailable as why:
            where = f"from env -i, Python not hidden ({why})"
            output, value = _step_alone(program, model, fmu, folder)
    except hosts.HostFailed as failure:
        return Check(subject, FAILED, f"the C host failed {where}: {str(failure)[-400:]}")
    return Check(subject, OK, f"{CHECK_STEPS} steps in {time.perf_counter() - start:.2f} s {where}: "
                              f"{output} = {value:.6g}")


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
    program = hosts.compile_c_host(workdir)
    finals = [f"{model}.%s = %.6g" % _step_alone(program, model, fmu, workdir / f"c_{model}")
              for model, fmu in fmus.items()]
    return f"dlopen, {CHECK_STEPS} steps of each FMU alone from env -i PATH=/usr/bin:/bin: " + ", ".join(finals)


def diagnose(fmu_dir: str | os.PathLike | None = None) -> list[Check]:
    """All checks for the FMUs in ``fmu_dir`` (default as for runs; built there if missing or stale)."""
    from ..files.locations import SCENARIO_DIR
    from ..pair import DEFAULT_INSTANCES as MODELS
    from ..running.runner import ensure_fmus
    from ..running.ssp import export_ssp

    paths = ensure_fmus(fmu_dir)
    fmus = {MODELS[instance]: Path(path) for instance, path in paths.items()}
    checks: list[Check] = []
    with tempfile.TemporaryDirectory(prefix="antislip_doctor_") as scratch:
        work = Path(scratch)
        try:
            program = hosts.compile_c_host(work)
        except (hosts.HostUnavailable, hosts.HostFailed) as missing:
            program, why = None, str(missing)
        for model, fmu in fmus.items():
            checks.append(check_runtime(model, fmu))
            checks.append(check_without_python(model, fmu, program, work) if program else
                          Check(f"{model}: no Python visible", NOT_INSTALLED, f"needs a C host: {why}"))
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
