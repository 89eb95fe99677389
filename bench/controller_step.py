"""Per-sample cost of the controller in CPython: output() + update() [us], per mode and slip model.

Usage::

    python bench/controller_step.py [--samples 20000]

The inputs are recorded from an in-process closed loop on the paper's snow (open-loop spin test and
the paper's adaptive run), so the estimation paths run as they do in use (both RLS are exercised).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from antislip_fmu.control import AntiSlipController, ControllerParameters  # noqa: E402
from antislip_fmu.running.inprocess import pulse_train, run_closed_loop  # noqa: E402
from antislip_fmu.physics.plant import PlantParameters  # noqa: E402


def recorded_inputs(seconds: float) -> list[tuple[float, float, float]]:
    """(i, w_meas, u_r) of an open-loop spin test on snow [A, rad/s, V]."""
    res = run_closed_loop(PlantParameters(), ControllerParameters(mode="open_loop", noslip_samples=0),
                          pulse_train(0.6, 2.0, 1.0), seconds)
    return list(zip(res["plant.i"].tolist(), res["plant.w_meas"].tolist(), res["controller.u_r"].tolist()))


def per_sample_us(params: ControllerParameters, inputs) -> float:
    """Best of 3 timings of output() + update() per sample [us]."""
    best = float("inf")
    for _ in range(3):
        ctrl = AntiSlipController(params)
        output, update = ctrl.output, ctrl.update
        start = time.perf_counter()
        for i, w, u_r in inputs:
            output(i, w, u_r)
            update(i, w, u_r)
        best = min(best, (time.perf_counter() - start) / len(inputs))
    return best * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=20000)
    args = parser.parse_args(argv)
    inputs = recorded_inputs(args.samples * 1e-3)
    print(f"controller output()+update() per sample, {len(inputs)} samples, Python {sys.version.split()[0]}")
    for mode in ("open_loop", "fixed", "adaptive"):
        for model in ("friction_offset", "paper"):
            us = per_sample_us(ControllerParameters(mode=mode, slip_model=model, noslip_samples=0), inputs)
            print(f"  mode={mode:<10} slip_model={model:<16} {us:6.2f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
