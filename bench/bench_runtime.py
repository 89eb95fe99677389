"""What carrying its Python runtime costs an FMU: archive size and start-up, measured in one run.

For each FMU, built afresh into a temporary folder:

* ``archive``: the ``.fmu`` file's size [MiB] (the limit is 8 MiB), and of that the bundled
  runtime (libpython, the zipped standard library, the extension modules), compressed and unpacked;
* ``first step``: the wall time from ``fmi2Instantiate`` to the return of the first ``fmi2DoStep``
  [s] (the limit is 0.5 s), median of :data:`REPEATS` fresh processes:
  - ``C host, bundled``: the C host (``antislip_fmu/native/fmu_host.c``) from ``env -i``: the FMU
    starts the interpreter it carries, imports its package and steps;
  - ``C host, Python hidden``: the same with every Python installation of the machine hidden (a
    private mount namespace; needs root, else the row says so);
  - ``FMPy, shared`` (the baseline): FMPy in a Python process whose interpreter already runs: the
    FMU shares it, so this is the FMU's own start (package import, model set-up) without the
    interpreter's. The ratio column is against it.

Usage: ``python bench/bench_runtime.py``.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from antislip_fmu import hosts
from antislip_fmu.export.build import build_all
from antislip_fmu.hosts.isolation import NamespaceUnavailable, without_python

REPEATS = 7
#: Python in a fresh process: time from instantiate to the end of the first step with FMPy [s].
FMPY_FIRST_STEP = """
import sys, time
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
description = read_model_description(path)
folder = extract(path)
def load():
    return FMU2Slave(guid=description.guid, unzipDirectory=folder, instanceName="bench",
                     modelIdentifier=description.coSimulation.modelIdentifier)
fmu = load()
fmu.instantiate(); fmu.setupExperiment(startTime=0.0); fmu.enterInitializationMode(); fmu.exitInitializationMode()
fmu.terminate(); fmu.freeInstance()  # FMPy unloads the library here
fmu = load()
start = time.perf_counter()
fmu.instantiate(); fmu.setupExperiment(startTime=0.0); fmu.enterInitializationMode(); fmu.exitInitializationMode()
fmu.doStep(0.0, 1e-3)
print(time.perf_counter() - start)
fmu.terminate(); fmu.freeInstance()
"""


def runtime_sizes(fmu: Path) -> tuple[float, float, float]:
    """(archive, runtime compressed, runtime unpacked) [MiB] of an FMU."""
    with zipfile.ZipFile(fmu) as archive:
        runtime = [i for i in archive.infolist() if "/python3." in i.filename and i.filename.startswith("binaries/")]
        return (fmu.stat().st_size / 2**20, sum(i.compress_size for i in runtime) / 2**20,
                sum(i.file_size for i in runtime) / 2**20)


def c_first_step(program: Path, folder: Path, model: str, guid: str, hide: bool) -> float | None:
    """Median instantiate-to-first-step time of the C host [s]; None when Python cannot be hidden."""
    command = hosts.c_host_command(program, folder / "binaries" / "linux64" / f"{model}.so",
                                   (folder / "resources").as_uri(), guid, 1, 1e-3, [])
    if hide:
        try:
            command = without_python(command)
        except NamespaceUnavailable:
            return None
    times = []
    for _ in range(REPEATS):
        done = subprocess.run(command, capture_output=True, text=True, env=hosts.BARE_ENV, timeout=120, check=True)
        times.append(float(done.stdout.split("first_step_s=")[1].split()[0]))
    return statistics.median(times)


def fmpy_first_step(fmu: Path) -> float:
    """Median time from instantiate to the first step's end in FMPy, interpreter running, FMU's
    package imported afresh (the second instance of the process: the first released it) [s]."""
    runs = [subprocess.run([sys.executable, "-c", FMPY_FIRST_STEP, str(fmu)], capture_output=True, text=True,
                           check=True, timeout=120) for _ in range(REPEATS)]
    return statistics.median(float(r.stdout.split()[-1]) for r in runs)


def main() -> None:
    from fmpy import extract, read_model_description

    with tempfile.TemporaryDirectory(prefix="antislip_bench_runtime_") as scratch:
        work = Path(scratch)
        fmus = build_all(work / "fmus")
        program = hosts.compile_c_host(work)
        print("| FMU | archive [MiB] | runtime compressed / unpacked [MiB] | first step [s]: C host, bundled "
              "| C host, Python hidden | FMPy, shared (baseline) | bundled / shared |")
        print("|---|---|---|---|---|---|---|")
        for fmu in fmus:
            description = read_model_description(str(fmu))
            model = description.coSimulation.modelIdentifier
            folder = Path(extract(str(fmu), unzipdir=str(work / model)))
            archive, compressed, unpacked = runtime_sizes(fmu)
            bundled = c_first_step(program, folder, model, description.guid, hide=False)
            hidden = c_first_step(program, folder, model, description.guid, hide=True)
            shared = fmpy_first_step(fmu)
            hidden_text = f"{hidden:.3f}" if hidden is not None else "(not root: cannot hide Python)"
            print(f"| {model} | {archive:.2f} | {compressed:.2f} / {unpacked:.2f} | {bundled:.3f} | {hidden_text} | "
                  f"{shared:.3f} | {bundled / shared:.1f} |")


if __name__ == "__main__":
    main()
