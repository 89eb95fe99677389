"""Accuracy of the plant's internal integration against a scipy reference, by tolerance and step.

Prints, for the paper's open-loop run (0.3 V, snow, 2 s), the error max|plant - reference| /
max|reference| of w, v and slip for communication steps 0.1, 1 and 10 ms and rtol 1e-6 .. 1e-9, and
the internal steps taken; then the same errors (and of i) in the adaptive closed loop, against the
reference driven by the commands the loop produced. The reference is ``tests/reference.py`` (the SPEC equations written
independently, ``solve_ivp(DOP853, rtol=1e-11)``). These are the numbers in docs/plant.md.

Usage: ``python bench/plant_accuracy.py``
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reference import driven_reference, open_loop_reference  # noqa: E402

from antislip_fmu.control.parameters import ControllerParameters  # noqa: E402
from antislip_fmu.running.inprocess import run_closed_loop  # noqa: E402
from antislip_fmu.physics.plant import Plant, PlantParameters  # noqa: E402


def errors(rtol: float, step: float) -> tuple[dict[str, float], int]:
    """Normalised max errors of w, v, slip and the number of internal steps."""
    plant = Plant(PlantParameters(noise_enabled=False, rtol=rtol))
    n = int(round(2.0 / step))
    series = {k: [getattr(plant, k)] for k in ("w", "v", "slip")}
    for k in range(n):
        plant.step(0.3, step, k * step)
        for name in series:
            series[name].append(getattr(plant, name))
    reference = open_loop_reference(0.3, 2.0, np.arange(n + 1) * step)
    return ({name: float(np.max(np.abs(np.array(v) - reference[name])) / np.max(np.abs(reference[name])))
             for name, v in series.items()}, plant._integrator.steps)


def closed_loop_errors(rtol: float) -> dict[str, float]:
    """Normalised max errors of w, v, slip, i in the adaptive closed loop (2 s at 1 ms), against the
    reference driven by the same commands u_k (the command changes every step)."""
    result = run_closed_loop(PlantParameters(rtol=rtol), ControllerParameters(mode="adaptive"), 0.3, 2.0)
    reference = driven_reference(result["controller.u"][:-1], 1e-3)
    return {name: float(np.max(np.abs(result[f"plant.{name}"] - reference[name])) / np.max(np.abs(reference[name])))
            for name in ("w", "v", "slip", "i")}


def main() -> int:
    print(f"{'step':>8} {'rtol':>6} {'w':>9} {'v':>9} {'slip':>9} {'internal steps':>15}")
    for step in (1e-4, 1e-3, 1e-2):
        for rtol in (1e-6, 1e-7, 1e-8, 1e-9):
            err, steps = errors(rtol, step)
            print(f"{step * 1e3:>6g}ms {rtol:>6.0e} {err['w']:>9.1e} {err['v']:>9.1e} {err['slip']:>9.1e} {steps:>15}")
    print("\nadaptive closed loop, 1 ms (reference driven by the loop's commands)")
    print(f"{'rtol':>6} {'w':>9} {'v':>9} {'slip':>9} {'i':>9}")
    for rtol in (1e-6, 1e-7, 1e-8):
        err = closed_loop_errors(rtol)
        print(f"{rtol:>6.0e} {err['w']:>9.1e} {err['v']:>9.1e} {err['slip']:>9.1e} {err['i']:>9.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
