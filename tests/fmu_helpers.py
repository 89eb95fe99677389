"""Small helpers for driving FMUs through FMPy in tests (instantiate with a capturing logger)."""

from __future__ import annotations

import shutil
import sys
from contextlib import contextmanager

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, \
    fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi2 import calloc, free


#: The ``fmpy`` command of this interpreter.
FMPY = [sys.executable, "-m", "fmpy"]



class LoggedFMU:
    """An instantiated FMU2Slave whose log messages are collected in ``messages``."""

    def __init__(self, path, instance_name="instance", unzipdir=None):
        self.model_description = read_model_description(path)
        self._owns_unzipdir = unzipdir is None  # unpacked here: removed again by free()
        self.unzipdir = unzipdir or extract(path)
        self.vr = {v.name: v.valueReference for v in self.model_description.modelVariables}
        self.messages: list[str] = []
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = callbacks
        self.fmu = FMU2Slave(guid=self.model_description.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.model_description.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(callbacks=callbacks, loggingOn=True)

    def _log(self, env, instance, status, category, message):
        self.messages.append(message.decode("utf-8", "replace"))

    def initialize(self, start_values=None):
        """setupExperiment, set start values by name (typed), enter and exit initialisation mode."""
        self.fmu.setupExperiment(startTime=0.0)
        for name, value in (start_values or {}).items():
            self.set(name, value)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, name, value):
        """Set one variable by name with the setter of its Python type."""
        vr = [self.vr[name]]
        if isinstance(value, bool):
            self.fmu.setBoolean(vr, [value])
        elif isinstance(value, int):
            self.fmu.setInteger(vr, [value])
        elif isinstance(value, str):
            self.fmu.setString(vr, [value])
        else:
            self.fmu.setReal(vr, [float(value)])

    def get(self, *names):
        """Real values of the named variables."""
        return self.fmu.getReal([self.vr[n] for n in names])

    def free(self):
        self.fmu.freeInstance()
        if self._owns_unzipdir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)


@contextmanager
def logged_fmu(path, instance_name="instance", unzipdir=None):
    """Context manager around :class:`LoggedFMU` that always frees the instance."""
    fmu = LoggedFMU(path, instance_name, unzipdir)
    try:
        yield fmu
    finally:
        fmu.free()
