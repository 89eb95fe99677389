"""The evaluation tables of docs/results.md: open loop, the paper's controller and the traction mode
against the physical traction limit, on every surface and the surface-change road, at 0.3 V and 1 V,
braking, the 2000 pulse/rev encoder (also at eight phases of its pulses at the start), and the
-50 %/+50 % mass vehicles; then the traction mode at eight noise seeds of the speed signal, what a
probe for grip costs where the motor binds, and what the controller measures of a light vehicle that
grips beside a nominal one that spins (the twin table).

Run: ``python bench/traction_table.py [--workers N]`` (in-process closed loop, about 30 s on two
cores). Every figure is a ratio against the limit computed in the same run
(:func:`antislip_fmu.physics.limit.traction_limit`): distance in 2 s (3 s on the surface-change road)
or stopping distance, in percent of the limit; "slip" is the largest |slip| after 0.1 s (braking: from
0.1 s until the vehicle has slowed to 10 % of its initial speed).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from antislip_fmu.pair.cases import Case  # noqa: E402
from antislip_fmu.running.evaluation import run_case  # noqa: E402

SURFACES = ("paper_snow", "dry_asphalt", "wet_asphalt", "snow", "ice", "surface_change")
MODES = (("open_loop", "open loop"), ("adaptive", "paper K_fb=1"), ("traction", "traction"))


def driving_cases() -> list[Case]:
    """Every surface and the road, 0.3 V and 1 V, the three modes."""
    return [Case(s, u, m, stop_time=3.0 if s == "surface_change" else 2.0)
            for u in (0.3, 1.0) for s in SURFACES for m, _ in MODES]


def braking_cases() -> list[Case]:
    """Braking from 2 m/s on every surface, -0.3 V and -1 V, the three modes."""
    return [Case(s, u, m) for u in (-0.3, -1.0) for s in SURFACES[:-1] for m, _ in MODES]


def variant_cases() -> list[Case]:
    """Encoder and mass variants of the traction mode (with open loop as the reference)."""
    cases = []
    for s in SURFACES[:-1]:
        for u in (0.3, 1.0):
            cases += [Case(s, u, "traction", encoder_ppr=2000),
                      Case(s, u, "open_loop", encoder_ppr=2000), Case(s, u, "adaptive", encoder_ppr=2000)]
    for M in (0.03, 0.09):
        for s in ("paper_snow", "ice"):
            for u in (0.3, 1.0):
                cases += [Case(s, u, "traction", M=M), Case(s, u, "traction", M=M, identify=True),
                          Case(s, u, "open_loop", M=M), Case(s, u, "adaptive", M=M)]
    return cases


#: Encoder phases at the start (fractions of a pulse) of the encoder-phase table.
ENCODER_PHASES = tuple(k / 8 for k in range(8))


def encoder_phase_cases() -> list[Case]:
    """The traction mode with the encoder at each of :data:`ENCODER_PHASES`, every surface, 0.3 V and 1 V."""
    return [Case(s, u, "traction", encoder_ppr=2000, encoder_phase=phase)
            for s in SURFACES[:-1] for u in (0.3, 1.0) for phase in ENCODER_PHASES]


#: Noise seeds of the noise-seed table (the default seed is 1).
NOISE_SEEDS = tuple(range(1, 9))


def noise_seed_cases() -> list[Case]:
    """The traction mode at each of :data:`NOISE_SEEDS`: the nominal vehicle on every surface at 0.3 V and
    1 V, and the -50 %/+50 % vehicles identified first on the paper's snow and ice."""
    groups = [Case(s, u, "traction") for s in SURFACES[:-1] for u in (0.3, 1.0)]
    groups += [Case(s, u, "traction", M=M, identify=True) for M in (0.03, 0.09) for s in ("paper_snow", "ice")
               for u in (0.3, 1.0)]
    return [dataclasses.replace(case, noise_seed=seed) for case in groups for seed in NOISE_SEEDS]


#: Probes of the probe-cost table: fraction of the torque cut [-] and duration [s].
PROBE_DEPTHS, PROBE_DURATIONS = (0.1, 0.3, 0.5, 1.0), (0.01, 0.02, 0.03, 0.04)


