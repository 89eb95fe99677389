"""``antislip doctor``: the real command on freshly built FMUs, and on an FMU whose binary is broken."""

from __future__ import annotations

import importlib.util
import os
import platform
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from antislip_fmu import hosts
from antislip_fmu.hosts import doctor
from native_hosts import require
from processes import ANTISLIP

HOST_ROWS = {"host fmpy": "fmpy", "host ecos (in-process)": "ecospy", "host ecos (program)": "ecospy",
             "host libcosim": "libcosimpy", "host c (dlopen)": None}


def _rows(stdout: str) -> dict[str, tuple[str, str]]:
    """check -> (status, detail) from the printed table (columns separated by two spaces)."""
    rows = {}
    for line in stdout.splitlines()[2:]:
        subject, status, detail = [part.strip() for part in line.split("  ") if part.strip()][:3]
        rows[subject] = (status, detail)
    return rows


def _doctor(fmu_dir: Path, cwd: Path):
    return subprocess.run([*ANTISLIP, "doctor", "--fmu-dir", str(fmu_dir)], capture_output=True, text=True,
                          cwd=cwd, timeout=900)


@pytest.mark.slow
def test_doctor_reports_the_runtime_a_start_without_python_and_every_host_as_working(built_fmus, tmp_path):
    done = _doctor(built_fmus["AntiSlipPlant"].parent, tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = _rows(done.stdout)
    for model in ("AntiSlipPlant", "AntiSlipController"):
        status, detail = rows[f"{model}: Python runtime"]
        assert status == "ok" and f"the bundled Python {platform.python_version()} (" in detail, detail
        assert "Python host: the host's own interpreter" in detail and "archive " in detail
        status, detail = rows[f"{model}: no Python visible"]
        require(os.geteuid() == 0, "hiding Python needs root (unshare -m)")
        assert status == "ok" and "with every Python installation of this machine hidden" in detail, detail
    for subject, module in HOST_ROWS.items():
        status, detail = rows[subject]
        if module is not None and importlib.util.find_spec(module) is None:
            assert status == "not installed"
            require(False, f"{module} is not installed: {detail}")
        assert status == "ok", (subject, detail)
    require(shutil.which("cc") or shutil.which("gcc"), "no C compiler for the dlopen host")
    assert "AntiSlipPlant.w = " in rows["host c (dlopen)"][1]


@pytest.mark.slow
def test_doctor_exits_1_and_names_the_failure_when_an_fmu_binary_is_broken(built_fmus, tmp_path):
    """The plant's binary replaced by a truncated copy: its start without Python and every host fail,
    exit code 1."""
    broken = tmp_path / "fmus"
    broken.mkdir()
    shutil.copy(built_fmus["AntiSlipController"], broken)
    member = "binaries/linux64/AntiSlipPlant.so"
    with zipfile.ZipFile(built_fmus["AntiSlipPlant"]) as source, \
            zipfile.ZipFile(broken / "AntiSlipPlant.fmu", "w") as target:
        for item in source.infolist():
            data = source.read(item)
            target.writestr(item, data[:4096] if item.filename == member else data)
    done = _doctor(broken, tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    rows = _rows(done.stdout)
    assert rows["AntiSlipPlant: no Python visible"][0] == "FAILED"
    assert rows["AntiSlipController: no Python visible"][0] == "ok"
    assert rows["host fmpy"][0] == "FAILED"


def test_a_host_that_is_not_installed_is_reported_but_is_not_a_failure():
    def missing():
        raise hosts.HostUnavailable("ecos: the Python module ecospy is not installed (pip install ecospy)")

    checks = [doctor.Check("AntiSlipPlant: Python runtime", doctor.OK, "bundled"), doctor._host_check("ecos", missing)]
    assert checks[1] == doctor.Check("host ecos", doctor.NOT_INSTALLED, "ecos: the Python module ecospy is not "
                                                                         "installed (pip install ecospy)")
    assert not doctor.failed(checks)
    assert doctor.failed(checks + [doctor.Check("host c", doctor.FAILED, "dlopen failed")])
    assert "not installed" in doctor.format_table(checks).splitlines()[3]
