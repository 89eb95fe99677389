"""A generic FMI 2.0 Co-Simulation master built on fmpy.

It knows nothing about this project's FMUs: it loads any FMI 2.0 CS FMUs, connects outputs to
inputs by name, steps them with Gauss-Seidel or Jacobi on the grid ``t_k = t_0 + k*h`` and records
every communication point. Semantics: see :mod:`antislip_fmu.cosim.master` and
``docs/cosimulation.md``.

Modules (one concern each):
    references -- the one parser of ``"instance.variable"`` and of conditions (``"plant.x >= 5"``)
    system     -- :class:`System`: named FMU instances, parameters, connections (picklable)
    config     -- :class:`RunConfig`: the master's arguments checked against the FMUs, once
    plan       -- the exchange plan: every FMI call of the stepping loop, precomputed
    master     -- :class:`Master`: loading, initialization, the stepping loop, how a run ends, cleanup
    interrupts -- Ctrl-C deferred to the next communication point
    recording  -- :class:`Result`, the record buffer, :func:`write_csv` (atomic)
    events     -- :class:`TimedEvent`, :class:`ThresholdEvent`
    inputs     -- :class:`ExternalInput`: u(t) callables and tables for unconnected inputs
    loading    -- :class:`FmuInstance`: one fmpy FMU2Slave with captured log and status checks
    instances  -- :class:`~.instances.InstanceStore`: extracted FMUs and instances kept across runs (fmi2Reset)
    variables  -- FMI variable kinds, typed value coercion, who may set what

Its exceptions (:class:`~antislip_fmu.errors.ConfigurationError`,
:class:`~antislip_fmu.errors.SimulationError`, :class:`~antislip_fmu.errors.RunInterrupted`) live
with all others in :mod:`antislip_fmu.errors`.

Example::

    from . import System, Master, write_csv

    system = System()
    system.add_fmu("plant", "fmus/AntiSlipPlant.fmu")
    system.add_fmu("controller", "fmus/AntiSlipController.fmu")
    system.connect("plant.w", "controller.w")
    system.connect("controller.u", "plant.u")
    result = Master(system, step_size=1e-3, stop_time=2.0).run()
    write_csv(result, "out/closed_loop.csv")
"""

from ..errors import ConfigurationError, RunInterrupted, SimulationError
from .events import ThresholdEvent, TimedEvent
from .inputs import ExternalInput
from .master import ALGORITHMS, GAUSS_SEIDEL, JACOBI, Master
from .recording import Result, ResultMetadata, read_csv, write_csv
from .references import Condition, parse_condition, parse_reference
from .system import Connection, FmuSpec, System

__all__ = [
    "ALGORITHMS",
    "GAUSS_SEIDEL",
    "JACOBI",
    "Condition",
    "ConfigurationError",
    "Connection",
    "ExternalInput",
    "FmuSpec",
    "Master",
    "Result",
    "ResultMetadata",
    "RunInterrupted",
    "SimulationError",
    "System",
    "ThresholdEvent",
    "TimedEvent",
    "parse_condition",
    "parse_reference",
    "read_csv",
    "write_csv",
]
