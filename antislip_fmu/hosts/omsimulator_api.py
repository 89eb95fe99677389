"""Run an SSP in OMSimulator's Python API, as an OMSimulator user would; record the plant at every step.

usage: PYTHONPATH=<omsimulator>/lib python omsimulator_api.py SYSTEM.ssp STEPS STEP_SIZE STOP_TIME OUT.csv TMPDIR

``SSP(path)`` imports the SSP with its inline parameter values, ``instantiate()`` applies them, except
String ones: it sets those before the C library instantiates the FMUs, which drops a String set
then, so the controller would run its start mode (measured: ``mode = traction`` from the SSP runs
``adaptive``). This script therefore sets each String value of the SSP's parameter sets again with
``setValue`` after ``instantiate()``, where it reaches the FMU. Then ``setFixedStepSize(STEP_SIZE)``,
``initialize()``; then one
``stepUntil`` per communication point at the times OMSimulator's own clock reaches (it adds the
step size to its time at every step, as ``simulate()`` does: 2000 steps of 1 ms end at
1.9999999999998905 s), reading the values after each (after OMSimulator has passed the outputs on
to the inputs), and a last ``stepUntil(STOP_TIME)``: the remainder its clock leaves, 1.09e-13 s
after 2000 steps of 1 ms. Writes ``time,w,v,slip,i,u,controller_u`` (plant outputs, the plant's
input ``u`` and the controller's output ``u``) after initialisation and after every call: STEPS + 2
rows, with OMSimulator's time, the last at STOP_TIME. Needs only OMSimulator's Python API (and
lxml); this script imports nothing of antislip-fmu.
"""

import sys

from OMSimulator import CRef, SSP, Settings

COLUMNS = ("time", "w", "v", "slip", "i", "u", "controller_u")
VARIABLES = (("plant", "w"), ("plant", "v"), ("plant", "slip"), ("plant", "i"), ("plant", "u"), ("controller", "u"))


def main():
    """Run the SSP in OMSimulator's Python API as the module docstring says."""
    ssp_path, steps, step_size, stop_time = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
    out, temp_dir = sys.argv[5], sys.argv[6]
    Settings.suppressPath = True
    ssp = SSP(ssp_path, temp_dir=temp_dir)
    system = ssp.activeVariant.system.name
    model = ssp.instantiate()
    for element in ssp.activeVariant.system.elements.values():  # String values, which instantiate() drops
        for name, (value, _unit, _description) in element.value.start_values.items():
            if isinstance(value, str):
                model.setValue(CRef(system, str(element.name), str(name)), value)
    model.setFixedStepSize(step_size)
    model.initialize()

    def values(time):
        return [time] + [model.getValue(CRef(system, element, name)) for element, name in VARIABLES]

    rows = [values(0.0)]
    time = 0.0
    for _ in range(steps):
        time = time + step_size  # OMSimulator's clock, which sums its steps
        model.stepUntil(time)
        rows.append(values(time))
    model.stepUntil(stop_time)
    rows.append(values(stop_time))
    model.terminate()
    model.delete()
    with open(out, "w") as handle:
        handle.write(",".join(COLUMNS) + "\n")
        handle.writelines(",".join(repr(float(x)) for x in row) + "\n" for row in rows)


if __name__ == "__main__":
    main()
