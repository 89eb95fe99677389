"""Where a master's FMU instances come from: extracted and loaded once, reset between runs.

An :class:`InstanceStore` owns extracted FMU files and loaded, instantiated
:class:`~.loading.FmuInstance` objects for as long as it lives (a study's worker: its whole life).
A master takes an instance from it for each of its FMUs (:meth:`InstanceStore.acquire`) and gives
it back after the run (:meth:`InstanceStore.release`); the master itself stays the same whether its
instances are fresh or reused.

Reuse (``reuse=True``):

* an instance given back after a run that ended cleanly is terminated (``fmi2Terminate``, as at
  the end of every run) and kept; the next run of the same FMU file (same path, size and
  modification time), instance name and logging flag gets it after ``fmi2Reset``, which FMI 2.0
  (section 2.1.6) defines as the state after ``fmi2Instantiate``; the master then sets up the
  experiment, sets its parameters and initializes exactly as for a fresh instance;
* after ``fmi2Reset`` the variables the instance's previous run set and this run does not set
  (its parameters, inputs and event targets: :meth:`~.config.RunConfig.variables_set`) are set back
  to their model description's start values, so an FMU whose reset leaves such a value behind
  still starts the next run as a fresh instance would;
* an instance given back after a failed or interrupted run (an FMU error, a failed terminate,
  Ctrl-C) is freed, never reused; one that returned ``fmi2Fatal`` is left allocated, and so are the
  store's other instances of its FMU file, whose extraction is not used again (FMI 2.0: no
  further call to any instance of that FMU);
* an instance whose ``fmi2Reset`` fails (or whose start values cannot be set back) is dropped with
  a log line on ``antislip_fmu.cosim.fmu`` and a fresh instance takes its place.

Without reuse (``reuse=False``, what a master makes for itself when given no store) every instance
is loaded from a fresh extraction and freed when given back, and :meth:`close` removes the
extracted files: one run's life cycle, as before stores existed.

A store is not thread-safe: use one per thread (a Dask worker with several threads runs one per
thread).
"""

from __future__ import annotations

import os
from typing import Any, Iterable

from ..errors import SimulationError
from ..files.scratch import ScratchFolder
from .loading import FMU_LOGGER, FmuInstance, extract_fmus
from .variables import start_value

__all__ = ["InstanceStore"]

#: An FMU file as the store tells versions apart: absolute path, size [bytes], modification time [ns].
FileVersion = tuple[str, int, int]


def _file_version(path: str) -> FileVersion:
    absolute = os.path.abspath(path)
    status = os.stat(absolute)
    return absolute, status.st_size, status.st_mtime_ns


