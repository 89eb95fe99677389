"""The master's C stepping loop (antislip_fmu/cosim/stepping.c): warning-free, memory-clean, and its
chunking, warnings and profile are invisible in the results."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import numpy as np
import pytest

import antislip_fmu.cosim.master as master_module
import antislip_fmu.cosim.plan as plan_module
from antislip_fmu.scenario.signals import PulseCommand
from antislip_fmu.cosim import Master, System
from antislip_fmu.timegrid import TimeGrid
from antislip_fmu.native.compiler import c_compiler

from native_hosts import require

STEPPING_C = Path(master_module.__file__).with_name("stepping.c")
HERE = Path(__file__).resolve().parent
H = 1e-3


def test_the_loop_compiles_without_a_single_warning(tmp_path):
    include = sysconfig.get_paths()["include"]
    done = subprocess.run([c_compiler(), "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{include}",
                           "-o", str(tmp_path / "stepping.so"), str(STEPPING_C)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def _mixed_system(fmus):
    """Source y = 1 + t -> Gain -> Integrator, an external table on the gain, a held input."""
    system = System()
    system.add_fmu("src", fmus["Source"], {"a0": 1.0, "a1": 1.0})
    system.add_fmu("gain", fmus["Gain"], {"k": 1.0})
    system.add_fmu("integ", fmus["Integrator"])
    system.connect("src.y", "gain.u")
    system.connect("gain.y", "integ.u")
    return system


def _run_mixed(fmus, tmp_path, name, **options):
    events = [(0.017, "gain.k", 2.0), ("integ.x >= 0.05", "gain.k", -1.0), ("src.y >= 1.09", "gain.k", 0.5)]
    master = Master(_mixed_system(fmus), H, 0.2, events=events, stream_to=tmp_path / f"{name}.csv", chunk_rows=7,
                    **options)
    result = master.run()
    return result, (tmp_path / f"{name}.csv").read_text()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.slow
def test_chunks_of_one_point_and_of_thousands_give_the_same_run(cosim_fmus, tmp_path, monkeypatch, algorithm):
    """Timed and threshold events, streaming in chunks of 7 rows: the same file and events whether
    the C loop returns to Python after every point or runs as far as it may."""
    chunked, chunked_file = _run_mixed(cosim_fmus, tmp_path, "chunked", algorithm=algorithm)
    monkeypatch.setattr(master_module, "_MAX_CHUNK", 1)
    single, single_file = _run_mixed(cosim_fmus, tmp_path, "single", algorithm=algorithm)
    assert chunked_file == single_file
    assert chunked.metadata.events == single.metadata.events
    assert [e["time"] for e in chunked.metadata.events] == [0.017, 0.034, 0.09]
    x = np.genfromtxt(tmp_path / "chunked.csv", delimiter=",", names=True)["integx"]
    assert len(x) == 201 and x[60] < x[35] and x[-1] > x[100]  # the gain was -1 from 0.034 s, 0.5 from 0.09 s


@pytest.mark.parametrize("window", [2, 3, 50])
@pytest.mark.slow
def test_external_inputs_sampled_window_by_window_equal_the_whole_grid_sampled_at_once(cosim_fmus, monkeypatch,
                                                                                      window):
    """A table (interpolated, many changes) on the gain's input, a pulse signal on the integrator:
    the inputs the FMUs saw equal the table and the pulse sampled on the whole grid at once, for
    windows of 2, 3 and 50 points (windows that end next to the run's end overlap the one before)."""
    monkeypatch.setattr(plan_module, "SAMPLE_WINDOW", window)
    system = System()
    system.add_fmu("gain", cosim_fmus["Gain"], {"k": 1.0})
    system.add_fmu("integ", cosim_fmus["Integrator"])
    table = ([0.0, 0.0123, 0.05, 0.0801], [0.0, 2.0, -1.0, 4.0])
    pulse = PulseCommand(amplitude=3.0, start=0.02, width=0.031)
    result = Master(system, H, 0.1, external_inputs={"gain.u": table, "integ.u": pulse},
                    record=["gain.y", "integ.u", "integ.x"]).run()
    times = TimeGrid.checked(0.0, 0.1, H).times()
    np.testing.assert_array_equal(result["gain.y"], np.interp(times, *table))
    np.testing.assert_array_equal(result["integ.u"], pulse.sample(times))
    np.testing.assert_allclose(result["integ.x"], np.concatenate([[0.0], np.cumsum(H * pulse.sample(times)[:-1])]),
                               rtol=0, atol=1e-12)


def test_warnings_are_counted_per_call_and_the_run_goes_on(cosim_fmus, monkeypatch):
    """CosimStop returns fmi2Warning from fmi2GetReal and fmi2DoStep while its time is before
    warn_until = 4.5 ms: two reads in initialization, reads at t = 0..4 ms, steps from t = 0..4 ms."""
    def run():
        system = System()
        system.add_fmu("stop", cosim_fmus["Stop"], {"t_end": 1.0, "warn_until": 0.0045})
        return Master(system, H, 0.01, record=["stop.y"]).run()

    chunked = run()
    monkeypatch.setattr(master_module, "_MAX_CHUNK", 1)
    single = run()
    assert chunked.metadata.complete and chunked.metadata.end_reason == "stop time"
    assert chunked.metadata.warnings == single.metadata.warnings == 2 + 5 + 5
    np.testing.assert_array_equal(chunked["stop.y"], np.arange(11.0))


@pytest.mark.slow
def test_the_profile_counts_every_call_of_the_loop(cosim_fmus):
    result = Master(_mixed_system(cosim_fmus), H, 0.1, record=["src.y", "gain.y", "integ.x"], profile=True).run()
    profile = result.metadata.profile
    assert profile["steps"] == 100
    for name in ("src", "gain", "integ"):
        assert profile["fmus"][name]["doStep"]["calls"] == 100
        assert profile["fmus"][name]["get"]["calls"] == 101
    assert profile["fmus"]["gain"]["set"]["calls"] == 101 and profile["fmus"]["src"]["set"]["calls"] == 0
    inside = sum(row["us"] for entry in profile["fmus"].values() for row in entry.values())
    assert 0 < inside < profile["loop"]["us"]
    assert profile["master"]["us"] == pytest.approx(profile["loop"]["us"] - inside)


MASTER_RUN = textwrap.dedent("""
    import sys
    from antislip_fmu.cosim import Master, System
    system = System()
    system.add_fmu("plant", sys.argv[1])
    system.add_fmu("controller", sys.argv[2], {"mode": "adaptive"})
    for source, target in [("plant.i", "controller.i"), ("plant.w_meas", "controller.w"),
                           ("controller.u", "plant.u")]:
        system.connect(source, target)
    result = Master(system, 1e-3, 0.02, events=[("plant.w >= 1e-6", "controller.u_r", 0.25)],
                    profile=True).run()
    print("rows", len(result), "events", len(result.metadata.events))
""")


@pytest.mark.slow
def test_a_master_run_under_valgrind_has_no_invalid_access(built_fmus, tmp_path):
    """The project's two FMUs through the C loop, a threshold event and the profile on, under
    memcheck: no invalid read, write or free anywhere in the process."""
    valgrind = shutil.which("valgrind")
    require(valgrind is not None, "valgrind is not installed (apt-get install valgrind)")
    log = tmp_path / "memcheck.log"
    script = tmp_path / "run.py"
    script.write_text(MASTER_RUN)
    done = subprocess.run([valgrind, "--tool=memcheck", f"--suppressions={HERE / 'native' / 'valgrind.supp'}",
                           f"--log-file={log}", sys.executable, str(script), str(built_fmus["AntiSlipPlant"]),
                           str(built_fmus["AntiSlipController"])],
                          capture_output=True, text=True, timeout=900, env={**os.environ, "PYTHONMALLOC": "malloc"})
    report = log.read_text()
    assert done.returncode == 0, done.stderr[-3000:]
    assert "rows 21 events 1" in done.stdout
    for kind in ("Invalid read", "Invalid write", "Invalid free", "Mismatched free", "Process terminating"):
        assert kind not in report, report[report.find(kind) - 200:report.find(kind) + 3000]
