"""Where a run's time goes: per FMU the time in doStep, get and set, and the master's own time.

:class:`RunProfile` instruments a compiled :class:`~antislip_fmu.cosim.plan.ExchangePlan` by
wrapping each raw FMI function of the stepping loop (``fmi2GetXxx``, ``fmi2SetXxx``, ``fmi2DoStep``)
in a timer that counts calls and adds up their duration. The master's own time is the loop's wall
time minus the time inside those calls: the exchange bookkeeping, recording, events and external
inputs. A run without profiling never builds the wrappers, so profiling costs nothing when off.

Each timed call adds the cost of the wrapper (a Python call and two clock reads, measured once per
profile as ``timer_overhead_us`` per call) to the total; the part of it that falls inside the timed
interval is subtracted from the FMI times and counted as the master's.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Callable

from .plan import ExchangePlan, FmiCall, Stage, Stepper

__all__ = ["RunProfile", "CATEGORIES", "format_profile"]

#: What is timed per FMU.
CATEGORIES = ("doStep", "get", "set")


def _timed(function: Callable[..., int], slot: list, clock: Callable[[], float] = time.perf_counter):
    """``function`` wrapped: each call adds 1 to ``slot[0]`` and its duration [s] to ``slot[1]``."""
    def call(*args: Any) -> int:
        start = clock()
        status = function(*args)
        slot[1] += clock() - start
        slot[0] += 1
        return status
    return call


def _inner_overhead(repeats: int = 20000) -> float:
    """Seconds a timed call of a function that does nothing reports (the timer's own share)."""
    slot = [0, 0.0]
    nothing = _timed(lambda *args: 0, slot)
    for _ in range(repeats):
        nothing(None, None, 0, None)
    return slot[1] / repeats


class RunProfile:
    """Call counts and times per FMU and category, for the stepping loop of one run.

    Args:
        names: the instance names, in the order to report them.
    """

    def __init__(self, names: tuple[str, ...] | list[str]) -> None:
        self.names = tuple(names)
        self.slots = {name: {category: [0, 0.0] for category in CATEGORIES} for name in self.names}
        self.loop_seconds = 0.0  #: wall time of the stepping loop [s], set by the master
        self.steps = 0  #: communication steps taken in the loop
        self._inner = _inner_overhead()

    def instrument(self, plan: ExchangePlan) -> None:
        """Replace the FMI functions of ``plan``'s stepping loop by timed wrappers (initialization
        is not timed)."""
        def timed_call(call: FmiCall, category: str) -> FmiCall:
            return replace(call, function=_timed(call.function, self.slots[call.instance.name][category]))

        plan.stages = [Stage(stage.gathers, [timed_call(c, "set") for c in stage.sets],
                             [timed_call(c, "get") for c in stage.gets]) for stage in plan.stages]
        plan.external_sets = [timed_call(c, "set") for c in plan.external_sets]
        plan.steppers = [Stepper(_timed(s.do_step, self.slots[s.instance.name]["doStep"]), s.component, s.instance)
                         for s in plan.steppers]

    def report(self) -> dict[str, Any]:
        """JSON-ready: per FMU and category ``{"calls", "us", "us_per_step"}``, the master's own
        time, the loop's total, the steps and the timer overhead (microseconds)."""
        per_step = 1e6 / self.steps if self.steps else 0.0
        fmus: dict[str, Any] = {}
        inside = 0.0
        for name in self.names:
            entry = {}
            for category, (calls, seconds) in self.slots[name].items():
                seconds = max(seconds - calls * self._inner, 0.0)
                inside += seconds
                entry[category] = {"calls": calls, "us": seconds * 1e6, "us_per_step": seconds * per_step}
            fmus[name] = entry
        master = max(self.loop_seconds - inside, 0.0)
        return {"fmus": fmus, "master": {"us": master * 1e6, "us_per_step": master * per_step},
                "loop": {"us": self.loop_seconds * 1e6, "us_per_step": self.loop_seconds * per_step},
                "steps": self.steps, "timer_overhead_us": self._inner * 1e6}


def format_profile(profile: dict[str, Any]) -> str:
    """The profile of :meth:`RunProfile.report` as a text table (microseconds per step and totals)."""
    loop = profile["loop"]["us"] or 1.0
    lines = [f"profile of the stepping loop ({profile['steps']} steps; timer overhead "
             f"{profile['timer_overhead_us']:.2f} us per call, counted as master time)",
             f"{'where':<28} {'calls':>8} {'us total':>12} {'us/step':>9} {'share':>7}"]
    for name, entry in profile["fmus"].items():
        for category, row in entry.items():
            lines.append(f"{name + ' ' + category:<28} {row['calls']:>8} {row['us']:>12.0f} "
                         f"{row['us_per_step']:>9.2f} {row['us'] / loop:>6.1%}")
    for label in ("master", "loop"):
        row = profile[label]
        text = "master (own work)" if label == "master" else "loop total"
        lines.append(f"{text:<28} {'':>8} {row['us']:>12.0f} {row['us_per_step']:>9.2f} {row['us'] / loop:>6.1%}")
    return "\n".join(lines)
