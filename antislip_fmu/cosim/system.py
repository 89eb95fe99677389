"""Description of a coupled system: named FMU instances, their parameters and their connections.

A :class:`System` holds only plain values -- file paths, instance names, parameter values and
connections -- so it can be pickled (for instance to run a parameter sweep on Dask workers), turned
into an SSP file, or built from a scenario file. Model descriptions are read from the ``.fmu``
files (no binary is loaded) to validate every name and type as soon as it is given; they are
cached per process and dropped when pickling.

Example::

    system = System()
    system.add_fmu("plant", "fmus/AntiSlipPlant.fmu", parameters={"M": 0.09})
    system.add_fmu("controller", "fmus/AntiSlipController.fmu")
    system.connect("plant.w", "controller.w")
    system.connect("controller.u", "plant.u")

Variables are addressed as ``"<instance>.<variable>"``; the instance name is the text before the
first dot, the rest is the FMI variable name (which may itself contain dots).
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from typing import Any, Mapping

import fmpy

from ..errors import ConfigurationError, closest_name
from .archives import check_archive
from .references import INSTANCE_NAME, parse_reference
from .variables import STRING, can_set_before_initialization, coerce_value, kind_of

__all__ = ["System", "FmuSpec", "Connection", "read_model_description"]

def read_model_description(path: str | os.PathLike) -> Any:
    """The model description of an FMI 2.0 Co-Simulation FMU file (fmpy's ``ModelDescription``),
    read once per file version (the path, size and modification time): a scenario's loader and its
    master both read it.

    Raises:
        ConfigurationError: the file is missing, its archive is not allowed (see
            :mod:`antislip_fmu.cosim.archives`), it cannot be read, or it is not an FMI 2.0
            Co-Simulation FMU.
    """
    abspath = os.path.abspath(os.fspath(path))
    try:
        status = os.stat(abspath)
    except OSError:
        status = None
    if status is None or not os.path.isfile(abspath):
        raise ConfigurationError(f"file not found: {abspath}")
    return _read_model_description(abspath, status.st_size, status.st_mtime_ns)


@functools.lru_cache(maxsize=32)
def _read_model_description(abspath: str, _size: int, _mtime_ns: int) -> Any:
    check_archive(abspath)
    try:
        md = fmpy.read_model_description(abspath)
    except Exception as exc:  # fmpy raises plain Exceptions for broken files
        raise ConfigurationError(f"cannot read {abspath}: {exc}") from exc
    if md.fmiVersion != "2.0":
        raise ConfigurationError(f"{abspath} is FMI {md.fmiVersion}; this master runs FMI 2.0 only")
    if md.coSimulation is None:
        raise ConfigurationError(f"{abspath} has no Co-Simulation interface (Model Exchange only)")
    return md


@dataclass(frozen=True)
class FmuSpec:
    """One FMU instance of a system.

    Attributes:
        name: instance name, unique in the system (letters, digits, underscores).
        path: absolute path of the ``.fmu`` file.
        parameters: parameter and start values by variable name, already converted to the
            variable's type; set after instantiation and before initialization. Treat as
            read-only: change them with :meth:`System.set_parameters`.
    """

    name: str
    path: str
    parameters: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """A connection from an output of one FMU instance to an input of another (or the same) one.

    Attributes:
        source_fmu, source_variable: the output that provides the value.
        target_fmu, target_variable: the input that receives it.
    """

    source_fmu: str
    source_variable: str
    target_fmu: str
    target_variable: str

    @property
    def source(self) -> str:
        """The source as ``"<instance>.<variable>"``."""
        return f"{self.source_fmu}.{self.source_variable}"

    @property
    def target(self) -> str:
        """The target as ``"<instance>.<variable>"``."""
        return f"{self.target_fmu}.{self.target_variable}"

    def __str__(self) -> str:
        return f"{self.source} -> {self.target}"


class System:
    """Named FMI 2.0 Co-Simulation FMU instances, their parameter values and their connections.

    The order in which FMUs are added is the default Gauss-Seidel order of
    :class:`~antislip_fmu.cosim.master.Master` and the default column order of results.
    """

    def __init__(self) -> None:
        """Create an empty system."""
        self._fmus: dict[str, FmuSpec] = {}
        self._connections: list[Connection] = []
        self._model_descriptions: dict[str, Any] = {}
        self._variable_index: dict[str, dict[str, Any]] = {}

    # -- building -----------------------------------------------------------------------------

    def add_fmu(self, name: str, path: str | os.PathLike, parameters: Mapping[str, Any] | None = None) -> None:
        """Add an FMU instance.

        Parameters:
            name: instance name, unique in the system (letters, digits and underscores, not
                starting with a digit); it prefixes the instance's columns in results.
            path: the ``.fmu`` file (FMI 2.0 with Co-Simulation). The same file may be added
                several times under different names.
            parameters: parameter/start values by variable name, e.g. ``{"M": 0.09}``; each value
                is checked against the variable's type in the modelDescription.

        Raises:
            ConfigurationError: duplicate or invalid name, unreadable file, an archive that is not
                allowed (see :mod:`antislip_fmu.cosim.archives`), not an FMI 2.0 Co-Simulation FMU,
                unknown parameter or value of the wrong type.
        """
        if not isinstance(name, str) or not INSTANCE_NAME.match(name):
            raise ConfigurationError(
                f"invalid FMU instance name {name!r}: use letters, digits and underscores, not starting with a digit"
            )
        if name in self._fmus:
            raise ConfigurationError(
                f"FMU instance '{name}' already exists; instances are: {', '.join(self._fmus)}"
            )
        abspath = os.path.abspath(os.fspath(path))
        try:
            md = read_model_description(abspath)
        except ConfigurationError as exc:
            raise ConfigurationError(f"FMU instance '{name}': {exc}") from None
        self._model_descriptions[name] = md
        self._fmus[name] = FmuSpec(name=name, path=abspath, parameters={})
        try:
            self.set_parameters(name, parameters or {})
        except ConfigurationError:
            del self._fmus[name]
            del self._model_descriptions[name]
            self._variable_index.pop(name, None)
            raise

    def set_parameters(self, name: str, parameters: Mapping[str, Any]) -> None:
        """Set or replace parameter/start values of the instance ``name`` (merged with earlier ones).

        Raises:
            ConfigurationError: unknown instance or variable, a variable FMI does not allow to set
                before initialization, or a value of the wrong type.
        """
        spec = self.fmu(name)
        if not isinstance(parameters, Mapping):
            raise ConfigurationError(
                f"parameters of FMU instance '{name}' must be a mapping of variable name to value, "
                f"got {type(parameters).__name__}"
            )
        checked = dict(spec.parameters)
        for var_name, value in parameters.items():
            if not isinstance(var_name, str):
                raise ConfigurationError(f"parameter names of FMU instance '{name}' must be strings, got {var_name!r}")
            argument = ("parameters", f"{name}.{var_name}")
            try:
                variable = self.variable(f"{name}.{var_name}")
                where = f"parameter '{name}.{var_name}'"
                if not can_set_before_initialization(variable):
                    settable = [v.name for v in self.model_description(name).modelVariables
                                if can_set_before_initialization(v)]
                    raise ConfigurationError(
                        f"{where} cannot be set: it has causality '{variable.causality}' and variability "
                        f"'{variable.variability}'; settable variables of '{name}' are: {', '.join(settable) or '(none)'}"
                    )
                checked[var_name] = coerce_value(variable, value, where)
            except ConfigurationError as exc:
                raise ConfigurationError(str(exc), argument) from None
        self._fmus[name] = FmuSpec(name=spec.name, path=spec.path, parameters=checked)

    def connect(self, source: str, target: str) -> None:
        """Connect the output ``source`` to the input ``target``, both ``"<instance>.<variable>"``.

        Raises:
            ConfigurationError: unknown instance or variable, the source is not an output, the
                target is not an input or is already connected, the types differ, or a String
                variable is connected (this master exchanges Real, Integer/Enumeration and Boolean).
                ``error.argument`` is ``("connect", "from")`` or ``("connect", "to")`` for a problem
                of one end.
        """
        source_variable = self.variable_with(source, ("output",), ("connect", "from"))
        target_variable = self.variable_with(target, ("input",), ("connect", "to"))
        src_fmu, src_name = parse_reference(source)
        dst_fmu, dst_name = parse_reference(target)
        src_kind, dst_kind = kind_of(source_variable), kind_of(target_variable)
        if src_kind != dst_kind:
            raise ConfigurationError(
                f"cannot connect '{source}' ({source_variable.type}) to '{target}' ({target_variable.type}): types differ"
            )
        if src_kind == STRING:
            raise ConfigurationError(
                f"cannot connect '{source}' to '{target}': String connections are not supported "
                "(only Real, Integer/Enumeration and Boolean)"
            )
        existing = self.connection_to(target)
        if existing is not None:
            raise ConfigurationError(f"input '{target}' is already connected to '{existing.source}'", ("connect", "to"))
        self._connections.append(Connection(src_fmu, src_name, dst_fmu, dst_name))

    # -- queries ------------------------------------------------------------------------------

    @property
    def names(self) -> tuple[str, ...]:
        """Instance names in the order they were added."""
        return tuple(self._fmus)

    @property
    def fmus(self) -> tuple[FmuSpec, ...]:
        """The FMU instances in the order they were added."""
        return tuple(self._fmus.values())

    @property
    def connections(self) -> tuple[Connection, ...]:
        """The connections in the order they were made."""
        return tuple(self._connections)

    def fmu(self, name: str) -> FmuSpec:
        """Return the instance ``name``.

        Raises:
            ConfigurationError: no such instance (the message lists the existing ones).
        """
        try:
            return self._fmus[name]
        except (KeyError, TypeError):
            raise ConfigurationError(
                f"unknown FMU instance {name!r}{closest_name(str(name), self._fmus)}; "
                f"instances are: {', '.join(self._fmus) or '(none)'}"
            ) from None

    def model_description(self, name: str) -> Any:
        """The fmpy ``ModelDescription`` of instance ``name`` (read once per process and cached)."""
        spec = self.fmu(name)
        md = self._model_descriptions.get(name)
        if md is None:
            md = fmpy.read_model_description(spec.path)
            self._model_descriptions[name] = md
        return md

    def variable(self, reference: str) -> Any:
        """The fmpy ``ModelVariable`` for ``"<instance>.<variable>"``.

        Raises:
            ConfigurationError: unknown instance or variable; the message lists the instance's
                inputs, outputs and parameters and suggests the closest name.
        """
        instance, var_name = parse_reference(reference)
        index = self._variable_index.get(instance)
        if index is None:
            md = self.model_description(instance)
            index = self._variable_index[instance] = {v.name: v for v in md.modelVariables}
        variable = index.get(var_name)
        if variable is not None:
            return variable
        all_names = list(index)
        raise ConfigurationError(
            f"FMU instance '{instance}' ({os.path.basename(self._fmus[instance].path)}) has no variable "
            f"'{var_name}'{closest_name(var_name, all_names)}; inputs: {', '.join(self.inputs(instance)) or '(none)'}; "
            f"outputs: {', '.join(self.outputs(instance)) or '(none)'}; "
            f"parameters: {', '.join(self.parameter_names(instance)) or '(none)'}"
        )

    def variable_with(self, reference: str, causalities: tuple[str, ...], argument: Any = None) -> Any:
        """The variable ``reference`` if its causality is one of ``causalities``.

        Raises:
            ConfigurationError: no such variable, or another causality; the message names the
                closest variable of those causalities and lists them (``error.argument`` is
                ``argument``).
        """
        try:
            instance, var_name = parse_reference(reference)
            self.fmu(instance)
        except ConfigurationError as exc:
            raise ConfigurationError(str(exc), argument) from None
        variable = self.variable(reference) if self.has_variable(reference) else None
        if variable is not None and variable.causality in causalities:
            return variable
        wanted = [v.name for v in self.model_description(instance).modelVariables if v.causality in causalities]
        kind = " or ".join(causalities)
        article = "an" if kind[0] in "aeiou" else "a"
        found = f" (its causality is {variable.causality!r})" if variable is not None else ""
        raise ConfigurationError(f"'{reference}' is not {article} {kind} of {instance}{found}"
                                 f"{closest_name(var_name, wanted)}; {' and '.join(c + 's' for c in causalities)} "
                                 f"of {instance}: {', '.join(wanted) or '(none)'}", argument)

    def readable_variable(self, reference: str, argument: Any = None) -> Any:
        """The variable ``reference`` of any causality (to record or observe); an unknown one raises
        as :meth:`variable_with` for outputs: the closest output and the list of outputs."""
        if self.has_variable(reference):
            return self.variable(reference)
        return self.variable_with(reference, ("output",), argument)

    def has_variable(self, reference: str) -> bool:
        """True if ``"<instance>.<variable>"`` names a variable of an instance of this system."""
        try:
            instance, var_name = parse_reference(reference)
            return any(v.name == var_name for v in self.model_description(instance).modelVariables)
        except ConfigurationError:
            return False

    def outputs(self, name: str) -> tuple[str, ...]:
        """Names of the outputs of instance ``name`` in modelDescription order."""
        return tuple(v.name for v in self.model_description(name).modelVariables if v.causality == "output")

    def inputs(self, name: str) -> tuple[str, ...]:
        """Names of the inputs of instance ``name`` in modelDescription order."""
        return tuple(v.name for v in self.model_description(name).modelVariables if v.causality == "input")

    def parameter_names(self, name: str) -> tuple[str, ...]:
        """Names of the parameters (causality ``parameter``) of instance ``name``."""
        return tuple(v.name for v in self.model_description(name).modelVariables if v.causality == "parameter")

    def connection_to(self, target: str) -> Connection | None:
        """The connection that feeds the input ``target`` (``"<instance>.<variable>"``), or None."""
        for connection in self._connections:
            if connection.target == target:
                return connection
        return None

    # -- copies and pickling ------------------------------------------------------------------

    def copy(self) -> "System":
        """An independent copy (parameter dictionaries are copied too)."""
        new = System()
        new._fmus = {n: FmuSpec(s.name, s.path, dict(s.parameters)) for n, s in self._fmus.items()}
        new._connections = list(self._connections)
        new._model_descriptions = dict(self._model_descriptions)
        new._variable_index = dict(self._variable_index)
        return new

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_model_descriptions"] = {}
        state["_variable_index"] = {}
        return state

    def __repr__(self) -> str:
        fmus = ", ".join(f"{s.name}={os.path.basename(s.path)}" for s in self._fmus.values())
        conns = ", ".join(str(c) for c in self._connections)
        return f"System(fmus=[{fmus}], connections=[{conns}])"
