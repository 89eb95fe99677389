"""Per-step cost of the co-simulation master against baselines measured in the same process.

Chain: ``Source.y -> Gain.u``, ``Gain.y -> Integrator.u`` (the tiny pythonfmu FMUs of
``tests/fmus/``, built by ``tests/testfmus.py``), recording ``src.y``, ``gain.y``, ``integ.x``, h = 1 ms.

Baselines (same FMU binaries, same process):
  bare doStep       a loop doing nothing but the 3 ``fmi2DoStep`` calls per step
  hand-written      the minimal straight-line loop with exactly the master's FMI calls
                    (3 ``fmi2GetReal``, 2 ``fmi2SetReal``, 3 ``fmi2DoStep``) and the same row copy,
                    no status checks -- the floor for a master that makes these calls from Python
                    (this master makes them from C: its stepping loop is antislip_fmu/cosim/stepping.c)
  fmpy.simulate_fmu fmpy's own CS loop on the single Integrator FMU, against the master running
                    that single FMU (1 ``fmi2GetReal`` + 1 ``fmi2DoStep`` per step for both)

Master and fmpy times are per-step differences between a long and a short run, which removes
the fixed cost of extracting, loading and instantiating; the loops are timed directly. All times are
CPU time of this process (``time.process_time``; the FMUs run in it), so other processes on a shared
machine disturb them far less than wall time.
The master's own overhead is ``master - hand-written`` (us/step).

Run: ``python bench/bench_master.py [--steps 10000] [--repeat 5]``
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import sys
import tempfile
import time
from pathlib import Path

import fmpy
import numpy as np

from antislip_fmu.cosim import Master, System
from antislip_fmu.cosim.loading import FmuInstance, extract_fmus

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from testfmus import build_test_fmus  # noqa: E402  (the test FMUs' sources live with the tests)

H = 1e-3
SHORT = 10

#: CPU time of this process [s]: the FMUs run in it, so this is the work done, and time spent waiting
#: for the CPU while other processes run (a shared machine) is not counted.
_clock = time.process_time


def chain_system(fmus: dict[str, Path]) -> System:
    """Source -> Gain (k=2) -> Integrator."""
    system = System()
    system.add_fmu("src", fmus["Source"])
    system.add_fmu("gain", fmus["Gain"], {"k": 2.0})
    system.add_fmu("integ", fmus["Integrator"])
    system.connect("src.y", "gain.u")
    system.connect("gain.y", "integ.u")
    return system


def per_step(run, n_steps: int, repeat: int) -> float:
    """(best T(n_steps) - best T(SHORT)) / (n_steps - SHORT) over ``repeat`` runs each, in microseconds.

    The best of each length is taken separately: the best of the differences would pick the pair in
    which the short run happened to be slowest (a one-time cost in it) and understate the step.
    """
    run(SHORT)  # one-time costs of the first run in this process (imports inside the FMUs)
    best_short = best_long = float("inf")
    for _ in range(repeat):
        t0 = _clock()
        run(SHORT)
        t1 = _clock()
        run(n_steps)
        t2 = _clock()
        best_short, best_long = min(best_short, t1 - t0), min(best_long, t2 - t1)
    return (best_long - best_short) / (n_steps - SHORT) * 1e6


def master_runner(system: System, algorithm: str, record: list[str]):
    """A function running the master for a number of steps."""
    def run(n: int) -> None:
        Master(system, H, n * H, algorithm=algorithm, record=record).run()
    return run


def fmpy_runner(path: Path):
    """A function running fmpy.simulate_fmu on one FMU for a number of steps."""
    def run(n: int) -> None:
        fmpy.simulate_fmu(str(path), start_time=0.0, stop_time=n * H, step_size=H, output_interval=H,
                          output=["x"], validate=False)
    return run


class LoadedChain:
    """The chain's three FMUs instantiated and initialized by hand, for the bare loops."""

    def __init__(self, system: System) -> None:
        self.scratch, unzipdirs = extract_fmus(s.path for s in system.fmus)
        self.instances = [FmuInstance(s.name, unzipdirs[s.path], system.model_description(s.name))
                          for s in system.fmus]
        for inst, spec in zip(self.instances, system.fmus):
            inst.instantiate(logging_on=False)
            inst.setup_experiment(0.0, None)
            inst.set_values([(system.variable(f"{spec.name}.{k}"), v) for k, v in spec.parameters.items()], 0.0)
            inst.enter_initialization_mode(0.0)
            inst.exit_initialization_mode(0.0)
        self.system = system
        self.t = 0.0

    def vr(self, ref: str):
        return (ctypes.c_uint * 1)(self.system.variable(ref).valueReference)

    def bare_dostep(self, n_steps: int) -> float:
        """Seconds per step of n_steps rounds of 3 doStep calls."""
        steppers = [(i.do_step_function, i.component) for i in self.instances]
        k0 = round(self.t / H)
        t0 = _clock()
        for k in range(k0, k0 + n_steps):
            t = k * H
            for do_step, c in steppers:
                do_step(c, t, H, 1)
        self.t = (k0 + n_steps) * H
        return (_clock() - t0) / n_steps

    def hand_written(self, n_steps: int) -> float:
        """Seconds per step of the minimal Gauss-Seidel loop with the master's FMI calls."""
        src, gain, integ = self.instances
        get_s, get_g, get_i = (i.get_functions["Real"] for i in self.instances)
        set_g, set_i = gain.set_functions["Real"], integ.set_functions["Real"]
        cs, cg, ci = src.component, gain.component, integ.component
        vr_sy, vr_gu, vr_gy, vr_iu, vr_ix = (self.vr(r) for r in ("src.y", "gain.u", "gain.y", "integ.u", "integ.x"))
        values = (ctypes.c_double * 3)()
        p0, p1, p2 = (ctypes.cast(ctypes.addressof(values) + 8 * j, ctypes.POINTER(ctypes.c_double)) for j in range(3))
        u_g, u_i = (ctypes.c_double * 1)(), (ctypes.c_double * 1)()
        view = np.ctypeslib.as_array(values)
        rows = np.zeros((n_steps + 1, 4))
        ds_s, ds_g, ds_i = (i.do_step_function for i in self.instances)
        k0 = round(self.t / H)
        t0 = _clock()
        for k in range(n_steps + 1):
            t = (k0 + k) * H
            get_s(cs, vr_sy, 1, p0)
            u_g[0] = values[0]
            set_g(cg, vr_gu, 1, u_g)
            get_g(cg, vr_gy, 1, p1)
            u_i[0] = values[1]
            set_i(ci, vr_iu, 1, u_i)
            get_i(ci, vr_ix, 1, p2)
            rows[k, 1:] = view
            if k == n_steps:
                break
            ds_s(cs, t, H, 1)
            ds_g(cg, t, H, 1)
            ds_i(ci, t, H, 1)
        self.t = (k0 + n_steps) * H
        return (_clock() - t0) / n_steps

    def close(self) -> None:
        for inst in self.instances:
            inst.close()
        self.scratch.remove()


