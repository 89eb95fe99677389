"""``antislip run --record-boundaries``: each FMU replayed alone by ``fmpy simulate`` from its inputs."""

from __future__ import annotations

import shlex
import subprocess
import sys

import numpy as np
import pytest

STATE_OUTPUTS = ("J_hat", "M_hat", "theta1_noslip", "theta2_noslip", "lambda_f_noslip", "tau_c_hat")


def _read(path):
    return np.genfromtxt(path, delimiter=",", names=True, deletechars="")


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.slow
def test_replaying_the_boundaries_reproduces_each_fmu(built_fmus, tmp_path, algorithm):
    scenario = tmp_path / "loop.toml"
    scenario.write_text(f'[scenario]\nname = "loop"\nstop_time = 0.5\nstep_size = 1e-3\nalgorithm = "{algorithm}"\n'
                        '[command]\ntype = "step"\namplitude = 0.3\n[controller]\nmode = "adaptive"\n')
    out = tmp_path / "run"
    run = subprocess.run([sys.executable, "-m", "antislip_fmu.cli", "run", str(scenario), "-q", "-o", str(out),
                          "--fmu-dir", str(built_fmus["AntiSlipPlant"].parent), "--record-boundaries"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    folder = out / "boundaries"
    script = (folder / "replay.sh").read_text().splitlines()
    commands = [shlex.split(line) for line in script if line.startswith("fmpy simulate")]
    assert len(commands) == 2 and any("fmpy records outputs after each step" in line for line in script)
    for command in commands:
        done = subprocess.run([sys.executable, "-m", "fmpy", *command[1:]], cwd=folder, capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stderr
    result = _read(out / "result.csv")
    plant, controller = _read(folder / "plant_replayed.csv"), _read(folder / "controller_replayed.csv")
    assert len(plant) == len(controller) == len(result)
    for name in ("i", "w", "w_meas", "v", "slip", "F"):
        reference = result[f"plant.{name}"]
        np.testing.assert_allclose(plant[name], reference, rtol=0, atol=1e-9 * np.max(np.abs(reference)))
    for name in STATE_OUTPUTS:
        reference = result[f"controller.{name}"]
        np.testing.assert_allclose(controller[name], reference, rtol=0, atol=1e-12 * np.max(np.abs(reference)))


@pytest.mark.slow
def test_the_boundary_of_a_table_input_is_what_the_master_applied(cosim_fmus):
    """A table on a discrete Real input is held between its points by the master, on a continuous one
    interpolated: the recorded boundary of each is the value its FMU received, checked through the
    FMUs' own outputs (Hold: y = u; Gain: y = k u)."""
    from antislip_fmu.running.boundaries import boundary_inputs
    from antislip_fmu.cosim import Master, System

    system = System()
    system.add_fmu("hold", cosim_fmus["Hold"])
    system.add_fmu("gain", cosim_fmus["Gain"])
    table = ([0.0, 0.045, 0.1], [1.0, 3.0, 5.0])
    master = Master(system, 0.01, 0.1, external_inputs={"hold.u": table, "gain.u": table})
    result = master.run()
    inputs = boundary_inputs(result, master.config)
    np.testing.assert_array_equal(inputs["hold"]["u"], result["hold.y"])
    gain = result["gain.y"] / inputs["gain"]["u"]
    np.testing.assert_allclose(gain, gain[0], rtol=1e-12)
    assert not np.array_equal(inputs["hold"]["u"], inputs["gain"]["u"])  # held and interpolated differ
