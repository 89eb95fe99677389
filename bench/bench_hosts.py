"""The paper's adaptive scenario (2 s at 1 ms) in every host, measured in one run.

One table: host | loads | closed loop | max difference vs the project's run | wall time, for

* ``project GS`` and ``project Jacobi``: this project's master (``run_scenario``), the baseline;
* ``FMPy loop``: FMPy alone couples the FMUs (Gauss-Seidel, plant first), compared with project GS;
* ``Ecos in-process``, ``libcosim``, ``ecos program``: the exported SSP, compared with project Jacobi
  (SSP hosts step every FMU on the previous outputs).

Every case runs in a fresh process of its own; the wall time is that process's, from start to exit
(interpreter start-up, imports, loading the FMUs, the run and teardown), so the cases compare
like for like; the ratio is against project GS measured in the same run. The difference is
max over w, v, slip and i of max_k |host - project| / max_k |project| (the ecos program prints 6
decimals). Usage: ``python bench/bench_hosts.py [--fmpy-python PYTHON]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from antislip_fmu import hosts
from antislip_fmu.export.build import build_all
from antislip_fmu.files.locations import SCENARIO_DIR
from antislip_fmu.running.ssp import export_ssp

SCENARIO = SCENARIO_DIR / "paper_adaptive.toml"
STEPS, H = 2000, 1e-3
#: The project's master in a process of its own: scenario with the algorithm replaced, trajectory saved.
PROJECT_RUN = """
import sys, tomllib, numpy as np
from antislip_fmu.hosts import project_trajectory
from antislip_fmu.running.runner import run_scenario
with open(sys.argv[1], "rb") as handle:
    scenario = tomllib.load(handle)
scenario["scenario"]["algorithm"] = sys.argv[2]
np.save(sys.argv[4], project_trajectory(run_scenario(scenario, fmu_dir=sys.argv[3])))
"""


def project_run(algorithm: str, fmu_dir: Path, work: Path) -> hosts.Trajectory:
    """This project's master on the scenario with ``algorithm``, in a fresh process."""
    out = work / f"project-{algorithm}.npy"
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", PROJECT_RUN, str(SCENARIO), algorithm, str(fmu_dir), str(out)], check=True,
                   capture_output=True, text=True)
    return hosts.Trajectory(f"project {algorithm}", np.load(out), time.perf_counter() - start)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmpy-python", default=sys.executable,
                        help="the Python of the FMPy loop (e.g. a venv with FMPy only); default: this one")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_hosts_") as folder:
        work = Path(folder)
        paths = {p.stem: p for p in build_all(dest_dir=work / "fmus")}
        ssp = export_ssp(SCENARIO, work / "paper_adaptive.ssp", fmu_dir=work / "fmus").path

        def scratch(name: str) -> Path:
            path = work / name
            path.mkdir()
            return path

        cases = [
            ("project GS", "project GS", lambda: project_run("gauss-seidel", work / "fmus", work)),
            ("project Jacobi", "project GS", lambda: project_run("jacobi", work / "fmus", work)),
            ("FMPy loop", "project GS", lambda: hosts.run_fmpy_loop(paths["AntiSlipPlant"], paths["AntiSlipController"],
                                                                    STEPS, scratch("fmpy"), python=args.fmpy_python)),
            ("Ecos in-process", "project Jacobi", lambda: hosts.run_ecos(ssp, STEPS, H, scratch("ecos"))),
            ("libcosim", "project Jacobi", lambda: hosts.run_libcosim(ssp, STEPS, H, scratch("libcosim"))),
            ("ecos program", "project Jacobi", lambda: hosts.run_ecos_cli(ssp, STEPS, H, scratch("ecos-cli"))),
        ]
        runs: dict[str, hosts.Trajectory] = {}
        rows = []
        for name, reference, run in cases:
            try:
                runs[name] = run()
            except hosts.HostUnavailable as missing:
                rows.append((name, "not installed", "-", "-", "-", "-", str(missing)))
                continue
            except hosts.HostFailed as failure:
                rows.append((name, "no", "FAILED", "-", "-", "-", " ".join(str(failure).split())[:120]))
                continue
            data = runs[name].data
            complete = len(data) == STEPS + 1
            difference = hosts.max_relative_difference(data, runs[reference].data) if complete else float("nan")
            wall = runs[name].wall_time
            ratio = wall / runs["project GS"].wall_time
            rows.append((name, "yes", f"yes, {len(data) - 1} steps" if complete else f"{len(data) - 1} steps",
                         reference, f"{difference:.1e}", f"{wall:.2f}", f"{ratio:.2f}x"))
    header = ("host", "loads", "closed loop", "compared with", "max rel. difference", "wall time [s]", "vs project GS")
    print(f"paper_adaptive, {STEPS} steps of {H * 1e3:g} ms; wall time of a fresh process per host")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row[:len(header)]) + " |" + (f" {row[len(header)]}" if len(row) > len(header) else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
