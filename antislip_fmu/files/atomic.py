"""Files written atomically: a temporary file beside the target, renamed onto it when complete.

A file with the target name is therefore always complete: a run, a build or a study that fails or is
killed half-way leaves either the old file or none, never a half-written one.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from typing import IO, Any, Iterator

__all__ = ["atomic_write", "temporary_beside", "process_umask"]


def process_umask() -> int:
    """The process's file-mode creation mask (read without changing it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def temporary_beside(path: str | os.PathLike) -> tuple[int, str]:
    """A new temporary file in the folder of ``path``, to be renamed to it when complete:
    ``(file descriptor, its path)``, with the permissions ``open()`` would give a new file (mkstemp
    makes 0600)."""
    path = os.fspath(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp",
                               dir=os.path.dirname(os.path.abspath(path)))
    os.chmod(tmp, 0o666 & ~process_umask())
    return fd, tmp


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **open_kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; on success rename it to ``path`` (``os.replace``).

    If the block raises, the temporary file is removed and ``path`` is left untouched, so a file
    with the target name is never half-written.
    """
    fd, tmp = temporary_beside(path)
    try:
        with os.fdopen(fd, mode, **open_kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise
