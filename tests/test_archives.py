"""Broken and hostile FMU archives: refused with one line and exit code 2, nothing written, nothing left.

Each case is a real archive made from the built plant FMU with one thing changed, run with
``antislip run`` through a scenario that names it in ``[fmus]``.
"""

from __future__ import annotations

import os
import stat
import subprocess
import zipfile
from pathlib import Path

import pytest

from antislip_fmu.cosim import archives
from antislip_fmu.errors import ConfigurationError
from processes import ANTISLIP

SCENARIO = """[scenario]
stop_time = 0.01
step_size = 0.001
[fmus]
plant = "{plant}"
controller = "{controller}"
"""
BINARY = "binaries/linux64/AntiSlipPlant.so"


def _rewritten(source: Path, target: Path, change) -> Path:
    """``source`` copied member by member to ``target``; ``change(info, data)`` returns the
    (info, data) pairs to write in place of each member."""
    with zipfile.ZipFile(source) as original, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as copy:
        for info in original.infolist():
            for new_info, data in change(info, original.read(info)):
                copy.writestr(new_info, data)
    return target


def _link(name: str, to: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


def _added(name: str):
    return lambda info, data: [(info, data)] + ([(name, b"x")] if info.filename == "modelDescription.xml" else [])


def _corrupt(source: Path, target: Path) -> Path:
    """``source`` with 64 bytes zeroed inside the compressed data of the layer library."""
    data = bytearray(source.read_bytes())
    with zipfile.ZipFile(source) as archive:
        info = archive.getinfo("binaries/linux64/AntiSlipPlant/layer.so")
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + 200
    data[start:start + 64] = bytes(64)
    target.write_bytes(bytes(data))
    return target


CASES = {
    "absolute member": (lambda s, t: _rewritten(s, t, _added("/tmp/antislip-evil.txt")),
                        "archive member '/tmp/antislip-evil.txt' is an absolute path: refused"),
    "drive letter": (lambda s, t: _rewritten(s, t, _added("C:/evil.txt")),
                     "archive member 'C:/evil.txt' is an absolute path: refused"),
    "backslash member": (lambda s, t: _rewritten(s, t, _added("..\\..\\evil.txt")),
                         "has a backslash (FMI requires forward slashes): refused"),
    "member leading out": (lambda s, t: _rewritten(s, t, _added("resources/../../evil.txt")),
                           "archive member 'resources/../../evil.txt' leads out of the archive ('..'): refused"),
    "symbolic link": (lambda s, t: _rewritten(s, t, lambda i, d: [(_link(i.filename, "/etc/passwd"), b"/etc/passwd")
                                                               if i.filename == BINARY else (i, d)]),
                      f"archive member '{BINARY}' is a symbolic link: refused"),
    "garbage binary": (lambda s, t: _rewritten(s, t, lambda i, d: [(i, b"garbage" * 100 if i.filename == BINARY else d)]),
                       "FMU instance 'plant': its binary cannot be loaded: Failed to load shared library"),
    "corrupt member": (_corrupt, "archive member 'binaries/linux64/AntiSlipPlant/layer.so' is corrupt"),
    "not a zip": (lambda s, t: (t.write_bytes(b"PK\x03\x04 but nothing else"), t)[1], "not a readable FMU archive"),
    "no model description": (lambda s, t: _rewritten(s, t, lambda i, d: [] if i.filename == "modelDescription.xml"
                                                     else [(i, d)]), "no modelDescription.xml in the archive"),
}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.slow
def test_a_broken_archive_gets_one_line_exit_2_and_leaves_nothing(built_fmus, tmp_path, case):
    make, message = CASES[case]
    plant = make(built_fmus["AntiSlipPlant"], tmp_path / "broken.fmu")
    scenario = tmp_path / "broken.toml"
    scenario.write_text(SCENARIO.format(plant=plant, controller=built_fmus["AntiSlipController"]))
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    done = subprocess.run([*ANTISLIP, "run", str(scenario), "-o", str(tmp_path / "out")], capture_output=True,
                          text=True, cwd=tmp_path, env={**os.environ, "TMPDIR": str(scratch)}, timeout=300)
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], done.stderr
    assert not (tmp_path / "out").exists()
    left = [path.relative_to(scratch) for path in scratch.rglob("*")]
    assert left in ([], [Path(f"antislip-{os.geteuid()}")]), left  # at most the empty private folder of runs
    assert not Path("/tmp/antislip-evil.txt").exists()


@pytest.mark.slow
def test_an_archive_that_unpacks_to_more_than_the_limit_is_refused_before_anything_is_written(built_fmus, tmp_path):
    """A zip bomb: 600 MiB of zeros (0.6 MiB compressed) added to the plant."""
    bomb = tmp_path / "bomb.fmu"
    _rewritten(built_fmus["AntiSlipPlant"], bomb, lambda i, d: [(i, d)])
    with zipfile.ZipFile(bomb, "a", zipfile.ZIP_DEFLATED, compresslevel=1) as archive, \
            archive.open("resources/zeros.bin", "w", force_zip64=True) as member:
        chunk = bytes(2**20)
        for _ in range(600):
            member.write(chunk)
    assert bomb.stat().st_size < 8 * 2**20
    with pytest.raises(ConfigurationError, match=r"unpacks to 6[0-9][0-9] MiB; at most 512 MiB are allowed"):
        archives.extract(bomb, tmp_path / "unpacked")
    assert not (tmp_path / "unpacked").exists()
