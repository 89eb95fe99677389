"""Ctrl-C during a run: deferred to the next communication point instead of raised inside an FMU.

A ``KeyboardInterrupt`` raised while an FMU's code runs (PythonFMU FMUs run Python in this
process) would surface as ``fmi2Fatal`` "inside the FMU" and leave the instance unusable. While
:func:`deferred_interrupts` is active, SIGINT only sets :attr:`InterruptFlag.requested`; the master
checks the flag between two communication steps, stops there, frees the FMUs and reports
:class:`~antislip_fmu.errors.RunInterrupted` with the partial result. Nested uses share one flag, so
a caller that also writes the result can keep a second Ctrl-C from cutting the writing short.

Signal handlers can only be installed in the main thread; elsewhere the flag exists but nothing
sets it (the run then cannot be interrupted by Ctrl-C, as before). A process that SIGINT reaches
ignored (a background job of a script, which its shell starts so) keeps ignoring it, as Python
itself does: no handler is installed then either.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

__all__ = ["InterruptFlag", "deferred_interrupts"]


class InterruptFlag:
    """Set (``requested = True``) by SIGINT while :func:`deferred_interrupts` is active."""

    __slots__ = ("requested",)

    def __init__(self) -> None:
        self.requested = False

    def _handle(self, _signum, _frame) -> None:
        self.requested = True


_ACTIVE: list[InterruptFlag] = []


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[InterruptFlag]:
    """Within the block, Ctrl-C sets the returned flag instead of raising KeyboardInterrupt."""
    if _ACTIVE:
        yield _ACTIVE[-1]
        return
    flag = InterruptFlag()
    installed = (threading.current_thread() is threading.main_thread()
                 and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN)
    previous = signal.signal(signal.SIGINT, flag._handle) if installed else None
    _ACTIVE.append(flag)
    try:
        yield flag
    finally:
        _ACTIVE.pop()
        if installed:
            signal.signal(signal.SIGINT, previous)
