"""A watchdog for tests of bounded work: a block that would not end fails the test instead of hanging.

:func:`within` arms SIGALRM; its handler raises :class:`Hang` in whatever Python code runs at that
moment, also inside an FMU's model that runs in this interpreter (FMPy in-process: the FMU's layer
turns the exception into that call's fmi2Error). The block then fails: with :class:`Hang`, or with the
assertion after it when the code under test caught the exception.
"""

from __future__ import annotations

import signal
from contextlib import contextmanager


class Hang(Exception):
    """Raised by the watchdog inside the running Python code."""


@contextmanager
def within(seconds: float):
    """Fail the test if the block takes longer than ``seconds`` [s] (main thread only)."""
    fired = []

    def alarm(_signum, _frame):
        fired.append(True)
        raise Hang(f"took more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert not fired, f"took more than {seconds} s"