def main(argv: list[str] | None = None) -> None:
    """Build the FMUs, time every variant and print a table with ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10000, help="communication steps per run (default 10000)")
    parser.add_argument("--repeat", type=int, default=5, help="repetitions, best is reported (default 5)")
    args = parser.parse_args(argv)
    n, repeat = args.steps, args.repeat

    workdir = Path(tempfile.mkdtemp(prefix="bench_master_"))
    try:
        fmus = build_test_fmus(workdir, ("Source", "Gain", "Integrator"))
        system = chain_system(fmus)
        record = ["src.y", "gain.y", "integ.x"]

        chain = LoadedChain(system)
        try:
            bare = min(chain.bare_dostep(n) for _ in range(repeat)) * 1e6
            hand = min(chain.hand_written(n) for _ in range(repeat)) * 1e6
        finally:
            chain.close()
        gs = per_step(master_runner(system, "gauss-seidel", record), n, repeat)
        jacobi = per_step(master_runner(system, "jacobi", record), n, repeat)

        single = System()
        single.add_fmu("integ", fmus["Integrator"])
        master_single = per_step(master_runner(single, "gauss-seidel", ["integ.x"]), n, repeat)
        fmpy_single = per_step(fmpy_runner(fmus["Integrator"]), n, repeat)

        print(f"antislip_fmu.cosim master benchmark: {n} steps of h = {H * 1e3:g} ms, best of {repeat}, "
              f"fmpy {fmpy.__version__}, pythonfmu FMUs (each FMI call runs Python inside the FMU)")
        print()
        print("Source -> Gain -> Integrator (3 FMUs)        us/step   vs bare doStep   vs hand-written")
        for label, value in (("bare doStep loop (3 doStep)", bare),
                             ("hand-written loop (3 get, 2 set, 3 doStep)", hand),
                             ("master, Gauss-Seidel", gs),
                             ("master, Jacobi", jacobi)):
            print(f"  {label:<42} {value:8.2f}   {value / bare:10.2f}x   {value / hand:12.2f}x")
        print(f"  master overhead over hand-written: Gauss-Seidel {gs - hand:+.2f} us/step, "
              f"Jacobi {jacobi - hand:+.2f} us/step")
        print()
        print("Single Integrator FMU (1 get + 1 doStep)      us/step")
        print(f"  fmpy.simulate_fmu                          {fmpy_single:8.2f}")
        print(f"  master                                     {master_single:8.2f}   "
              f"ratio master/fmpy = {master_single / fmpy_single:.2f}")
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
