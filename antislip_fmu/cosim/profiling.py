"""Where a run's time goes: per FMU the time in doStep, get and set, and the master's own time.

With profiling on, the C stepping loop (:mod:`~antislip_fmu.cosim.kernel`) reads a monotonic clock
around every FMI call of the loop (``fmi2GetXxx``, ``fmi2SetXxx``, ``fmi2DoStep``) and adds up calls
and seconds per call site; :func:`profile_report` sums them per FMU and category. The master's own
time is the loop's wall time minus the time inside those calls: the exchange's copies, recording,
threshold checks, and the Python work between chunks (events, progress, streaming). Without
profiling the loop reads no clock.

Each timed call includes part of the clock's own cost; :func:`~antislip_fmu.cosim.kernel.timer_overhead`
measures it (an empty timed interval, about 20-40 ns) and it is subtracted from the FMI times and
counted as the master's.
"""

from __future__ import annotations

from typing import Any, Sequence

from .kernel import SteppingKernel, timer_overhead

__all__ = ["profile_report", "CATEGORIES", "format_profile"]

#: What is timed per FMU.
CATEGORIES = ("doStep", "get", "set")


def profile_report(kernel: SteppingKernel, names: Sequence[str], loop_seconds: float, steps: int) -> dict[str, Any]:
    """JSON-ready profile of a run's loop: per FMU (``names``, in that order) and category
    ``{"calls", "us", "us_per_step"}``, the master's own time, the loop's total (``loop_seconds``
    [s] of wall time over ``steps`` communication steps), the steps and the timer overhead [us]."""
    inner = timer_overhead()
    per_step = 1e6 / steps if steps else 0.0
    totals = {name: {category: [0, 0.0] for category in CATEGORIES} for name in names}
    for site, calls, seconds in zip(kernel.sites, kernel.site_calls, kernel.site_seconds):
        slot = totals[site.instance.name][site.category]
        slot[0] += int(calls)
        slot[1] += float(seconds)
    fmus: dict[str, Any] = {}
    inside = 0.0
    for name in names:
        entry = {}
        for category, (calls, seconds) in totals[name].items():
            seconds = max(seconds - calls * inner, 0.0)
            inside += seconds
            entry[category] = {"calls": calls, "us": seconds * 1e6, "us_per_step": seconds * per_step}
        fmus[name] = entry
    master = max(loop_seconds - inside, 0.0)
    return {"fmus": fmus, "master": {"us": master * 1e6, "us_per_step": master * per_step},
            "loop": {"us": loop_seconds * 1e6, "us_per_step": loop_seconds * per_step},
            "steps": steps, "timer_overhead_us": inner * 1e6}


def format_profile(profile: dict[str, Any]) -> str:
    """The profile of :func:`profile_report` as a text table (microseconds per step and totals)."""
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
