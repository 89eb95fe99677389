"""Cost of one 1 ms closed-loop step: the FMU co-simulation vs. the same loop in-process.

Runs the paper's adaptive scenario (2 s = 2000 steps) and prints microseconds per communication step:

* ``in-process``       -- :func:`antislip_fmu.running.inprocess.run_closed_loop` (plant and controller objects,
  no FMI: the baseline, measured in the same run);
* ``co-sim (GS)``      -- the project's master on the two FMUs, Gauss-Seidel, every output recorded
  (``Master.run`` as a whole: loading and freeing included);
* ``co-sim (Jacobi)``  -- the same with Jacobi.

Times are CPU time of this process (``time.process_time``; the FMUs run in it), so other processes on
a shared machine disturb them far less than wall time.

Usage: ``python bench/bench_closed_loop.py [--repeat 3]``
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time

from antislip_fmu.export.build import build_all
from antislip_fmu.control.parameters import ControllerParameters
from antislip_fmu.running.inprocess import run_closed_loop
from antislip_fmu.physics.plant import PlantParameters
from antislip_fmu.running.runner import make_master
from antislip_fmu.scenario import load_scenario
from antislip_fmu.running.demo import SCENARIO_DIR


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per case; the best is reported")
    args = parser.parse_args(argv)
    scenario = load_scenario(SCENARIO_DIR / "paper_adaptive.toml")
    n = scenario.n_steps
    with tempfile.TemporaryDirectory(prefix="bench_loop_") as folder:
        paths = {p.stem: p for p in build_all(dest_dir=folder)}
        fmu_paths = {"plant": paths["AntiSlipPlant"], "controller": paths["AntiSlipController"]}

        def in_process() -> float:
            start = time.process_time()
            run_closed_loop(PlantParameters(), ControllerParameters(mode="adaptive"), 0.3, scenario.stop_time)
            return time.process_time() - start

        def cosim(algorithm: str) -> float:
            master = make_master(dataclasses.replace(scenario, algorithm=algorithm), fmu_paths)
            start = time.process_time()
            master.run()
            return time.process_time() - start

        results = {"in-process": min(in_process() for _ in range(args.repeat)),
                   "co-sim (GS)": min(cosim("gauss-seidel") for _ in range(args.repeat)),
                   "co-sim (Jacobi)": min(cosim("jacobi") for _ in range(args.repeat))}
    baseline = results["in-process"] / n * 1e6
    print(f"closed loop, paper_adaptive, {n} steps of {scenario.step_size * 1e3:g} ms, best of {args.repeat}")
    print(f"{'case':<16} {'us/step':>9} {'vs in-process':>14}")
    for name, seconds in results.items():
        per_step = seconds / n * 1e6
        print(f"{name:<16} {per_step:>9.1f} {per_step / baseline:>13.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
