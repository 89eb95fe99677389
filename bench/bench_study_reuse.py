"""Study throughput with and without reuse: the FMUs loaded once per worker and the traction limit
shared, against every run loading its FMUs and computing its limit afresh (``--no-reuse``).

    python bench/bench_study_reuse.py [--workers 1 2] [--repeat 2]

Runs ``scenarios/studies/traction_evaluation.toml`` (30 runs of 2 s: three controller modes on five
surfaces at two commands) on a local pool of each ``--workers`` count, with reuse and without, all
in this one process, and prints for each the wall time [s] of the whole study, the runs per second,
the mean time of one run in its worker [s] and the ratio of reuse to no reuse. Each time includes
starting the pool's worker processes, sending the FMUs and writing the tables and figures, as
``antislip sweep`` does; a two-run study first (not timed) starts the process the local workers are
forked from, which happens once per driver. Each measurement is repeated ``--repeat`` times,
interleaved, and the best kept (other work on the shared cores only ever makes a time longer). The
rows of every study are checked equal, apart from the wall time. The machine's load average is
printed before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from antislip_fmu.running.runner import ensure_fmus
from antislip_fmu.studies import run_study
from antislip_fmu.studies.table import read_table

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "scenarios" / "studies" / "traction_evaluation.toml"

WARM_UP = """
[study]
name = "warm_up"
base = "{base}"

[[vary]]
field = "controller.mode"
values = ["open_loop", "traction"]
"""


def timed_study(out: Path, fmu_dir: Path, workers: int, reuse: bool) -> tuple[float, list[dict]]:
    """Wall time [s] of the study on ``workers`` local workers, and its rows."""
    start = time.perf_counter()
    report = run_study(STUDY, out, workers=workers, fmu_dir=fmu_dir, reuse=reuse)
    elapsed = time.perf_counter() - start
    assert report.ran == report.total and not report.failed, report
    return elapsed, read_table(out / "results.parquet")


def without_wall_time(rows: list[dict]) -> str:
    """The rows as text, apart from the wall time (NaN equal to NaN)."""
    return json.dumps([{k: v for k, v in row.items() if k != "wall_time"} for row in rows])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeat", type=int, default=2, help="repetitions of each measurement (best is kept)")
    args = parser.parse_args()
    fmu_dir = Path(ensure_fmus()["plant"]).parent
    configurations = [(workers, reuse) for workers in args.workers for reuse in (False, True)]
    best: dict[tuple[int, bool], tuple[float, float]] = {}
    reference: str | None = None
    print(f"load average before: {os.getloadavg()[0]:.2f}", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench_study_reuse_") as folder:
        folder = Path(folder)
        warm_up = folder / "warm_up.toml"
        warm_up.write_text(WARM_UP.format(base=(ROOT / "scenarios" / "traction_snow.toml").as_posix()))
        run_study(warm_up, folder / "warm_up", workers=1, fmu_dir=fmu_dir)
        for repeat in range(args.repeat):
            for workers, reuse in configurations:
                out = folder / f"w{workers}_{'reuse' if reuse else 'fresh'}_{repeat}"
                elapsed, rows = timed_study(out, fmu_dir, workers, reuse)
                text = without_wall_time(rows)
                if reference is None:
                    reference = text
                if text != reference:
                    print(f"rows differ: {workers} workers, reuse={reuse}", file=sys.stderr)
                    return 1
                per_run = sum(row["wall_time"] for row in rows) / len(rows)
                if (workers, reuse) not in best or elapsed < best[(workers, reuse)][0]:
                    best[(workers, reuse)] = (elapsed, per_run)
                print(f"  {workers} worker(s), {'reuse   ' if reuse else 'no reuse'}: {elapsed:6.2f} s, "
                      f"one run in its worker {per_run:.3f} s", flush=True)
    runs = len(rows)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print(f"\n{runs} runs of {STUDY.name}, best of {args.repeat}; the rows of every study are equal")
    print("| workers | reuse | wall time [s] | runs per second | one run in its worker [s] | vs no reuse |")
    print("|---|---|---|---|---|---|")
    for workers, reuse in configurations:
        elapsed, per_run = best[(workers, reuse)]
        ratio = best[(workers, False)][0] / elapsed
        print(f"| {workers} | {'yes' if reuse else 'no'} | {elapsed:.2f} | {runs / elapsed:.2f} | {per_run:.3f} | "
              f"{ratio:.2f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