def _open_loop(M: float, command, stop_time: float, noise_enabled: bool = True):
    """The open-loop run (controller mode ``open_loop``: u = u_r) of the vehicle of mass ``M`` [kg] on the
    paper's snow under ``command(t)`` [V] for ``stop_time`` [s]: its recorded rows, one per 1 ms."""
    from antislip_fmu.control.parameters import ControllerParameters
    from antislip_fmu.running.inprocess import run_closed_loop
    from antislip_fmu.physics.plant import PlantParameters

    return run_closed_loop(PlantParameters(surface="paper_snow", M=M, noise_enabled=noise_enabled),
                           ControllerParameters(mode="open_loop"), command, stop_time).data


def _probed_distance(depth: float, duration: float, start: float = 0.005) -> float:
    """Distance [m] in 2 s of the light vehicle (0.03 kg) on the paper's snow at 0.3 V with the command cut
    by the fraction ``depth`` for ``duration`` [s] from ``start`` [s] (open loop, the paper's noise)."""
    rows = _open_loop(0.03, lambda t: 0.3 * (1.0 - depth) if start <= t < start + duration else 0.3, 2.0)
    return float(rows["plant.x"][-1])


#: Times [s] of the twin table.
TWIN_TIMES = (0.01, 0.02, 0.04, 0.06, 0.1)


def twin_signals() -> dict[float, tuple]:
    """time [s] -> ``(light, nominal)``, each ``(slip [-], w [rad/s], i [A], F [N])``: the light vehicle
    (0.03 kg) and the nominal one (0.06 kg) on the paper's snow at 0.3 V, open loop, without noise, at
    :data:`TWIN_TIMES`. The first grips, the second spins; the controller sees ``w`` and ``i``."""
    runs = [_open_loop(M, 0.3, max(TWIN_TIMES), noise_enabled=False) for M in (0.03, 0.06)]
    columns = ("plant.slip", "plant.w", "plant.i", "plant.F")
    return {t: tuple(tuple(float(rows[c][int(round(t / 1e-3))]) for c in columns) for rows in runs)
            for t in TWIN_TIMES}


def probe_costs() -> dict[tuple[float, float], float]:
    """(depth, duration [s]) -> distance lost [% of open loop's] by each probe of :data:`PROBE_DEPTHS` x
    :data:`PROBE_DURATIONS`: what a probe for grip costs where the motor binds."""
    open_loop = _probed_distance(0.0, 0.0)
    return {(depth, duration): 100.0 * (1.0 - _probed_distance(depth, duration) / open_loop)
            for depth in PROBE_DEPTHS for duration in PROBE_DURATIONS}


def _spread(runs: list[dict]) -> str:
    """Smallest / median / largest distance in % of the limit of ``runs``."""
    distances = [m["distance_vs_limit"] for m in runs]
    return f"{min(distances):.1f} / {statistics.median(distances):.1f} / {max(distances):.1f} %"


def _row(cells) -> str:
    return "| " + " | ".join(cells) + " |"


def _mode_table(title: str, cases: list[Case], results: dict, limit_key: str, ratio_key: str, slip_key: str) -> None:
    """Print one table: a row per surface and command, a column per mode (ratio % / slip)."""
    print(title)
    print(_row(["surface", "u_r [V]", "limit [m]"] + [label for _m, label in MODES]))
    print(_row(["---"] * (3 + len(MODES))))
    for first in cases[::len(MODES)]:
        row = [first.surface, f"{first.u_r:g}", f"{results[first][limit_key]:.3f}"]
        for mode, _label in MODES:
            m = results[dataclasses.replace(first, mode=mode)]
            row.append(f"{m[ratio_key]:.1f} % / {m[slip_key]:.3f}")
        print(_row(row))


