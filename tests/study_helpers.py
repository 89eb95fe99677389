"""Task functions for study tests; a module of its own so that worker processes can import them."""

from __future__ import annotations

import os

from antislip_fmu.studies.task import execute_run


def die_on_run_0002(task, payload):
    """Like a run whose FMU crashes its process: run 0002 ends its worker at once, the others run."""
    if task.run_id == "0002":
        os._exit(3)
    return execute_run(task, payload)