class InstanceStore:
    """Extracted FMUs and instantiated FMU instances, reused across runs (see the module docstring).

    Use as a context manager, or call :meth:`close`.

    Attributes:
        reuse: whether instances are kept and reset between runs.
        fresh, reused: how many instances :meth:`acquire` made and how many it reset, so far.
    """

    def __init__(self, reuse: bool = True) -> None:
        self.reuse = bool(reuse)
        self.fresh = 0
        self.reused = 0
        self._extractions: dict[FileVersion, tuple[ScratchFolder, str]] = {}
        self._abandoned: list[ScratchFolder] = []  # extractions of an FMU that returned fmi2Fatal
        self._idle: dict[tuple[FileVersion, str, bool], FmuInstance] = {}
        self._keys: dict[int, tuple[FileVersion, str, bool]] = {}  # id(instance) -> its key, while in use
        self._last_set: dict[int, frozenset[str]] = {}  # id(idle instance) -> what its last run set

    def __enter__(self) -> "InstanceStore":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def acquire(self, name: str, path: str, model_description: Any, logging_on: bool = True,
                parameters: Iterable[str] = ()) -> FmuInstance:
        """An instantiated instance ``name`` of the FMU file ``path`` (state ``"instantiated"``): the
        kept one after ``fmi2Reset`` if there is one, else a fresh one.

        Args:
            model_description: the FMU's fmpy ``ModelDescription``.
            logging_on: ``loggingOn`` of ``fmi2Instantiate`` (an instance is reused only with the same).
            parameters: the variables (names) the coming run sets before initialization; the others
                its previous run set are set back to their start values.

        Raises:
            ConfigurationError: the archive is not allowed, or the FMU has no binary for this platform.
            SimulationError: ``fmi2Instantiate`` failed.
        """
        version = _file_version(path)
        key = (version, name, bool(logging_on))
        instance = self._idle.pop(key, None) if self.reuse else None
        if instance is not None:
            last_set = self._last_set.pop(id(instance), frozenset())
            if self._reset(instance, model_description, last_set - set(parameters), version):
                self.reused += 1
                self._keys[id(instance)] = key
                return instance
        instance = FmuInstance(name, self._unzipdir(version), model_description)
        self._keys[id(instance)] = key
        try:
            instance.instantiate(logging_on=logging_on)
        except BaseException:
            self._keys.pop(id(instance), None)
            instance.close()
            raise
        self.fresh += 1
        return instance

    def _reset(self, instance: FmuInstance, model_description: Any, restore: frozenset[str],
               version: FileVersion) -> bool:
        """Reset a kept instance and set ``restore`` back to their start values; False (the instance
        dropped, with a log line) if that fails."""
        variables = {v.name: v for v in model_description.modelVariables}
        try:
            instance.reset()
            items = []
            for variable_name in sorted(restore):
                value = start_value(variables[variable_name])
                if value is None:
                    raise SimulationError(f"FMU instance '{instance.name}': '{variable_name}' has no start value "
                                          "to set back after fmi2Reset")
                items.append((variables[variable_name], value))
            instance.set_values(items, None)
        except SimulationError as exc:
            FMU_LOGGER.warning("%s: not reused, a fresh instance takes its place: %s",
                               instance.name, str(exc).splitlines()[0])
            self._drop(instance, version)
            return False
        return True

    def release(self, instance: FmuInstance, reusable: bool, variables_set: Iterable[str] = (),
                free: bool = True) -> list[str]:
        """Give an instance back after its run.

        Args:
            reusable: the run ended cleanly (no FMU error, no interrupt); otherwise the instance is freed.
            variables_set: the variables (names) the run may have set on it
                (:meth:`~.config.RunConfig.variables_set`), set back to their start values by the next
                :meth:`acquire` unless that run sets them itself.
            free: False for an instance of an FMU file of which an instance returned fmi2Fatal: no
                FMI call is made to it, it stays allocated.

        Returns:
            problems (messages) of terminating or freeing it; never raises.
        """
        key = self._keys.pop(id(instance), None)
        version = key[0] if key is not None else None
        if not (self.reuse and reusable and free and key is not None and instance.state not in ("error", "fatal")):
            return self._drop(instance, version, free)
        problems = instance.end_run()
        if problems:
            return problems + self._drop(instance, version)
        previous = self._idle.pop(key, None)
        if previous is not None:  # two instances of the same key were in use at once: keep the later
            self._last_set.pop(id(previous), None)
            problems += previous.close()
        self._idle[key] = instance
        self._last_set[id(instance)] = frozenset(variables_set)
        return problems

    def close(self) -> list[str]:
        """Free every kept instance and remove the extracted files; never raises.

        Returns:
            problems (messages) of freeing the instances.
        """
        problems: list[str] = []
        for instance in list(self._idle.values()):
            problems += instance.close()
        self._idle.clear()
        self._last_set.clear()
        for folder, _unzipdir in self._extractions.values():
            folder.remove()
        self._extractions.clear()
        for folder in self._abandoned:
            folder.remove()
        self._abandoned.clear()
        return problems

    # -- internals ----------------------------------------------------------------------------

    def _unzipdir(self, version: FileVersion) -> str:
        """The extraction folder of an FMU file version, extracted now if it is not yet."""
        if version not in self._extractions:
            folder, unzipdirs = extract_fmus([version[0]])
            self._extractions[version] = (folder, unzipdirs[version[0]])
        return self._extractions[version][1]

    def _drop(self, instance: FmuInstance, version: FileVersion | None, free: bool = True) -> list[str]:
        """Free an instance for good (``free=False``: leave it allocated, no FMI call); after it
        returned fmi2Fatal, also leave every kept instance of its FMU file allocated and stop using
        that file's extraction."""
        if instance.state != "fatal":
            return instance.close(free=free)
        problems = instance.close(free=False)
        if version is not None:
            for key in [key for key in self._idle if key[0] == version]:
                kept = self._idle.pop(key)
                self._last_set.pop(id(kept), None)
                problems += kept.close(free=False)
            if version in self._extractions:
                self._abandoned.append(self._extractions.pop(version)[0])
        return problems
