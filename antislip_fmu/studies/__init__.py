"""Parameter studies: sweeps and Monte Carlo over scenario fields, run in parallel locally or on Dask.

A study file names a base scenario and the fields to vary (:mod:`.study`); its runs are planned
deterministically (:mod:`.expand`), executed by worker processes or a Dask cluster
(:mod:`.executors`, one run = :mod:`.task`), recorded in an append-only, resumable table
(:mod:`.table`) and summarised in Markdown tables (:mod:`.pivot`) and figures (:mod:`.figures`), both
reading the table's flat records (:mod:`.records`); :mod:`.sweep` ties them together::

    from . import run_study
    report = run_study("scenarios/studies/modes_surfaces_masses.toml", "out/study", workers=2)
"""

from .study import Study, StudyError, load_study
from .sweep import StudyReport, run_study

__all__ = ["Study", "StudyError", "StudyReport", "load_study", "run_study"]
