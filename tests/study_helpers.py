"""Helpers of the study tests: task functions (a module of its own so that worker processes can import
them) and a hostile FMU file."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

from antislip_fmu.studies.task import execute_run


def die_on_run_0002(task, payload):
    """Like a run whose FMU crashes its process: run 0002 ends its worker at once, the others run."""
    if task.run_id == "0002":
        os._exit(3)
    return execute_run(task, payload)


def same_size_impostor(genuine: Path, target: Path) -> Path:
    """Write at ``target`` another plant FMU of exactly the size of ``genuine``: its adapter builds the
    plant with a vehicle mass of 0.5 kg instead of the default (its bytecode left out, so the changed
    source runs), padded to the size with a zip comment -- what someone could plant where a size check
    is all that stands between a file and a run."""
    with zipfile.ZipFile(genuine) as source, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as copy:
        for info in source.infolist():
            if "/__pycache__/AntiSlipPlant." in info.filename:
                continue
            data = source.read(info)
            if info.filename.endswith("/AntiSlipPlant.py"):
                assert b"Plant(PlantParameters())" in data
                data = data.replace(b"Plant(PlantParameters())", b"Plant(PlantParameters(M=0.5))")
            copy.writestr(info, data)
    missing = genuine.stat().st_size - target.stat().st_size
    assert 0 <= missing < 65536, missing
    with zipfile.ZipFile(target, "a") as padded:
        padded.comment = b"x" * missing
    assert target.stat().st_size == genuine.stat().st_size
    return target
