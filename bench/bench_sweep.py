"""Study throughput: local parallel speed-up, and the per-run overhead of Dask against the local pool.

    python bench/bench_sweep.py [--runs 20] [--stop-time 10] [--workers 2] [--repeat 2]

Runs the same study (``--runs`` runs of the adaptive closed loop on the paper's snow, ``--stop-time``
seconds each, one noise seed per run) on a local pool of 1 worker, then of ``--workers`` workers,
then on a Dask ``LocalCluster`` of ``--workers`` single-threaded worker processes, all in this one
process, and prints the wall times with ratios against the 1-worker pool. Each time includes
starting the pool's worker processes (the cluster is started before, and its start time printed on
its own), sending the FMUs and writing the table, as ``antislip sweep`` does; a two-run study first
(not timed) starts the process the local workers are forked from, which happens once per driver. The Dask overhead per run
is measured twice: on the same runs, and on runs of 10 ms, where nearly all time is overhead.
Each measurement is repeated ``--repeat`` times, interleaved, and the best time is kept (other
work on the shared cores only ever makes a time longer). The load average of the machine is
printed before and after: other work on the cores lowers the speed-up.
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

STUDY = """
[study]
name = "bench"
base = "{base}"

[[vary]]
field = "scenario.stop_time"
values = [{stop_time!r}]

[[vary]]
field = "plant.noise_seed"
grid = {{ start = 1, stop = {runs}, num = {runs} }}
"""


def write_study(folder: Path, runs: int, stop_time: float) -> Path:
    """A study file of ``runs`` runs of the paper's adaptive scenario, ``stop_time`` s each."""
    path = folder / f"bench_{runs}x{stop_time}.toml"
    base = (ROOT / "scenarios" / "paper_adaptive.toml").as_posix()
    path.write_text(STUDY.format(base=base, stop_time=float(stop_time), runs=runs))
    return path


def timed_study(study: Path, out: Path, fmu_dir: Path, **where) -> tuple[float, list[dict]]:
    """Wall time [s] of one study call and its rows."""
    start = time.perf_counter()
    report = run_study(study, out, fmu_dir=fmu_dir, **where)
    elapsed = time.perf_counter() - start
    assert report.ran == report.total and not report.failed, report
    return elapsed, read_table(out / "results.parquet")


def same_rows(a: list[dict], b: list[dict]) -> bool:
    """Equal rows apart from the wall time (NaN equal to NaN)."""
    def text(rows):
        return json.dumps([{k: v for k, v in row.items() if k != "wall_time"} for row in rows])
    return text(a) == text(b)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--stop-time", type=float, default=10.0, help="simulated time per run [s]")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=2, help="repetitions of each measurement (best is kept)")
    args = parser.parse_args()
    from distributed import LocalCluster

    print(f"cores: {os.cpu_count()}, load average before: {os.getloadavg()[0]:.2f} (1 min)")
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        fmu_dir = ensure_fmus(folder / "fmus")["plant"].parent
        long_study = write_study(folder, args.runs, args.stop_time)
        short_study = write_study(folder, args.runs, 0.01)
        # not timed: starts the process that forks the local workers (once per driver) and fills
        # the workers' FMU cache, so that neither is charged to the first measurement only
        timed_study(write_study(folder, 2, 0.01), folder / "warm_up", fmu_dir, workers=1)
        best: dict[str, tuple[float, list[dict]]] = {}

        def measure(label: str, study: Path, repeat: int, **where) -> None:
            elapsed, rows = timed_study(study, folder / f"{label}_{repeat}", fmu_dir, **where)
            if label not in best or elapsed < best[label][0]:
                best[label] = (elapsed, rows)

        for repeat in range(args.repeat):
            measure("w1", long_study, repeat, workers=1)
            measure("wn", long_study, repeat, workers=args.workers)
            measure("short_local", short_study, repeat, workers=args.workers)
        start = time.perf_counter()
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=40) as cluster:
            cluster_start = time.perf_counter() - start
            for repeat in range(args.repeat):
                measure("dask", long_study, repeat, scheduler=cluster.scheduler_address)
                measure("short_dask", short_study, repeat, scheduler=cluster.scheduler_address)
    (t1, rows1), (tn, rowsn), (td, rowsd) = best["w1"], best["wn"], best["dask"]
    (t_short_local, rows_short), (t_short_dask, rows_short_dask) = best["short_local"], best["short_dask"]
    print(f"study: {args.runs} runs of {args.stop_time:g} s simulated (adaptive, paper's snow, 1 ms steps); "
          f"best of {args.repeat}")
    def mean_run(rows: list[dict]) -> float:
        return sum(r["wall_time"] for r in rows) / len(rows)

    print(f"{'executor':<34}{'wall time [s]':>14}{'vs 1 worker':>13}{'one run in its worker [s]':>28}")
    print(f"{'local pool, 1 worker':<34}{t1:>14.2f}{1.0:>12.2f}x{mean_run(rows1):>28.3f}")
    print(f"{f'local pool, {args.workers} workers':<34}{tn:>14.2f}{t1 / tn:>12.2f}x{mean_run(rowsn):>28.3f}"
          f"   <- speed-up")
    print(f"{f'Dask LocalCluster, {args.workers} workers':<34}{td:>14.2f}{t1 / td:>12.2f}x{mean_run(rowsd):>28.3f}")
    print(f"Dask cluster start (not in the times above): {cluster_start:.2f} s")
    print(f"Dask overhead per run vs the local pool, {args.stop_time:g} s runs: {1e3 * (td - tn) / args.runs:+.1f} ms")
    print(f"Dask overhead per run vs the local pool, 10 ms runs: "
          f"{1e3 * (t_short_dask - t_short_local) / args.runs:+.1f} ms "
          f"(local {t_short_local:.2f} s, Dask {t_short_dask:.2f} s for {args.runs} runs)")
    print(f"rows equal (all but wall time): 1 vs {args.workers} workers {same_rows(rows1, rowsn)}, "
          f"local vs Dask {same_rows(rowsn, rowsd) and same_rows(rows_short, rows_short_dask)}")
    print(f"load average after: {os.getloadavg()[0]:.2f} (1 min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
