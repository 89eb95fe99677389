"""Run an SSP in Ecos in-process (ecospy), as an Ecos user would; record the plant at every step.

usage: python ecos_inprocess.py SYSTEM.ssp STEPS STEP_SIZE OUT.csv

Ecos builds the system from the SSP, applies the parameter set ``scenario`` at initialisation and
steps all FMUs with a fixed step (each FMU on the outputs of the previous communication point).
Writes ``time,w,v,slip,i,u,controller_u`` (plant outputs, the plant's input ``u`` and the
controller's output ``u`` as Ecos reads them) after initialisation and after every step, with
the time as Ecos reports it. Needs only ecospy (this script imports nothing of antislip-fmu).
"""

import sys

from ecospy import EcosLib, EcosSimulation

COLUMNS = ("time", "w", "v", "slip", "i", "u", "controller_u")
VARIABLES = ("plant::w", "plant::v", "plant::slip", "plant::i", "plant::u", "controller::u")


def main():
    """Run the SSP in Ecos as the module docstring says."""
    ssp, steps, step_size, out = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    EcosLib.set_log_level("warn")
    rows = []
    with EcosSimulation(step_size=step_size, ssp_path=ssp) as simulation:
        if not simulation.init(parameter_set="scenario"):
            sys.exit(f"Ecos could not initialise the system: {EcosLib.get_last_error()}")

        def record():
            rows.append([simulation.get_time()] + [simulation.get_real(name) for name in VARIABLES])

        record()
        for _ in range(steps):
            simulation.step(1)
            record()
        simulation.terminate()
    with open(out, "w") as handle:
        handle.write(",".join(COLUMNS) + "\n")
        handle.writelines(",".join(repr(float(x)) for x in row) + "\n" for row in rows)


if __name__ == "__main__":
    main()
