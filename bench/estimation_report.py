"""Print the final estimation errors [%] of every estimation case (the numbers quoted in the docs).

Usage::

    python bench/estimation_report.py            # all cases, about 30 s
    python bench/estimation_report.py --seeds 5  # also the spread over 5 noise seeds

Each case is a 10 s in-process closed loop (plant + controller at 1 ms, the paper's observation
noise), the same set-ups as tests/test_control_estimation.py.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from antislip_fmu.control import AntiSlipController, ControllerParameters  # noqa: E402
from antislip_fmu.running.inprocess import pulse_train, run_closed_loop  # noqa: E402
from antislip_fmu.paper import TABLE_I  # noqa: E402
from antislip_fmu.physics.plant import Plant, PlantParameters  # noqa: E402

J, B, D, R, M_PAPER = TABLE_I.J, TABLE_I.B, TABLE_I.D, TABLE_I.r, TABLE_I.M
PAPER_PULSES = pulse_train(0.3, 2.0, 1.0)
SPIN_TEST = pulse_train(0.6, 2.0, 1.0)


def pct(estimate: float, true: float) -> float:
    """Relative error [%]."""
    return 100.0 * (estimate / true - 1.0)


def noslip_case(M: float, seed: int) -> dict:
    """No-slip identification on dry asphalt, adaptive mode, nominal guesses, paper's pulses."""
    res = run_closed_loop(PlantParameters(M=M, surface="dry_asphalt", noise_seed=seed),
                          ControllerParameters(mode="adaptive"), PAPER_PULSES, 10.0)
    last = res[-1]
    return {"J+Mr2": pct(last["controller.theta1_noslip"], J + M * R * R),
            "B+Cr2": pct(last["controller.theta2_noslip"], B), "D": pct(last["controller.theta3_noslip"], D),
            "M_hat": pct(last["controller.M_hat"], M), "J_hat": pct(last["controller.J_hat"], J)}


def spin_case(J0_factor: float, model: str, M: float, seed: int, mode: str = "open_loop",
              command=SPIN_TEST) -> dict:
    """Slip-phase estimation on the paper's snow from J0 = factor J with theta1 already identified."""
    J0 = J0_factor * J
    params = ControllerParameters(mode=mode, slip_model=model, J0=J0, M0=M + (J - J0) / R ** 2, noslip_samples=0)
    res = run_closed_loop(PlantParameters(M=M, surface="paper_snow", noise_seed=seed), params, command, 10.0)
    last = res[-1]
    return {"J_hat": pct(last["controller.J_hat"], J), "M_hat": pct(last["controller.M_hat"], M),
            "slip samples": int((res["controller.phase"] == 2).sum())}


def sequence_case(J0_factor: float, M: float, seed: int, mode: str = "open_loop") -> dict:
    """Dry-asphalt pulses (no-slip model) then the snow spin test, one controller, wrong J0 and M0."""
    ctrl = AntiSlipController(ControllerParameters(mode=mode, J0=J0_factor * J, M0=M_PAPER))
    run_closed_loop(None, None, PAPER_PULSES, 10.0, controller=ctrl,
                    plant=Plant(PlantParameters(M=M, surface="dry_asphalt", noise_seed=seed)))
    res = run_closed_loop(None, None, SPIN_TEST, 10.0, controller=ctrl,
                          plant=Plant(PlantParameters(M=M, surface="paper_snow", noise_seed=seed + 1)))
    last = res[-1]
    return {"J+Mr2": pct(last["controller.theta1_noslip"], J + M * R * R), "J_hat": pct(last["controller.J_hat"], J),
            "M_hat": pct(last["controller.M_hat"], M)}


def cases():
    """(name, function of seed) for every reported case."""
    out = []
    for M in (M_PAPER, 1.5 * M_PAPER):
        out.append((f"no-slip, dry asphalt, paper pulses, adaptive, M={M:g}", lambda s, M=M: noslip_case(M, s)))
    for model in ("friction_offset", "paper"):
        for f in (0.5, 1.5):
            for M in (M_PAPER, 1.5 * M_PAPER):
                out.append((f"slip model {model}, snow spin test, open loop, J0={f}J, M={M:g}",
                            lambda s, f=f, model=model, M=M: spin_case(f, model, M, s)))
    for f in (0.5, 1.5):
        out.append((f"friction_offset, snow spin test, ADAPTIVE (feedback on), J0={f}J",
                    lambda s, f=f: spin_case(f, "friction_offset", M_PAPER, s, mode="adaptive")))
        out.append((f"friction_offset, snow, paper pulses 0.3 V, ADAPTIVE, J0={f}J",
                    lambda s, f=f: spin_case(f, "friction_offset", M_PAPER, s, mode="adaptive", command=PAPER_PULSES)))
    for f in (0.5, 1.5):
        for M in (M_PAPER, 1.5 * M_PAPER):
            out.append((f"sequence dry -> snow, open loop, J0={f}J, M0={M_PAPER:g}, M={M:g}",
                        lambda s, f=f, M=M: sequence_case(f, M, s)))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=1, help="number of noise seeds (1, 2, ...; default 1)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    print(f"final estimation errors [%] after 10 s (per case; seeds 1..{args.seeds}; "
          f"'slip samples' = RLS updates of the slip model)")
    for name, run in cases():
        results = [run(seed) for seed in range(1, args.seeds + 1)]
        keys = list(results[0])
        cells = []
        for key in keys:
            values = [r[key] for r in results]
            if key == "slip samples":
                cells.append(f"{key} {min(values)}" + (f"..{max(values)}" if len(values) > 1 else ""))
            elif len(values) == 1:
                cells.append(f"{key} {values[0]:+7.2f}")
            else:
                cells.append(f"{key} {min(values):+6.2f}..{max(values):+6.2f}")
        print(f"{name:<72} | " + " | ".join(cells))
    print(f"({time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
