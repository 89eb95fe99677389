"""A text progress bar for long runs and studies, with the time left (the ``progress`` callback of
the master, and of a study's runs), and the names of the phases before and after the steps."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """Progress of a run on stderr, shown only once the run has lasted ``delay`` seconds.

    On a terminal it redraws one line; elsewhere (a log file, CI) it prints a line at every tenth
    of the run, so logs stay short. The time left is extrapolated from the rate since the first
    report (so work done before, such as the runs of a resumed study, does not count).

    Args:
        label: text in front of the bar (the scenario name).
        stream: where to write (default ``sys.stderr``).
        delay: wall-clock seconds before the bar appears [s].
        unit: what ``n`` counts, for the non-terminal lines (``"steps"``, ``"runs"``).
    """

    def __init__(self, label: str, stream=None, delay: float = 1.0, unit: str = "steps"):
        self.label, self.stream, self.delay, self.unit = label, stream or sys.stderr, delay, unit
        self._start = time.monotonic()
        self._first: tuple[int, float] | None = None
        self._interactive = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_tenth = -1
        self._mid_line = False  # a terminal's bar line not yet ended (a run that stopped before n)
        self.shown = False

    def __call__(self, k: int, n: int) -> None:
        """Report that ``k`` of ``n`` communication steps (or runs) are done."""
        if self._first is None:
            self._first = (k, time.monotonic())
        if not self.shown and time.monotonic() - self._start < self.delay:
            return  # short runs finish without a bar
        self.shown = True
        fraction = k / n if n else 1.0
        if self._interactive:
            filled = int(30 * fraction)
            self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] {100 * fraction:5.1f} %"
                              f"{self.time_left_text(k, n)}")
            self._mid_line = k < n
            if k >= n:
                self.stream.write("\n")
        else:
            tenth = int(10 * fraction)
            if tenth == self._last_tenth:
                return
            self._last_tenth = tenth
            self.stream.write(f"{self.label}: {100 * fraction:.0f} % of {n} {self.unit}{self.time_left_text(k, n)}\n")
        self.stream.flush()

    def phase(self, name: str) -> None:
        """Say on its own line that the phase ``name`` starts now (``"building FMUs"``, ``"metrics
        (traction limit)"``, ``"figures"``): work outside the steps, which the bar does not measure,
        so the user never waits at 100 % without being told why."""
        self.stream.write(f"{chr(10) if self._mid_line else ''}{self.label}: {name} ...\n")
        self._mid_line = False
        self.stream.flush()

    def time_left(self, k: int, n: int) -> float | None:
        """Estimated wall-clock time [s] until ``n`` is reached, from the rate since the first report;
        None before anything has progressed."""
        first_k, first_time = self._first if self._first is not None else (k, time.monotonic())
        if k <= first_k:
            return None
        rate = (k - first_k) / (time.monotonic() - first_time)
        return (n - k) / rate if rate > 0 else None

    def time_left_text(self, k: int, n: int) -> str:
        """``", 1 min 5 s left"`` (empty when unknown or done)."""
        left = self.time_left(k, n)
        if left is None or k >= n:
            return ""
        minutes, seconds = divmod(int(round(left)), 60)
        return f", {minutes} min {seconds:02d} s left" if minutes else f", {seconds} s left"
