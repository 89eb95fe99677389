"""What a study's worker keeps from one run to the next: the FMU files, their loaded instances and
the physical limits.

A run of a study pays a fixed cost besides its stepping loop: writing the FMUs it receives,
extracting and loading them, and the metrics' physical traction limit, a simulation of its own that
runs differing only in the controller would repeat. A :class:`WorkerSession` does each of these
once per worker:

* the FMUs of a :class:`~.task.FmuPayload` are checked against their SHA-256 and written once, into
  a private temporary folder the session holds (:class:`~antislip_fmu.files.scratch.ScratchFolder`;
  a killed worker's folder is removed by the next run);
* their instances live in an :class:`~antislip_fmu.cosim.instances.InstanceStore`: extracted and
  loaded once, reset (``fmi2Reset``) between runs, dropped after a failed run;
* the limits live in a :class:`~antislip_fmu.pair.truth.PhysicalLimits`, by their exact inputs.

Each thread has its own session (:func:`worker_session`): a local worker process has one, a Dask
worker one per thread. A payload with other FMUs (another study on the same Dask worker) replaces
the session's files and instances. The files are written again when they are gone (a test's
temporary folder removed) or when the payload's bytes differ from those written.
"""

from __future__ import annotations

import multiprocessing.util
import os
import threading

from ..cosim.instances import InstanceStore
from ..files.scratch import ScratchFolder
from ..pair.truth import PhysicalLimits

__all__ = ["WorkerSession", "worker_session"]

_LOCAL = threading.local()


class WorkerSession:
    """The FMU files, instances and limits one worker thread reuses across runs (module docstring).

    Attributes:
        instances: the reused FMU instances.
        limits: the physical limits computed so far.
    """

    def __init__(self) -> None:
        self.instances = InstanceStore(reuse=True)
        self.limits = PhysicalLimits()
        self._folder: ScratchFolder | None = None
        self._written: dict[str, tuple] | None = None  # the payload's files as written: name -> entry
        self._paths: dict[str, str] = {}

    def fmu_paths(self, payload) -> dict[str, str]:
        """Instance name -> path of the payload's FMUs (a :class:`~.task.FmuPayload`), written on
        first use; the files and instances of a payload used before with other FMUs are dropped.

        Raises:
            ValueError: an FMU's bytes do not match its SHA-256 (nothing of it is written).
            TemporaryFolderError: the private temporary folder cannot be used.
        """
        if not self._holds(payload):
            self.close()
            folder = ScratchFolder("study-fmus")
            try:
                self._paths = payload.write(folder.path)  # checks every FMU against its SHA-256
            except BaseException:
                folder.remove()
                raise
            self._folder, self._written = folder, dict(payload.files)
        return dict(self._paths)

    def _holds(self, payload) -> bool:
        """True if the files written are the payload's: the same names, digests and bytes (those were
        checked against their SHA-256 when written), and still there."""
        written = self._written
        return (written is not None and written.keys() == payload.files.keys()
                and all(written[name] == entry for name, entry in payload.files.items())
                and all(os.path.isfile(path) for path in self._paths.values()))

    def close(self) -> None:
        """Free the instances and remove the FMU files (the limits stay)."""
        self.instances.close()
        self.instances = InstanceStore(reuse=True)
        if self._folder is not None:
            self._folder.remove()
        self._folder, self._written, self._paths = None, None, {}


def worker_session() -> WorkerSession:
    """This thread's :class:`WorkerSession`, made on first use; closed when the process ends
    normally (a local worker when its pool shuts down; a killed worker's files are removed by the
    next run)."""
    session = getattr(_LOCAL, "session", None)
    if session is None:
        session = _LOCAL.session = WorkerSession()
        multiprocessing.util.Finalize(None, session.close, exitpriority=10)
    return session
