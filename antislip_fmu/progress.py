"""A text progress bar for long runs (the ``progress`` callback of the master)."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """Progress of a run on stderr, shown only once the run has lasted ``delay`` seconds.

    On a terminal it redraws one line; elsewhere (a log file, CI) it prints a line at every tenth
    of the run, so logs stay short.

    Args:
        label: text in front of the bar (the scenario name).
        stream: where to write (default ``sys.stderr``).
        delay: wall-clock seconds before the bar appears [s].
    """

    def __init__(self, label: str, stream=None, delay: float = 1.0):
        self.label, self.stream, self.delay = label, stream or sys.stderr, delay
        self._start = time.monotonic()
        self._interactive = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_tenth = -1
        self.shown = False

    def __call__(self, k: int, n: int) -> None:
        """Report that ``k`` of ``n`` communication steps are done."""
        if not self.shown and time.monotonic() - self._start < self.delay:
            return  # short runs finish without a bar
        self.shown = True
        fraction = k / n if n else 1.0
        if self._interactive:
            filled = int(30 * fraction)
            self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] {100 * fraction:5.1f} %")
            if k >= n:
                self.stream.write("\n")
        else:
            tenth = int(10 * fraction)
            if tenth == self._last_tenth:
                return
            self._last_tenth = tenth
            self.stream.write(f"{self.label}: {100 * fraction:.0f} % of {n} steps\n")
        self.stream.flush()
