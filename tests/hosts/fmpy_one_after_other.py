"""Simulate AntiSlipPlant, then AntiSlipController, with fmpy.simulate_fmu in one process.

usage: python fmpy_one_after_other.py PLANT.fmu CONTROLLER.fmu STEPS OUT.json

Each FMU runs alone on its start values (plant: u = 0.3 V; controller: i = w = 0, u_r = 0.3 V) for
STEPS steps of 1 ms, output at every step. Writes JSON: each model's recorded outputs (lists) and
the names of the modules in sys.modules that contain "antislip" after both runs. Needs only FMPy.
"""

import json
import sys

from fmpy import simulate_fmu

H = 1e-3
OUTPUTS = {"plant": ["w", "v", "slip", "i"], "controller": ["u", "v_hat", "tau_f_hat", "slip_hat"]}


def main():
    plant, controller, steps, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    report = {}
    for name, path in (("plant", plant), ("controller", controller)):
        result = simulate_fmu(path, stop_time=steps * H, step_size=H, output_interval=H, output=OUTPUTS[name])
        report[name] = {column: result[column].tolist() for column in ("time", *OUTPUTS[name])}
    report["modules"] = sorted(m for m in sys.modules if "antislip" in m)
    with open(out, "w") as handle:
        json.dump(report, handle)


if __name__ == "__main__":
    main()
