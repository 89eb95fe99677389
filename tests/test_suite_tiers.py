"""The test suite's two tiers: the default run leaves the tests marked ``slow`` out (deselected, not
skipped), ``--full`` runs them, and the fast tier still runs the FMUs' bundled code from a process
that has not imported the project."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def _collected(*arguments: str) -> list[str]:
    done = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", *arguments],
                          cwd=HERE.parent, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return [line for line in done.stdout.splitlines() if "::" in line]


@pytest.mark.slow
def test_the_default_run_is_the_fast_tier_and_full_adds_the_slow_tests():
    module = "tests/test_native_layer.py"
    fast, full = _collected(module), _collected(module, "--full")
    assert set(fast) < set(full)
    assert any("under_valgrind" in name for name in set(full) - set(fast))
    # the fast tier runs the bundled code from a C host in a bare environment
    assert any("a_c_program_runs_each_fmu_from_a_bare_environment" in name for name in fast)
