"""The stepping loop in C: ctypes mirror of ``stepping.h`` and the object the master drives.

:class:`SteppingKernel` packs what a compiled :class:`~antislip_fmu.cosim.plan.ExchangePlan` hands
it, a :class:`LoopPlan` (exchange operations :class:`Copy` and :class:`Call`, :class:`Stepper` doStep
calls, :class:`RecordedColumn` columns and :class:`ThresholdCheck` conditions, both reading a
:class:`ValueSlot`, and the external-input tables), into the C structures of ``stepping.h`` once per
run; :meth:`SteppingKernel.run` then runs a range of communication points without returning to
Python between two FMI calls. What it does at each point k, in order: the external inputs that
change at k (k >= 1), the exchange, the row ``k`` of the record buffer, the threshold events (a
firing one stops the range before its doStep), then ``fmi2DoStep(t_k, h)`` of every FMU in the
order, except at the last point. After an FMU ended the simulation, :meth:`SteppingKernel.finish_step`
and :meth:`SteppingKernel.run_last_point` run the rest of that step and the last point through the
same C loop, on a copy of its structure. A status of
``fmi2Warning`` is counted per call site and the run goes on; any other non-OK status stops the
range and names the call site.

The C functions are called with the GIL held (``ctypes.PYFUNCTYPE``): an FMU that runs Python code
(as this project's do) then acquires a GIL its thread already holds, which costs next to nothing.
The extension ``antislip_fmu.cosim._stepping`` is compiled when the package is installed
(``setup.py``); its structure sizes are checked against the mirror here when it is loaded, and the
tests check the mirror field by field against ``stepping.h`` (names, offsets, sizes, C types).

Each call site (one ``fmi2SetXxx``/``fmi2GetXxx`` call of a group of variables, or one instance's
``fmi2DoStep``) is a :class:`CallSite`; with ``profile`` on, the kernel adds up calls and seconds
per site with ``clock_gettime`` (:mod:`~antislip_fmu.cosim.profiling` reports them).
"""

from __future__ import annotations

import functools
from ctypes import (
    POINTER,
    PYFUNCTYPE,
    Structure,
    addressof,
    c_double,
    c_int,
    c_longlong,
    c_size_t,
    c_ubyte,
    c_void_p,
    cast,
    sizeof,
)
from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import numpy as np

from ..errors import ConfigurationError
from .references import OPERATORS

__all__ = ["SteppingKernel", "LoopPlan", "CallSite", "Copy", "Call", "Stepper", "ValueSlot", "RecordedColumn",
           "ThresholdCheck", "WarningCount", "COMPARISONS", "DONE", "THRESHOLD", "FAILED"]

#: How :meth:`SteppingKernel.run` ended: the range is done, a threshold fired, an FMI call failed.
DONE, THRESHOLD, FAILED = 0, 1, 2
#: Threshold comparisons in the order of ``stepping.c``'s ``CMP_*``.
COMPARISONS = OPERATORS

_OP_COPY_REAL, _OP_COPY_INTEGER, _OP_CALL = 0, 1, 2


# The mirror of stepping.h's structures: field for field, in order, with the ctypes type of each C type
# (c_void_p for any untyped pointer: void *, a function pointer, const unsigned int *).


class _Op(Structure):
    _fields_ = [("kind", c_int), ("site", c_int), ("function", c_void_p), ("component", c_void_p),
                ("value_references", c_void_p), ("count", c_size_t), ("target", c_void_p), ("source", c_void_p)]


class _Stepper(Structure):
    _fields_ = [("do_step", c_void_p), ("component", c_void_p), ("site", c_int)]


class _Column(Structure):
    _fields_ = [("source", c_void_p), ("is_real", c_int), ("column", c_size_t)]


class _Threshold(Structure):
    _fields_ = [("source", c_void_p), ("is_real", c_int), ("comparison", c_int), ("threshold", c_double),
                ("pending", c_int), ("fired", c_int)]


class _External(Structure):
    _fields_ = [("target", c_void_p), ("is_real", c_int), ("table", c_void_p)]


