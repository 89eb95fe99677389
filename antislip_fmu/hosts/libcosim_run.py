"""Run an SSP in libcosim (libcosimpy), as a libcosim user would; record the plant at every step.

usage: python libcosim_run.py SYSTEM.ssp STEPS STEP_SIZE OUT.csv

libcosim builds the execution from the SSP (its inline parameter values applied at
initialisation), with a fixed step in integer nanoseconds (``round(STEP_SIZE * 1e9)``), and steps
all FMUs on the outputs of the previous communication point. A time-series observer records the
plant's ``w, v, slip, i, u`` and the controller's ``u`` at steps 0 .. STEPS - 1, a last-value
observer the values at STEPS. Writes ``time,w,v,slip,i,u,controller_u`` with libcosim's own time
(nanoseconds / 1e9). Needs only libcosimpy (this script imports nothing of antislip-fmu).
"""

import sys

from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

COLUMNS = ("time", "w", "v", "slip", "i", "u", "controller_u")
VARIABLES = (("plant", "w"), ("plant", "v"), ("plant", "slip"), ("plant", "i"), ("plant", "u"), ("controller", "u"))


def main():
    """Run the SSP in libcosim as the module docstring says."""
    ssp, steps, step_size, out = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    log_output_level(CosimLogLevel.WARNING)
    step_ns = round(step_size * 1e9)
    execution = CosimExecution.from_ssp_file(ssp_path=ssp, step_size=step_ns)
    series = CosimObserver.create_time_series(buffer_size=steps + 10)
    last = CosimObserver.create_last_value()
    execution.add_observer(series)
    execution.add_observer(last)
    references = []
    for instance, name in VARIABLES:
        index = execution.slave_index_from_instance_name(instance)
        vr = {v.name.decode(): v.reference for v in execution.slave_variables(index)}[name]
        series.start_time_series(index, value_reference=vr, variable_type=CosimVariableType.REAL)
        references.append((index, vr))
    if not execution.simulate_until(steps * step_ns):
        sys.exit("libcosim stopped before the end of the run")
    columns, times = [], None
    for index, vr in references:
        sample_times, sample_steps, values = series.time_series_real_samples(index, vr, 0, steps + 1)
        if list(sample_steps[:steps]) != list(range(steps)):
            sys.exit(f"libcosim recorded steps {sample_steps[:3]} .. {sample_steps[-3:]} of reference {vr}, "
                     f"expected 0 .. {steps - 1}")
        sample_times, values = sample_times[:steps], values[:steps]
        times = times or [t / 1e9 for t in sample_times]
        columns.append(values + [last.last_real_values(index, [vr])[0]])
    final_time = execution.status().current_time / 1e9
    del execution  # terminate and free the FMUs while this interpreter is alive
    with open(out, "w") as handle:
        handle.write(",".join(COLUMNS) + "\n")
        for k, time in enumerate(times + [final_time]):
            handle.write(",".join(repr(float(x)) for x in [time] + [column[k] for column in columns]) + "\n")


if __name__ == "__main__":
    main()
