"""Child processes the tests start: the ``antislip`` command of this interpreter, SIGINT's default
action for a child that a test interrupts, and the processes a child left."""

from __future__ import annotations

import os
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


def session_processes(session: int) -> list[int]:
    """The live processes of a session (Linux ``/proc``): a child started with ``start_new_session``
    and everything it started, however deep; exited ones not yet reaped (zombies) do not count."""
    members = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            if os.getsid(int(entry)) != session:
                continue
            with open(f"/proc/{entry}/stat") as stat:
                state = stat.read().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):  # ended meanwhile
            continue
        if state != "Z":
            members.append(int(entry))
    return members
