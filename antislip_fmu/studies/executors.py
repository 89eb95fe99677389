"""Where a study's runs execute: a local pool of worker processes, or a Dask distributed cluster.

Both take :class:`~.task.RunTask` objects and the :class:`~.task.FmuPayload`, and yield one
:class:`~.task.RunOutcome` per task as the runs finish (in completion order). Each run executes in
a worker process, never in the driver: FMUs loaded into one process share one Python interpreter
and its lock, and a crashing FMU takes only its worker down.

A worker that dies (a crash, a kill, a lost machine) does not end the study. Locally, the runs that
were in flight are run again, one at a time, so that the run that kills its worker is known; it is
recorded as lost, the others complete. On Dask the scheduler reruns the tasks of a lost worker by
itself and gives up on a task after its ``allowed-failures`` (``KilledWorker``); that run is
recorded as lost. A run is lost (:data:`~.task.LOST`, run again when the study resumes) whenever
its outcome did not come back from the executor; a run that reports its own failure is failed.

The local workers end with the driver: each watches the driver process and ends itself the moment
the driver has ended, however it ended (a killed driver takes its workers down).
"""

from __future__ import annotations

import collections
import multiprocessing
import os
import select
import signal
import threading
import time
import uuid
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Iterable, Iterator, Protocol

from .study import StudyError
from .task import LOST, FmuPayload, RunOutcome, RunTask, execute_run, worker_version

#: What a worker runs for one task (replaceable for tests).
TaskFunction = Callable[[RunTask, FmuPayload], RunOutcome]

#: Seconds the idle workers of a finished study get to end by themselves before they are terminated.
_GRACE = 10.0

#: Hint printed when the optional dependencies of studies are missing.
INSTALL_HINT = "pip install 'antislip-fmu[studies]'"


class Executor(Protocol):
    """Where a study's runs execute: :class:`LocalPool`, :class:`DaskCluster`, or any class with
    these methods. It is a context manager, entered before the first run and left after the last."""

    def __enter__(self) -> "Executor": ...

    def __exit__(self, *exc_info) -> None: ...

    def describe(self) -> str:
        """What it is, for the line ``N of M runs to do on a ...``."""

    def run(self, tasks: Iterable[RunTask], payload: FmuPayload) -> Iterator[RunOutcome]:
        """Yield one outcome per task as the runs finish; one whose outcome cannot come back is
        :data:`~.task.LOST`."""


def _hold(value):
    """The task that holds the study's FMUs on the cluster (returns its argument)."""
    return value


def _start_worker(driver: int) -> None:
    """Worker initializer: Ctrl-C is the driver's to handle (it stops the workers), and the worker
    ends itself once the driver process (pid ``driver``) has ended."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_end_with, args=(driver,), name="antislip-driver-watch", daemon=True).start()


def _end_with(driver: int) -> None:
    """Wait until process ``driver`` has ended, then end this process at once.

    A worker's parent is the forkserver, which outlives the driver as long as a worker lives, and a
    worker waiting for its next task never sees the end of its queue (it holds the queue's other
    end itself), so the worker has to watch the driver. On Linux a pidfd wakes it when the driver
    ends (no pid reuse can fool it); elsewhere it checks the pid every 0.2 s.
    """
    try:
        handle = os.pidfd_open(driver)
    except ProcessLookupError:  # ended before the worker started
        os._exit(1)
    except (AttributeError, OSError):
        handle = None
    if handle is not None:
        select.select([handle], [], [])
    else:
        while _alive(driver):
            time.sleep(0.2)
    os._exit(1)  # no clean-up: the run in flight has no driver to report to


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, as another user's process
        pass
    return True


def _context():
    """forkserver where the platform has it (workers start from a clean, preloaded process and end
    without interpreter teardown), else spawn."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["antislip_fmu.running.runner", "antislip_fmu.studies.task"])
        return context
    return multiprocessing.get_context("spawn")


