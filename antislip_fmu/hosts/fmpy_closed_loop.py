"""Couple AntiSlipPlant and AntiSlipController with FMPy alone, as a host without this project would.

usage: python fmpy_closed_loop.py PLANT.fmu CONTROLLER.fmu STEPS [TRAJECTORY.csv]

Gauss-Seidel at h = 1 ms, plant first: at each t_k = k h read the plant's current and measured
speed, set them as the controller's inputs, read the controller's u and set it as the plant's
input, then step both. The command u_r is the controller input's start value (0.3 V). Prints one
JSON line with the Python version, the libpython files mapped into the process (the host's own,
when the FMUs share its interpreter) and the final plant outputs; with a fourth argument, writes
``time,w,v,slip,i,u,controller_u`` at every point (the plant's outputs, the input ``u`` it steps
with and the controller's output ``u``, equal under this order). The controller runs its start
values (mode ``adaptive``). Needs only FMPy (any Python from 3.10); imports nothing of antislip-fmu.
"""

import atexit
import json
import os
import shutil
import sys
import tempfile

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

H = 1e-3


def mapped_libpythons():
    """The shared libpython files mapped into this process (from /proc/self/maps; [] elsewhere)."""
    try:
        with open("/proc/self/maps") as maps:
            return sorted({line.split(None, 5)[-1].strip() for line in maps if "libpython" in line})
    except OSError:
        return []


def open_fmu(path, name, folder):
    """Instantiate the FMU at ``path`` as ``name``, unpacked into ``folder``, experiment set up from
    t = 0; returns it and its value references by variable name."""
    description = read_model_description(path)
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=extract(path, unzipdir=folder), instanceName=name,
                    modelIdentifier=description.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    return fmu, {v.name: v.valueReference for v in description.modelVariables}


def closed_loop(plant_path, controller_path, steps):
    """Run the coupled FMUs for ``steps`` steps (each FMU extracted afresh into a temporary folder,
    removed when the process ends); returns the rows ``[time, w, v, slip, i, u, controller_u]`` at
    every point and the final plant outputs by name."""
    work = tempfile.mkdtemp(prefix="antislip-fmpy-")
    # removed at exit, not at once: FMPy loads a binary with the working directory changed to the
    # binary's folder and then changed back, so while another thread of this host loads one, the
    # process may still stand in this folder
    atexit.register(shutil.rmtree, work, True)
    return _closed_loop(plant_path, controller_path, steps, work)


def _closed_loop(plant_path, controller_path, steps, work):
    plant, pv = open_fmu(plant_path, "plant", os.path.join(work, "plant"))
    controller, cv = open_fmu(controller_path, "controller", os.path.join(work, "controller"))
    sensed, drive = [pv["i"], pv["w_meas"]], [cv["u"]]
    recorded = [pv["w"], pv["v"], pv["slip"], pv["i"], pv["u"]]
    rows = []

    def exchange():
        controller.setReal([cv["i"], cv["w"]], plant.getReal(sensed))
        plant.setReal([pv["u"]], controller.getReal(drive))

    for fmu in (plant, controller):
        fmu.enterInitializationMode()
    exchange()
    for fmu in (plant, controller):
        fmu.exitInitializationMode()
    for k in range(steps + 1):
        t = k * H
        exchange()
        rows.append([t] + plant.getReal(recorded) + controller.getReal(drive))
        if k < steps:
            plant.doStep(t, H)
            controller.doStep(t, H)
    final = dict(zip(("w", "v", "slip", "i", "u"), plant.getReal(recorded)))
    for fmu in (plant, controller):
        fmu.terminate()
        fmu.freeInstance()
    return rows, final


def main():
    """Run the coupled FMUs as the module docstring says."""
    plant_path, controller_path, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
    rows, final = closed_loop(plant_path, controller_path, steps)
    if len(sys.argv) > 4:
        with open(sys.argv[4], "w") as out:
            out.write("time,w,v,slip,i,u,controller_u\n")
            out.writelines(",".join(repr(x) for x in row) + "\n" for row in rows)
    print(json.dumps({"python": "%d.%d" % sys.version_info[:2], "libpython": mapped_libpythons(), **final}))


if __name__ == "__main__":
    main()
