"""Child processes the tests start: the ``antislip`` command of this interpreter, and SIGINT's default
action for a child that a test interrupts."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

#: The repository's root folder (the working directory of the commands the tests run).
ROOT = Path(__file__).resolve().parents[1]

#: The ``antislip`` command of this interpreter (the console script needs no installed entry point).
ANTISLIP = [sys.executable, "-m", "antislip_fmu.cli"]


def default_interrupt() -> None:
    """``preexec_fn`` of a child process that a test stops with SIGINT: the signal's default action.

    A test suite started in the background by a script runs with SIGINT ignored, and a child
    inherits that (and keeps ignoring it, as Python and this project do), so the test would
    measure how the suite was started instead of how the program handles Ctrl-C.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