class _Kernel(Structure):
    _fields_ = [("exchange", POINTER(_Op)), ("n_exchange", c_size_t),
                ("externals", POINTER(_External)), ("n_externals", c_size_t),
                ("external_sets", POINTER(_Op)), ("n_external_sets", c_size_t),
                ("external_changes", POINTER(c_ubyte)), ("table_base", c_longlong),
                ("steppers", POINTER(_Stepper)), ("n_steppers", c_size_t),
                ("columns", POINTER(_Column)), ("n_columns", c_size_t),
                ("thresholds", POINTER(_Threshold)), ("n_thresholds", c_size_t),
                ("rows", POINTER(c_double)), ("row_width", c_size_t), ("row_base", c_longlong),
                ("start", c_double), ("step", c_double), ("n_steps", c_longlong),
                ("profile", c_int), ("site_seconds", POINTER(c_double)), ("site_calls", POINTER(c_longlong)),
                ("site_warnings", POINTER(c_longlong))]


class _Outcome(Structure):
    _fields_ = [("reason", c_int), ("k", c_longlong), ("site", c_int), ("status", c_int)]


#: The ctypes mirror of each structure of ``stepping.h`` by its C name, in the order of ``ks_layout``.
STRUCTURES = {"ks_op": _Op, "ks_stepper": _Stepper, "ks_column": _Column, "ks_threshold": _Threshold,
              "ks_external": _External, "ks_kernel": _Kernel, "ks_outcome": _Outcome}


@functools.cache
def _functions() -> dict[str, Any]:
    """The C functions (loaded once), after checking the extension's structure sizes against this mirror."""
    try:
        from . import _stepping
    except ImportError as exc:
        raise ConfigurationError(
            "the master's C stepping loop (antislip_fmu.cosim._stepping) is not built: install the package "
            f"with pip (pip install -e . in a checkout), which compiles it ({exc})") from exc
    layout = PYFUNCTYPE(None, POINTER(c_size_t))(_stepping.layout)
    mirrors = tuple(STRUCTURES.values())
    sizes = (c_size_t * len(mirrors))()
    layout(sizes)
    expected = [sizeof(s) for s in mirrors]
    if list(sizes) != expected:  # pragma: no cover - only a stale build of stepping.c gets here
        raise ConfigurationError(f"antislip_fmu.cosim._stepping does not match its mirror (structure sizes "
                                 f"{list(sizes)} against {expected}): reinstall the package")
    kernel, outcome = POINTER(_Kernel), POINTER(_Outcome)
    return {"run": PYFUNCTYPE(None, kernel, c_longlong, c_longlong, c_int, outcome)(_stepping.run),
            "exchange": PYFUNCTYPE(None, kernel, POINTER(_Op), c_size_t, outcome)(_stepping.exchange),
            "set_externals": PYFUNCTYPE(None, kernel, c_longlong, outcome)(_stepping.set_externals),
            "timer_overhead": PYFUNCTYPE(c_double, c_longlong)(_stepping.timer_overhead)}


def timer_overhead(repeats: int = 100000) -> float:
    """Mean seconds of one empty timed interval of the kernel's profile (its own cost per call)."""
    return float(_functions()["timer_overhead"](repeats))


@dataclass(frozen=True)
class CallSite:
    """One FMI call of the loop: which instance, what for (``"get"``, ``"set"``, ``"doStep"``) and a
    label for messages (the function and its variables)."""

    instance: Any  #: the :class:`~antislip_fmu.cosim.loading.FmuInstance`
    category: str  #: ``"get"``, ``"set"`` or ``"doStep"``
    label: str  #: e.g. ``"fmi2GetReal(w, i)"``, for messages and the profile


@dataclass(frozen=True)
class Copy:
    """Copy ``source[source_index]`` to ``target[target_index]`` (ctypes arrays of one kind)."""

    target: Any  #: ctypes array of the input values of a set call
    target_index: int  #: element of ``target`` written
    source: Any  #: ctypes read buffer of one kind
    source_index: int  #: element of ``source`` read
    is_real: bool  #: both are fmi2Real (c_double); else fmi2Integer or fmi2Boolean (c_int)


