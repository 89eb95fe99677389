"""The output folder of a run: checked and claimed before the run, replaced as a whole after it.

* :func:`claimed_output_folder` checks that the folder can be created and written and takes an
  exclusive lock on it (``fcntl.flock`` on ``.<name>.lock`` beside it, released when the process
  ends, however it ends), so a second ``antislip run`` or ``antislip sweep`` into the same folder
  is refused at once with a clear message instead of mixing its files with the first one's.
* :func:`work_folder` is the claimed folder's own temporary space, ``.<name>.work`` beside it:
  the claim empties it (what is in it was left by a holder that was killed) and removes it at the
  end, so the temporary files of a killed run are gone at the next run into the same folder.
* :func:`replaced_folder` gives a fresh, empty folder in the work folder; when the block succeeds
  it takes the target's place (the previous folder, if any, is moved aside and removed), so the
  folder always holds the files of exactly one run. If the block fails, the fresh folder is
  removed and the previous results are left as they were.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from ..errors import OutputFolderError
from .atomic import process_umask

__all__ = ["claimed_output_folder", "folder_problem", "replaced_folder", "work_folder"]

_HELD: dict[Path, int] = {}  # folders this process has claimed -> depth of nested claims


def folder_problem(folder: str | os.PathLike) -> str | None:
    """Why ``folder`` cannot be used as a folder, or None when it is one or can be created.

    Returns:
        ``"is a file, not a folder"`` (anything that exists and is not a folder, a broken link too),
        ``"cannot be created: <part> is a file, not a folder"`` (a part of its path), or None.
        Permissions are not looked at: whoever writes into the folder finds those.
    """
    folder = Path(folder).absolute()
    for part in (folder, *folder.parents):
        if part.is_dir():
            return None
        if part.exists() or part.is_symlink():
            return "is a file, not a folder" if part == folder else f"cannot be created: {part} is a file, not a folder"
    return None


@contextlib.contextmanager
def claimed_output_folder(folder: str | os.PathLike) -> Iterator[Path]:
    """Check ``folder`` can hold a run's results and lock it for this process.

    Raises:
        OutputFolderError: it is a file, it cannot be created or written, or another run or sweep
            holds it.
    """
    folder = Path(folder).absolute()
    if folder in _HELD:  # nested claim by the same process (the CLI, then write_run)
        _HELD[folder] += 1
        try:
            yield folder
        finally:
            _HELD[folder] -= 1
        return
    problem = folder_problem(folder)
    if problem is not None:
        raise OutputFolderError(f"{folder}: the output folder {problem}; give a folder (-o DIR)")
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFolderError(f"{folder}: cannot create the output folder's parent ({exc.strerror})") from None
    if not os.access(folder.parent, os.W_OK | os.X_OK) or (folder.exists() and not os.access(folder, os.W_OK)):
        raise OutputFolderError(f"{folder}: the output folder cannot be written (permission denied)")
    lock_path = folder.parent / f".{folder.name}.lock"
    try:
        handle = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise OutputFolderError(f"{folder}: cannot create the lock file {lock_path.name} ({exc.strerror})") from None
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(handle)
        raise OutputFolderError(f"{folder}: another antislip run or sweep is writing into this output folder; "
                                "wait for it or choose another folder (-o DIR)") from None
    _HELD[folder] = 1
    work = _work_path(folder)
    try:
        _remove(work)  # left by a holder that was killed
        work.mkdir()
        yield folder
    finally:
        del _HELD[folder]
        _remove(work)
        fcntl.flock(handle, fcntl.LOCK_UN)
        os.close(handle)


def work_folder(folder: str | os.PathLike) -> Path:
    """The temporary space of an output folder this process has claimed (``.<name>.work`` beside it,
    on the same file system, so its files can be moved into the folder).

    Raises:
        ValueError: the folder is not claimed by this process (programming error).
    """
    folder = Path(folder).absolute()
    if folder not in _HELD:
        raise ValueError(f"{folder} is not claimed by this process (claimed_output_folder)")
    return _work_path(folder)


def _work_path(folder: Path) -> Path:
    return folder.parent / f".{folder.name}.work"


def _remove(path: Path) -> None:
    """Remove a folder with its contents, or a file or link, if there."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


@contextlib.contextmanager
def replaced_folder(folder: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh empty folder in ``folder``'s work folder; on success it replaces ``folder`` as a
    whole.

    Raises:
        OutputFolderError: ``folder`` is a file or its parent cannot be written, or the results
            cannot be stored (a full disk): then the fresh folder is removed.
    """
    folder = Path(folder).absolute()
    with claimed_output_folder(folder):
        work = work_folder(folder)
        fresh = Path(tempfile.mkdtemp(prefix="new-", dir=work))
        try:
            yield fresh
            fresh.chmod(0o777 & ~process_umask())
            old = None
            if folder.exists():
                old = Path(tempfile.mkdtemp(prefix="old-", dir=work))
                os.replace(folder, old / folder.name)
            os.replace(fresh, folder)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        except OSError as exc:  # a full disk, a quota: nothing of this run is kept
            shutil.rmtree(fresh, ignore_errors=True)
            raise OutputFolderError(f"{folder}: cannot store the results ({exc.strerror or exc}); nothing was "
                                    f"written") from None
        except BaseException:
            shutil.rmtree(fresh, ignore_errors=True)
            raise
