"""Helpers for the thin PythonFMU adapters in ``fmus/``: variable registration with units.

PythonFMU 0.7 has no notion of units or of output dependencies. The adapters register their
variables through :class:`AdapterVariables`, which records both; ``antislip build``
(:mod:`antislip_fmu.build`) writes them into ``modelDescription.xml`` afterwards.

It also gives the adapters a fast ``get_real`` (:func:`fmu_adapter`).

This module imports PythonFMU and is used only by the adapters and the build, never by the
physics or control code.
"""

from __future__ import annotations

from typing import Any, Callable, Iterable

from pythonfmu import Fmi2Causality, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from .parameters import describe


def fmu_adapter(cls):
    """Class decorator for the adapters: a ``get_real`` that builds nothing but its result.

    pythonfmu's ``get_real`` looks every value reference up in an ordered dict and checks its type on
    every call; a master reads all outputs every step. The replacement indexes a table of getters
    built once from the registered variables (same results; a non-Real reference raises the same
    ``TypeError``; the FMUs' native layer refuses unknown and mistyped references before Python runs).
    """
    def get_real(self, vrs):
        table = self.__dict__.get("_real_getters")
        if table is None:
            table = self._real_getters = _real_getter_table(self.vars)
        return [table[vr]() for vr in vrs]

    cls.get_real = get_real
    return cls


def _real_getter_table(variables: dict) -> list:
    """Getter per value reference (``variables`` maps vr -> ScalarVariable); non-Real ones raise."""
    def not_real(vr):
        def fail():
            raise TypeError(f"Variable with valueReference={vr} is not of type Real!")
        return fail
    size = max(variables) + 1 if variables else 0
    table = [not_real(vr) for vr in range(size)]
    for vr, var in variables.items():
        if isinstance(var, Real):
            table[vr] = var.getter
    return table


def _variable_type(value: Any):
    """PythonFMU variable class for a Python value (bool before int: bool is an int)."""
    if isinstance(value, bool):
        return Boolean
    if isinstance(value, int):
        return Integer
    if isinstance(value, float):
        return Real
    if isinstance(value, str):
        return String
    raise TypeError(f"no FMI type for {value!r} ({type(value).__name__})")


class AdapterVariables:
    """Registers the variables of one ``Fmi2Slave`` and remembers their units and dependencies.

    Args:
        slave: the ``Fmi2Slave`` instance being constructed.
    """

    def __init__(self, slave):
        self.slave = slave
        self.units: dict[str, str] = {}
        #: output name -> names of the inputs it depends on directly (feedthrough)
        self.output_dependencies: dict[str, list[str]] = {}
        self.inputs: list[str] = []

    def parameters(self, params_type, get: Callable[[str], Any], set_: Callable[[str, Any], None]) -> None:
        """Register every field of a parameter dataclass as an FMI parameter, with the variability
        (``fixed`` or ``tunable``) of its declaration.

        Args:
            params_type: a dataclass declared with :func:`antislip_fmu.parameters.parameter`.
            get: ``get(name)`` returns the current value.
            set_: ``set_(name, value)`` checks and applies a value (raising ``ValueError`` if invalid).
        """
        for name, default, meta in describe(params_type):
            kind = _variable_type(default)
            variability = Fmi2Variability[meta["variability"]]
            self.slave.register_variable(kind(
                name, causality=Fmi2Causality.parameter, variability=variability,
                description=_describe(meta), getter=lambda n=name: get(n),
                setter=lambda value, n=name: set_(n, value)))
            if meta["unit"] and kind is Real:
                self.units[name] = meta["unit"]

    def real_input(self, name: str, unit: str, description: str, get: Callable[[], float],
                   set_: Callable[[float], None]) -> None:
        """Register a continuous Real input."""
        self.slave.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                                          description=description, getter=get, setter=set_))
        self.inputs.append(name)
        if unit:
            self.units[name] = unit

    def output(self, name: str, unit: str, description: str, get: Callable[[], Any],
               depends_on: Iterable[str] = (), kind=Real) -> None:
        """Register an output; ``depends_on`` lists the inputs it depends on at the same instant."""
        variability = Fmi2Variability.continuous if kind is Real else Fmi2Variability.discrete
        self.slave.register_variable(kind(name, causality=Fmi2Causality.output, variability=variability,
                                          description=description, getter=get))
        self.output_dependencies[name] = list(depends_on)
        if unit and kind is Real:
            self.units[name] = unit


def _describe(meta: dict) -> str:
    """Description text of a parameter, with its allowed range."""
    constraint = meta["constraint"]
    allowed = {"positive": " (> 0)", "nonnegative": " (>= 0)", "fraction": " (in (0, 1])"}.get(constraint, "")
    if isinstance(constraint, tuple):
        allowed = " (one of: " + ", ".join(constraint) + ")"
    return meta["description"] + allowed
