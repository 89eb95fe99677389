"""FMPy threads create, step and free FMUs at the same moment, ROUNDS times.

usage: python fmpy_threads.py MODEL.fmu ROUNDS                  four threads on one FMU
       python fmpy_threads.py PLANT.fmu ROUNDS --pair CONTROLLER.fmu   one thread each
       python fmpy_threads.py PLANT.fmu ROUNDS CONTROLLER.fmu FMPY_CLOSED_LOOP.py

In the last form, each of four threads runs the closed loop of ``fmpy_closed_loop.py`` (the host
script shipped in antislip_fmu/hosts, loaded from its path: this script imports nothing of the
project) for 200 steps and the final plant outputs are compared.

Each thread has its own extraction of the FMU (as separate FMPy users would), so the threads load
four copies of the FMU's library that share one private package. They wait at a barrier, then
instantiate, initialise, step 20 times by 1 ms, read the first output, terminate and free. Prints
one JSON line: the failures (round, thread, error) and whether every thread of every round read
the same value as a sequential run.
"""

import atexit
import json
import shutil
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


def single(path, name):
    """A job that runs the FMU at ``path`` once, from an extraction of its own (see :func:`run`)."""
    description = read_model_description(path)
    folder = extract(path)
    atexit.register(shutil.rmtree, folder, True)  # a host removes what it unpacked
    return lambda: run(description, folder, name)


def main():
    path, rounds, extra = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    if extra[:1] == ["--pair"]:
        jobs = [single(path, "plant"), single(extra[1], "controller")]
    elif extra:
        closed_loop, controller = load_closed_loop(extra[1]), extra[0]
        jobs = [lambda: closed_loop(path, controller, 200)[1]] * 4
    else:
        jobs = [single(path, f"thread{k}") for k in range(4)]
    expected = [job() for job in jobs]  # each job alone, one after the other
    failures, identical, runs = [], True, 0
    for round_ in range(rounds):
        barrier = threading.Barrier(len(jobs))
        values = [None] * len(jobs)

        def thread(k):
            barrier.wait()
            try:
                values[k] = jobs[k]()
            except Exception as error:  # noqa: BLE001 (every failure is reported)
                failures.append((round_, k, f"{type(error).__name__}: {error}"))

        threads = [threading.Thread(target=thread, args=(k,)) for k in range(len(jobs))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        runs += sum(v is not None for v in values)
        identical = identical and values == expected
    print(json.dumps({"failures": failures, "runs": runs, "identical": identical}))


if __name__ == "__main__":
    main()