class LocalPool:
    """Runs on this machine in ``workers`` separate processes (see the module docstring).

    Use as a context manager; leaving it stops the workers (also on Ctrl-C).

    Raises:
        StudyError: ``workers`` < 1.
        TemporaryFolderError: the workers' private temporary folder cannot be used (checked here
            once, before any run, instead of failing every run).
    """

    def __init__(self, workers: int):
        from ..files.scratch import private_root

        if workers < 1:
            raise StudyError(f"--workers: must be >= 1, got {workers}")
        private_root()
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> "LocalPool":
        return self

    def __exit__(self, *exc_info) -> None:
        self._stop(graceful=exc_info[0] is None)

    def describe(self) -> str:
        """``"local pool of N worker processes"``."""
        return f"local pool of {self.workers} worker process{'es' if self.workers > 1 else ''}"

    def _start(self) -> ProcessPoolExecutor:
        self._stop()
        self._pool = ProcessPoolExecutor(self.workers, mp_context=_context(), initializer=_start_worker,
                                         initargs=(os.getpid(),))
        return self._pool

    def _stop(self, graceful: bool = False) -> None:
        """Stop the workers; ``graceful`` (the study ended without an exception): give the idle workers
        up to :data:`_GRACE` [s] to end by themselves, closing their sessions (the FMUs they kept,
        :mod:`~.session`), before the rest are terminated."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        processes = list(getattr(pool, "_processes", {}).values())  # no public way before Python 3.14
        pool.shutdown(wait=False, cancel_futures=True)
        if graceful:
            deadline = time.monotonic() + _GRACE
            for process in processes:
                process.join(max(0.0, deadline - time.monotonic()))
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(5)

    def run(self, tasks: Iterable[RunTask], payload: FmuPayload,
            function: TaskFunction = execute_run) -> Iterator[RunOutcome]:
        """Yield the outcome of every task as it finishes.

        Up to two runs per worker are in flight (one running, one queued, so no worker waits for
        the driver); after a worker died, the runs that were in flight run one at a time.
        """
        waiting = collections.deque(tasks)
        suspects: collections.deque[RunTask] = collections.deque()  # in flight when a worker died
        pool = self._start()
        in_flight: dict = {}
        while waiting or suspects or in_flight:
            isolating = bool(suspects)
            source, limit = (suspects, 1) if isolating else (waiting, 2 * self.workers)
            while source and len(in_flight) < limit:
                task = source.popleft()
                in_flight[pool.submit(function, task, payload)] = task
            done, _running = wait(in_flight, return_when=FIRST_COMPLETED)
            broken = False
            for future in done:
                task = in_flight.pop(future)
                try:
                    yield future.result()
                except BrokenProcessPool:
                    broken = True
                    if isolating:
                        yield RunOutcome(task.run_id, LOST, "the worker process died while running it "
                                                            "(it also died when run alone)")
                    else:
                        suspects.append(task)
                except Exception as exc:  # the outcome could not come back (e.g. not picklable)
                    yield RunOutcome(task.run_id, LOST, f"{type(exc).__name__}: {exc}")
            if broken:
                suspects.extend(in_flight.values())
                in_flight.clear()
                pool = self._start()


class DaskCluster:
    """Runs on a Dask distributed cluster at ``address`` (``tcp://host:8786``, or a scheduler file).

    The FMUs travel once, as the argument of one task that every run depends on (workers fetch its
    result from each other, and the scheduler recomputes it if every worker holding it is lost);
    each run is one task. The workers need this package installed, in the driver's version, and
    nothing else.

    Raises:
        StudyError: Dask is not installed, the scheduler cannot be reached, it has no workers, or a
            worker lacks this package or has another version.
    """

    def __init__(self, address: str, timeout: float = 30.0):
        try:
            from distributed import Client
        except ImportError:
            raise StudyError(f"--scheduler: needs Dask distributed ({INSTALL_HINT})") from None
        option = {"scheduler_file": address} if address.endswith(".json") else {"address": address}
        try:
            self.client = Client(**option, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise StudyError(f"--scheduler {address}: cannot connect to the Dask scheduler ({exc})") from None
        try:
            self.client.wait_for_workers(1, timeout=timeout)
            versions = self.client.run(worker_version)
        except Exception as exc:  # a timeout, or a worker that cannot import this package
            self.client.close()
            raise StudyError(f"--scheduler {address}: the cluster's workers cannot run studies "
                             f"({type(exc).__name__}: {exc}); install antislip-fmu on every worker") from None
        from .. import __version__

        wrong = {worker: version for worker, version in versions.items() if version != __version__}
        if wrong:
            self.client.close()
            raise StudyError(f"--scheduler {address}: workers run other versions of antislip-fmu "
                             f"({wrong}); this driver is {__version__}")
        self.address = address

    def __enter__(self) -> "DaskCluster":
        return self

    def __exit__(self, *exc_info) -> None:
        self.client.close()

    def describe(self) -> str:
        """``"Dask cluster at ADDRESS (N workers)"``."""
        return f"Dask cluster at {self.address} ({len(self.client.scheduler_info()['workers'])} workers)"

    def run(self, tasks: Iterable[RunTask], payload: FmuPayload,
            function: TaskFunction = execute_run) -> Iterator[RunOutcome]:
        """Submit every task, yield the outcomes as they finish; unfinished tasks are cancelled when
        the iteration stops early (Ctrl-C)."""
        from distributed import as_completed

        session = uuid.uuid4().hex[:8]  # keys never collide with an interrupted earlier session's
        # One task holds the FMUs; workers fetch them from each other once. Unlike scattered data,
        # a task can be recomputed, so the FMUs survive the loss of every worker that had them.
        shared = self.client.submit(_hold, payload, key=f"antislip-fmus-{session}", pure=False)
        futures = {self.client.submit(function, task, shared, key=f"antislip-run-{task.run_id}-{session}",
                                      pure=False): task for task in tasks}
        try:
            for future in as_completed(list(futures), loop=self.client.loop):
                task = futures.pop(future)
                try:
                    yield future.result()
                except Exception as exc:  # KilledWorker: the worker died on each try; a lost scheduler
                    yield RunOutcome(task.run_id, LOST, f"{type(exc).__name__}: {exc}")
                future.release()
        finally:
            self.client.cancel(list(futures))
            shared.release()