def main(argv=None) -> int:
    """Print the tables; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    args = parser.parse_args(argv)
    cases = list(dict.fromkeys(driving_cases() + braking_cases() + variant_cases() + encoder_phase_cases()
                               + noise_seed_cases()))
    start = time.perf_counter()
    with ProcessPoolExecutor(max(1, args.workers)) as pool:
        results = dict(zip(cases, pool.map(run_case, cases)))
    elapsed = time.perf_counter() - start

    _mode_table("Driving: distance in % of the traction limit / largest |slip| after 0.1 s", driving_cases(),
                results, "limit_distance", "distance_vs_limit", "peak_slip_after_0.1s")
    _mode_table("\nBraking from 2 m/s: stopping distance in % of the limit / largest |slip| while braking",
                braking_cases(), results, "limit_stopping_distance", "stopping_distance_vs_limit", "peak_slip_braking")

    print("\nVariants: distance in % of the limit (traction mode: / largest |slip| after 0.1 s)")
    print(_row(["vehicle / sensor", "surface", "u_r [V]", "traction", "open loop", "paper K_fb=1", "M_hat start [kg]"]))
    print(_row(["---"] * 7))
    for case in variant_cases():
        if case.mode != "traction":
            continue
        m = results[case]
        ol = results[Case(case.surface, case.u_r, "open_loop", M=case.M, encoder_ppr=case.encoder_ppr)]
        paper = results.get(Case(case.surface, case.u_r, "adaptive", M=case.M, encoder_ppr=case.encoder_ppr))
        what = (f"encoder {case.encoder_ppr} ppr, speed_sensor = encoder" if case.encoder_ppr else
                f"M = {case.M:g} kg, " + ("identified first" if case.identify else "M0 = 0.06 kg"))
        print(_row([what, case.surface, f"{case.u_r:g}",
                    f"{m['distance_vs_limit']:.1f} % / {m['peak_slip_after_0.1s']:.3f}",
                    f"{ol['distance_vs_limit']:.1f} %",
                    f"{paper['distance_vs_limit']:.1f} %" if paper else "-", f"{m['start_M_hat']:.4f}"]))
    print(f"\nThe encoder at {len(ENCODER_PHASES)} phases (traction mode, 2000 pulse/rev): distance in % of the "
          "limit, smallest / median / largest; largest |slip| after 0.1 s over the phases")
    print(_row(["surface", "u_r [V]", "distance min / median / max", "slip max"]))
    print(_row(["---"] * 4))
    phased = encoder_phase_cases()
    for first in phased[::len(ENCODER_PHASES)]:
        runs = [results[dataclasses.replace(first, encoder_phase=phase)] for phase in ENCODER_PHASES]
        print(_row([first.surface, f"{first.u_r:g}", _spread(runs), f"{max(m['peak_slip_after_0.1s'] for m in runs):.3f}"]))

    print(f"\nThe paper's speed signal at {len(NOISE_SEEDS)} noise seeds (traction mode): distance in % of the "
          "limit, smallest / median / largest; largest |slip| after 0.1 s over the seeds")
    print(_row(["vehicle", "surface", "u_r [V]", "distance min / median / max", "slip max"]))
    print(_row(["---"] * 5))
    seeded = noise_seed_cases()
    for first in seeded[::len(NOISE_SEEDS)]:
        runs = [results[dataclasses.replace(first, noise_seed=seed)] for seed in NOISE_SEEDS]
        what = f"M = {first.M:g} kg, identified first" if first.identify else "nominal"
        print(_row([what, first.surface, f"{first.u_r:g}", _spread(runs),
                    f"{max(m['peak_slip_after_0.1s'] for m in runs):.3f}"]))
    print("\nWhat a probe for grip costs: distance lost in 2 s [% of open loop], light vehicle (0.03 kg), the "
          "paper's snow, 0.3 V, the command cut by a fraction for a time from 5 ms (open-loop plant)")
    print(_row(["cut"] + [f"{1e3 * duration:.0f} ms" for duration in PROBE_DURATIONS]))
    print(_row(["---"] * (1 + len(PROBE_DURATIONS))))
    costs = probe_costs()
    for depth in PROBE_DEPTHS:
        print(_row([f"{depth:g}"] + [f"{costs[depth, duration]:.2f} %" for duration in PROBE_DURATIONS]))
    print("\nTwins: the light vehicle (0.03 kg, gripping) and the nominal one (0.06 kg, spinning) on the paper's "
          "snow at 0.3 V, open loop, no noise: what the controller measures (w, i) and the tyre force")
    print(_row(["t [ms]", "slip light / nominal", "w [rad/s] light / nominal", "i [A] light / nominal",
                "F [N] light / nominal"]))
    print(_row(["---"] * 5))
    for t, (light, nominal) in twin_signals().items():
        print(_row([f"{1e3 * t:.0f}"] + [f"{a:.{digits}f} / {b:.{digits}f}"
                                         for digits, a, b in zip((2, 3, 3, 3), light, nominal)]))
    print(f"\n{len(cases)} runs in {elapsed:.0f} s ({args.workers} workers)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
