"""Peak memory of long runs: the paper's adaptive scenario for 1 and 10 simulated minutes at 1 ms.

Each case runs in a fresh process (``run_scenario`` + ``write_run``, as ``antislip run`` does) and
reports that process's peak resident set size (``ru_maxrss``) and its wall time:

* ``streamed``: ``stream_to`` -- the rows go to ``result.csv`` in chunks of 5000 while the run steps;
* ``in memory``: the default -- every row is kept until the run ends (then metrics and CSV; no
  figures, so both cases write the same files but metrics).

Usage: ``python bench/bench_long_run.py [--minutes 1 10] [--in-memory]`` (``--in-memory`` adds the
in-memory cases for comparison).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, resource, sys, time, dataclasses
from antislip_fmu.files.locations import SCENARIO_DIR
from antislip_fmu.running.runner import run_scenario, write_run
from antislip_fmu.scenario import load_scenario
minutes, out, streamed = float(sys.argv[1]), sys.argv[2], sys.argv[3] == "streamed"
scenario = dataclasses.replace(load_scenario(SCENARIO_DIR / "paper_adaptive.toml"), stop_time=60.0 * minutes)
start = time.perf_counter()
result = run_scenario(scenario, fmu_dir=sys.argv[4], stream_to=out + ".stream.csv" if streamed else None)
write_run(result, out, figures=False)
print(json.dumps({"rows": result.metadata.n_rows, "wall": time.perf_counter() - start,
                  "loop_us_per_step": result.metadata.loop_time / result.metadata.n_steps * 1e6,
                  "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[1.0, 10.0])
    parser.add_argument("--in-memory", action="store_true", help="also run the in-memory cases")
    args = parser.parse_args(argv)
    from antislip_fmu.running.runner import ensure_fmus

    with tempfile.TemporaryDirectory(prefix="bench_long_") as work:
        fmu_dir = Path(work) / "fmus"
        ensure_fmus(fmu_dir)
        modes = ["streamed"] + (["in memory"] if args.in_memory else [])
        print(f"{'case':<22} {'rows':>8} {'peak RSS [MiB]':>15} {'loop [us/step]':>15} {'wall [s]':>9}")
        for minutes in args.minutes:
            for mode in modes:
                out = str(Path(work) / f"run-{minutes:g}-{mode.replace(' ', '_')}")
                done = subprocess.run([sys.executable, "-c", CHILD, str(minutes), out,
                                       "streamed" if mode == "streamed" else "memory", str(fmu_dir)],
                                      capture_output=True, text=True, check=True)
                row = json.loads(done.stdout.strip().splitlines()[-1])
                print(f"{f'{minutes:g} min, {mode}':<22} {row['rows']:>8} {row['peak_rss_mib']:>15.1f} "
                      f"{row['loop_us_per_step']:>15.1f} {row['wall']:>9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
