"""Four FMPy threads create, step and free one FMU at the same moment, ROUNDS times.

usage: python fmpy_threads.py MODEL.fmu ROUNDS
       python fmpy_threads.py PLANT.fmu ROUNDS CONTROLLER.fmu FMPY_CLOSED_LOOP.py

With a controller, each thread runs the closed loop of ``fmpy_closed_loop.py`` (the host script
shipped in antislip_fmu/hosts, loaded from its path: this script imports nothing of the project)
for 200 steps and the final plant outputs are compared.

Each thread has its own extraction of the FMU (as separate FMPy users would), so the threads load
four copies of the FMU's library that share one private package. They wait at a barrier, then
instantiate, initialise, step 20 times by 1 ms, read the first output, terminate and free. Prints
one JSON line: the failures (round, thread, error) and whether every thread of every round read
the same value as a sequential run.
"""

import json
import sys
import threading

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def run(description, folder, name):
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=folder, instanceName=name,
                    modelIdentifier=description.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    for k in range(20):
        fmu.doStep(k * 1e-3, 1e-3)
    output = next(v for v in description.modelVariables if v.causality == "output")
    value = fmu.getReal([output.valueReference])[0]
    fmu.terminate()
    fmu.freeInstance()
    return value


def load_closed_loop(script):
    """The ``closed_loop`` function of the shipped host script at ``script``."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("fmpy_closed_loop", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.closed_loop


def main():
    path, rounds = sys.argv[1], int(sys.argv[2])
    if len(sys.argv) > 4:
        closed_loop, controller = load_closed_loop(sys.argv[4]), sys.argv[3]
        job = lambda k: closed_loop(path, controller, 200)[1]  # noqa: E731
    else:
        description = read_model_description(path)
        folders = [extract(path) for _ in range(4)]
        job = lambda k: run(description, folders[k], f"thread{k}")  # noqa: E731
    expected = job(0)
    failures, values = [], []
    for round_ in range(rounds):
        barrier = threading.Barrier(4)

        def thread(k):
            barrier.wait()
            try:
                values.append(job(k))
            except Exception as error:  # noqa: BLE001 (every failure is reported)
                failures.append((round_, k, f"{type(error).__name__}: {error}"))

        threads = [threading.Thread(target=thread, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    print(json.dumps({"failures": failures, "runs": len(values), "identical": all(v == expected for v in values)}))


if __name__ == "__main__":
    main()