@dataclass(frozen=True)
class Call:
    """``function(component, value_references, count, values)`` at call site ``site``."""

    site: int  #: index of its :class:`CallSite` in the kernel's sites
    function: Any  #: the FMU's ctypes function (its address is what the kernel calls)
    component: int  #: the fmi2Component (its address)
    value_references: Any  #: ctypes array of c_uint
    values: Any  #: ctypes array or pointer of the kind's C type


class Stepper(NamedTuple):
    """``fmi2DoStep`` of one instance."""

    do_step: Any  #: the FMU's ctypes ``fmi2DoStep`` function
    component: int  #: the fmi2Component (its address)
    site: int  #: index of its :class:`CallSite` (category ``"doStep"``)


class ValueSlot(NamedTuple):
    """Where one exchanged value is read: element ``index`` of a read buffer."""

    buffer: Any  #: ctypes array of c_double (Real) or c_int (Integer, Boolean)
    index: int  #: element of ``buffer``
    is_real: bool  #: ``buffer`` holds fmi2Real values; else fmi2Integer or fmi2Boolean


class RecordedColumn(NamedTuple):
    """One recorded column: ``row[column]`` is the value in ``source`` after the exchange (an
    Integer or Boolean as a float64)."""

    source: ValueSlot  #: the value read in the exchange
    column: int  #: column of the record buffer (0 is the time)


class ThresholdCheck(NamedTuple):
    """A threshold event's condition, checked in C after the row of every point:
    ``value <comparison> threshold``."""

    source: ValueSlot  #: the observed value, read in the exchange
    comparison: str  #: one of :data:`COMPARISONS` (``">="``, ``"<="``, ``">"``, ``"<"``)
    threshold: float  #: in the observed variable's unit


class WarningCount(NamedTuple):
    """How often one call site returned fmi2Warning (:meth:`SteppingKernel.take_warnings`)."""

    site: CallSite  #: the call
    count: int  #: fmi2Warning statuses since the last count


@dataclass(frozen=True)
class LoopPlan:
    """Everything the C loop of one run reads, as the exchange plan
    (:class:`~antislip_fmu.cosim.plan.ExchangePlan`) compiled it for instantiated FMUs."""

    sites: Sequence[CallSite]  #: every call site; :class:`Call` and :class:`Stepper` index it
    exchange: Sequence[Copy | Call]  #: the exchange at every communication point, in order
    steppers: Sequence[Stepper]  #: one per instance, in the stepping order
    columns: Sequence[RecordedColumn]  #: the recorded columns of a row
    thresholds: Sequence[ThresholdCheck]  #: the threshold events' conditions
    #: the external tables and signals on their window of points
    #: (:class:`~antislip_fmu.cosim.plan.ExternalSamples`; :meth:`SteppingKernel.load_samples` moves it on)
    samples: Any
    external_sets: Sequence[Call]  #: the ``fmi2SetXxx`` calls of the external inputs
    grid: Any  #: the run's :class:`~antislip_fmu.timegrid.TimeGrid` (t_0 and h in seconds)


def _address(function: Any) -> int:
    return cast(function, c_void_p).value


def _element(array: Any, index: int) -> int:
    """Address of ``array[index]`` (a ctypes array or a pointer to its first element)."""
    base = addressof(array) if not hasattr(array, "contents") else cast(array, c_void_p).value
    return base + index * sizeof(array._type_)


def _slot_address(slot: ValueSlot) -> int:
    """Address of the value ``slot`` names."""
    return _element(slot.buffer, slot.index)


