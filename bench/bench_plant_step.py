"""Cost of one 1 ms plant step: in-process vs. inside AntiSlipPlant.fmu through FMPy.

Runs the paper's open-loop case (0.3 V, snow, 2 s = 2000 steps of 1 ms) several times and prints the
best time per step (microseconds) of:

* ``in-process``  -- ``Plant.step`` called directly (the baseline, measured in the same run);
* ``fmu doStep``  -- ``fmi2DoStep`` through FMPy's ctypes binding, input set once;
* ``fmu exchange``-- ``fmi2SetReal(u)`` + ``fmi2DoStep`` + ``fmi2GetReal`` of all outputs per step,
  with preallocated ctypes arrays (what a co-simulation master does every step).

Target: the FMU step at most 50 us on the 2-core development machine.

Usage: ``python bench/bench_plant_step.py [--fmu fmus/AntiSlipPlant.fmu] [--repeat 5]``
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import sys
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from antislip_fmu.physics.plant import Plant, PlantParameters

STEP = 1e-3
STEPS = 2000
TARGET_US = 50.0


def in_process() -> float:
    """Seconds for one open-loop run of the in-process plant."""
    plant = Plant(PlantParameters())
    start = time.perf_counter()
    for k in range(STEPS):
        plant.step(0.3, STEP, k * STEP)
    return time.perf_counter() - start


def fmu_run(fmu: FMU2Slave, vr: dict, outputs: list[str], exchange: bool) -> float:
    """Seconds for one open-loop run of an instantiated FMU (reset and initialised here)."""
    fmu.reset()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    component = fmu.component
    do_step, set_real, get_real = fmu.fmi2DoStep, fmu.fmi2SetReal, fmu.fmi2GetReal
    u_vr = (ctypes.c_uint * 1)(vr["u"])
    u_value = (ctypes.c_double * 1)(0.3)
    n_out = len(outputs)
    out_vr = (ctypes.c_uint * n_out)(*(vr[n] for n in outputs))
    out_values = (ctypes.c_double * n_out)()
    set_real(component, u_vr, 1, u_value)
    start = time.perf_counter()
    if exchange:
        for k in range(STEPS):
            set_real(component, u_vr, 1, u_value)
            do_step(component, k * STEP, STEP, 1)
            get_real(component, out_vr, n_out, out_values)
    else:
        for k in range(STEPS):
            do_step(component, k * STEP, STEP, 1)
    return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", type=Path, default=None, help="AntiSlipPlant.fmu (default: build one now)")
    parser.add_argument("--repeat", type=int, default=5, help="runs per case; the best is reported")
    args = parser.parse_args(argv)

    workdir = Path(tempfile.mkdtemp(prefix="bench_plant_"))
    try:
        path = args.fmu
        if path is None:
            from antislip_fmu.export.build import FMU_SOURCE_DIR, build_fmu
            path = build_fmu(FMU_SOURCE_DIR / "AntiSlipPlant.py", workdir)
        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(workdir / "unzip")),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
        fmu.instantiate()
        try:
            results = {
                "in-process": min(in_process() for _ in range(args.repeat)),
                "fmu doStep": min(fmu_run(fmu, vr, outputs, False) for _ in range(args.repeat)),
                "fmu exchange": min(fmu_run(fmu, vr, outputs, True) for _ in range(args.repeat)),
            }
        finally:
            fmu.terminate()
            fmu.freeInstance()
    finally:
        shutil.rmtree(workdir, ignore_errors=True)

    baseline = results["in-process"] / STEPS * 1e6
    print(f"plant step, {STEPS} steps of {STEP * 1e3:g} ms (open loop, snow), best of {args.repeat}; "
          f"exchange reads {len(outputs)} outputs")
    print(f"{'case':<14} {'us/step':>9} {'vs in-process':>14}")
    for name, seconds in results.items():
        per_step = seconds / STEPS * 1e6
        print(f"{name:<14} {per_step:>9.1f} {per_step / baseline:>13.2f}x")
    worst = results["fmu doStep"] / STEPS * 1e6
    verdict = "meets" if worst <= TARGET_US else "MISSES"
    print(f"fmu doStep {worst:.1f} us {verdict} the {TARGET_US:g} us target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
