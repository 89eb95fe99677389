"""One run of a study, as a worker executes it: scenario document and FMU bytes in, outcome out.

Nothing here reads the driver's files: the FMUs travel as bytes (:class:`FmuPayload`) and are
written once per worker machine into a local cache keyed by their SHA-256, and the scenario travels
as a document. So a worker needs only this package installed, no shared file system. The run itself
is exactly what ``antislip run`` does: :func:`~antislip_fmu.scenario.load_scenario`,
:func:`~antislip_fmu.runner.run_scenario`, :func:`~antislip_fmu.metrics.compute_metrics`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from .. import __version__

#: Status of a run that gave metrics, and of one that did not.
OK, FAILED = "ok", "failed"


@dataclass(frozen=True)
class FmuPayload:
    """The study's FMUs as bytes: instance name -> (file name, content)."""

    files: dict

    @classmethod
    def from_paths(cls, paths: dict) -> "FmuPayload":
        """Read the FMU files (instance name -> path) on the driver."""
        return cls({name: (Path(path).name, Path(path).read_bytes()) for name, path in paths.items()})

    def materialize(self, cache_dir: str | os.PathLike | None = None) -> dict[str, str]:
        """Write the FMUs into ``cache_dir/<sha256>/<file name>`` (default: a folder in the system's
        temporary directory) unless there already; returns instance name -> local path."""
        root = Path(cache_dir) if cache_dir is not None else Path(tempfile.gettempdir()) / "antislip-fmu-cache"
        paths = {}
        for name, (file_name, content) in self.files.items():
            target = root / hashlib.sha256(content).hexdigest() / file_name
            if not target.is_file() or target.stat().st_size != len(content):
                target.parent.mkdir(parents=True, exist_ok=True)
                handle, temporary = tempfile.mkstemp(dir=target.parent, suffix=".part")
                with os.fdopen(handle, "wb") as stream:
                    stream.write(content)
                os.replace(temporary, target)  # atomic: concurrent workers never see half a file
            paths[name] = str(target)
        return paths


@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run.

    Attributes:
        run_id: the run's id in the study.
        document: the run's scenario document (base scenario with the run's values, no ``[fmus]``).
        name: default scenario name (when the document has none).
        keep_result: also return the run's ``result.csv`` and ``metrics.json`` as bytes.
    """

    run_id: str
    document: dict
    name: str
    keep_result: bool = False


@dataclass
class RunOutcome:
    """What comes back from one run.

    Attributes:
        status: :data:`OK` or :data:`FAILED`.
        error: one-line message of a failed run ("" when ok).
        wall_time: wall-clock time of the run on its worker, loading to metrics [s].
        metrics: the metrics of :func:`~antislip_fmu.metrics.compute_metrics` (empty when failed).
        files: file name -> bytes of the kept result files (empty unless requested).
    """

    run_id: str
    status: str
    error: str = ""
    wall_time: float = 0.0
    metrics: dict | None = None
    files: dict | None = None


def execute_run(task: RunTask, payload: FmuPayload) -> RunOutcome:
    """Run one study run on this worker; any failure becomes a failed outcome with its message."""
    from ..cosim import ConfigurationError, SimulationError
    from ..runner import run_metrics, run_scenario
    from ..scenario import ScenarioError, load_scenario
    from .expand import scenario_message

    start = time.perf_counter()
    files: dict = {}
    try:
        document = dict(task.document, fmus=payload.materialize())
        scenario = load_scenario(document, name=task.name)
        try:
            result = run_scenario(scenario)
        except SimulationError as exc:
            if task.keep_result and exc.result is not None and len(exc.result):
                files = _result_files(exc.result)
            raise
        metrics = run_metrics(result)
        if task.keep_result:
            files = _result_files(result, metrics)
        return RunOutcome(task.run_id, OK, "", time.perf_counter() - start, metrics, files)
    except ScenarioError as exc:
        message = f"invalid scenario: {scenario_message(exc)}"
    except SimulationError as exc:
        message = f"simulation failed: {exc}"
    except ConfigurationError as exc:
        message = f"invalid configuration: {exc}"
    except Exception as exc:  # an unexpected fault of one run must not end the study
        where = traceback.extract_tb(exc.__traceback__)[-1]
        message = f"{type(exc).__name__}: {exc} (at {Path(where.filename).name}:{where.lineno})"
    return RunOutcome(task.run_id, FAILED, " ".join(message.split()), time.perf_counter() - start, {}, files)


def _result_files(result, metrics=None) -> dict[str, bytes]:
    """The files ``antislip run`` writes for a result (no figures), as bytes; ``metrics``: the
    result's metrics if computed already."""
    from ..runner import write_run

    with tempfile.TemporaryDirectory(prefix="antislip-run-") as folder:
        return {path.name: path.read_bytes() for path in write_run(result, folder, figures=False, metrics=metrics)}


def worker_version() -> str:
    """The version of this package where the function runs (checked on each Dask worker)."""
    return __version__