def _ops(operations: Sequence[Copy | Call]) -> Any:
    array = (_Op * max(len(operations), 1))()
    for op, operation in zip(array, operations):
        if isinstance(operation, Copy):
            op.kind = _OP_COPY_REAL if operation.is_real else _OP_COPY_INTEGER
            op.target = _element(operation.target, operation.target_index)
            op.source = _element(operation.source, operation.source_index)
        else:
            op.kind, op.site = _OP_CALL, operation.site
            op.function = _address(operation.function)
            op.component = operation.component
            op.value_references = addressof(operation.value_references)
            op.count = len(operation.value_references)
            op.target = _element(operation.values, 0)
    return array


class SteppingKernel:
    """The C loop of one run, with every structure it reads.

    Args:
        plan: the run's calls, exchange, recorded columns, threshold events and external inputs.
        rows: the record buffer (C-contiguous float64, one row per point from ``base``).

    Profiling starts off; :attr:`profile` switches it (the master does after initialization).
    """

    def __init__(self, plan: LoopPlan, rows: np.ndarray) -> None:
        self._functions = _functions()
        self.sites = tuple(plan.sites)
        count = max(len(self.sites), 1)
        self.site_seconds = (c_double * count)()
        self.site_calls = (c_longlong * count)()
        self.site_warnings = (c_longlong * count)()
        exchange, external_sets, steppers = plan.exchange, plan.external_sets, plan.steppers
        columns, thresholds, samples, grid = plan.columns, plan.thresholds, plan.samples, plan.grid
        self._exchange = _ops(exchange)
        self._external_sets = _ops(external_sets)
        self._steppers = (_Stepper * max(len(steppers), 1))()
        for entry, stepper in zip(self._steppers, steppers):
            entry.do_step, entry.component, entry.site = _address(stepper.do_step), stepper.component, stepper.site
        self._columns = (_Column * max(len(columns), 1))()
        for entry, recorded in zip(self._columns, columns):
            entry.source, entry.is_real = _slot_address(recorded.source), int(recorded.source.is_real)
            entry.column = recorded.column
        self.thresholds = (_Threshold * max(len(thresholds), 1))()
        for entry, check in zip(self.thresholds, thresholds):
            entry.source, entry.is_real = _slot_address(check.source), int(check.source.is_real)
            entry.comparison, entry.threshold = COMPARISONS.index(check.comparison), check.threshold
            entry.pending = 1
        self.samples = samples  # the kernel reads its window arrays in place
        self._externals = (_External * max(len(samples.arrays), 1))()
        for entry, array, sampled in zip(self._externals, samples.arrays, samples.entries):
            entry.target, entry.table = _element(sampled.values, sampled.index), array.ctypes.data
            entry.is_real = int(array.dtype == np.float64)
        if not rows.flags.c_contiguous or rows.dtype != np.float64:
            raise ValueError("the record buffer must be a C-contiguous float64 array")
        self._rows = rows
        kernel = self._kernel = _Kernel()
        kernel.exchange, kernel.n_exchange = cast(self._exchange, POINTER(_Op)), len(exchange)
        kernel.externals, kernel.n_externals = cast(self._externals, POINTER(_External)), len(samples.arrays)
        kernel.external_sets = cast(self._external_sets, POINTER(_Op))
        kernel.n_external_sets = len(external_sets)
        kernel.external_changes = samples.changes.ctypes.data_as(POINTER(c_ubyte)) if external_sets else None
        kernel.table_base = 0
        kernel.steppers, kernel.n_steppers = cast(self._steppers, POINTER(_Stepper)), len(steppers)
        kernel.columns, kernel.n_columns = cast(self._columns, POINTER(_Column)), len(columns)
        kernel.thresholds, kernel.n_thresholds = cast(self.thresholds, POINTER(_Threshold)), len(thresholds)
        kernel.rows, kernel.row_width = rows.ctypes.data_as(POINTER(c_double)), rows.shape[1]
        kernel.row_base = 0
        kernel.start, kernel.step, kernel.n_steps = grid.start, grid.step, grid.n_steps
        kernel.profile = 0
        kernel.site_seconds = cast(self.site_seconds, POINTER(c_double))
        kernel.site_calls = cast(self.site_calls, POINTER(c_longlong))
        kernel.site_warnings = cast(self.site_warnings, POINTER(c_longlong))
        self.outcome = _Outcome()

    @property
    def profile(self) -> bool:
        """Whether the loop times every FMI call per site (it can be switched between calls)."""
        return bool(self._kernel.profile)

    @profile.setter
    def profile(self, on: bool) -> None:
        self._kernel.profile = int(bool(on))

    def exchange(self, operations: Sequence[Copy | Call]) -> _Outcome:
        """Run ``operations`` once (the initialization exchange); returns the outcome."""
        ops = _ops(operations)
        self._functions["exchange"](self._kernel, cast(ops, POINTER(_Op)), len(operations), self.outcome)
        return self.outcome

    def set_externals(self, k: int) -> _Outcome:
        """Set the external inputs to their values at point ``k`` (in the loaded window); returns
        the outcome."""
        self._functions["set_externals"](self._kernel, k, self.outcome)
        return self.outcome

    def load_samples(self, k: int) -> int:
        """Sample the external inputs' window that holds point ``k``; returns its end (exclusive):
        a run must stop there."""
        self.samples.load(k)
        self._kernel.table_base = self.samples.base
        return self.samples.end

    def run(self, k_begin: int, k_end: int, row_base: int, from_step: bool = False) -> _Outcome:
        """Run the points ``k_begin .. k_end - 1`` (rows into the buffer from point ``row_base``).

        Returns the outcome: ``reason`` (:data:`DONE`, :data:`THRESHOLD`, :data:`FAILED`), ``k``
        (the next point to run if done, else the point where it stopped), ``site`` and ``status``
        of a failed call. ``from_step``: start at the doStep of ``k_begin`` (after a threshold).
        """
        self._kernel.row_base = row_base
        self._functions["run"](self._kernel, k_begin, k_end, int(from_step), self.outcome)
        return self.outcome

    def finish_step(self, k: int, first_stepper: int) -> _Outcome:
        """``fmi2DoStep(t_k, h)`` of the steppers from index ``first_stepper`` on, the rest of the step
        from ``t_k`` after an earlier FMU in the order ended the simulation there; returns the outcome
        (``reason`` :data:`DONE`, or :data:`FAILED` with the call site and status)."""
        kernel = _Kernel.from_buffer_copy(self._kernel)  # the same arrays; only the steppers' range differs
        kernel.steppers = cast(addressof(self._steppers) + first_stepper * sizeof(_Stepper), POINTER(_Stepper))
        kernel.n_steppers = max(self._kernel.n_steppers - first_stepper, 0)
        self._functions["run"](kernel, k, k + 1, 1, self.outcome)  # from_step: only the doStep of point k
        return self.outcome

    def run_last_point(self, k: int, row_base: int, exchange: Sequence[Copy | Call],
                       external_sets: Sequence[Call]) -> _Outcome:
        """Run point ``k`` as the run's last with these operations instead of the plan's: the external
        inputs that change at ``k`` (``external_sets``), ``exchange``, the row (into the buffer from
        point ``row_base``); no threshold is checked and no step follows. Returns the outcome."""
        exchange_ops, set_ops = _ops(exchange), _ops(external_sets)
        kernel = _Kernel.from_buffer_copy(self._kernel)  # the same buffers, rows and counters
        kernel.exchange, kernel.n_exchange = cast(exchange_ops, POINTER(_Op)), len(exchange)
        kernel.external_sets, kernel.n_external_sets = cast(set_ops, POINTER(_Op)), len(external_sets)
        kernel.n_thresholds, kernel.n_steps, kernel.row_base = 0, k, row_base
        self._functions["run"](kernel, k, k + 1, 0, self.outcome)
        return self.outcome

    def take_warnings(self) -> list[WarningCount]:
        """The call sites that returned fmi2Warning since the last call, with their counts (reset)."""
        found = []
        for i, n in enumerate(self.site_warnings):
            if n:
                found.append(WarningCount(self.sites[i], int(n)))
                self.site_warnings[i] = 0
        return found
