"""Temporary folders of runs: private to the user, and removed by the next run when a kill left them.

Every temporary folder a run needs outside its output folder (the extraction of its FMUs, the FMU
files a study run receives) is a :class:`ScratchFolder` in ``<TMPDIR>/antislip-<uid>/``, a folder
that only this user may enter: it is created with mode 0700 and checked at each use (a link, a
folder of another user, or one that others may read, write or enter is refused), so no other user
can put a file where a run reads its FMUs.

While a scratch folder is in use its process holds an exclusive ``flock`` on it, which the kernel
releases when the process ends, however it ends. Each new scratch folder first removes those whose
lock is free: what a killed process left behind is removed by the next run of the same user.
A folder gets its lock under a name the clean-up never takes (``new-*``) and its final name only
once locked, so a folder being created is never taken for a left-over.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import stat
import tempfile
from pathlib import Path

from ..errors import TemporaryFolderError

__all__ = ["ScratchFolder", "private_root", "remove_abandoned"]

_CREATING = "new-"  # prefix of a folder between its creation and its lock


def private_root() -> Path:
    """``<TMPDIR>/antislip-<uid>``, created with mode 0700 when missing.

    Raises:
        TemporaryFolderError: it exists but is not a folder of this user that only this user may
            enter (a link, another owner, access for group or others).
    """
    uid = os.geteuid()
    root = Path(tempfile.gettempdir()) / f"antislip-{uid}"
    try:
        root.mkdir(mode=0o700)
    except FileExistsError:
        pass
    except OSError as exc:
        raise TemporaryFolderError(f"{root}: cannot create the private temporary folder ({exc.strerror}); "
                                   "set TMPDIR to a folder this user may write") from None
    info = os.lstat(root)
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != uid or info.st_mode & 0o077:
        kind = "a link" if stat.S_ISLNK(info.st_mode) else "a folder" if stat.S_ISDIR(info.st_mode) else "a file"
        raise TemporaryFolderError(
            f"{root}: the private temporary folder is {kind} of uid {info.st_uid} with mode "
            f"{stat.S_IMODE(info.st_mode):04o}; allowed: a folder of this user (uid {uid}) with mode 0700. "
            "Remove it, or set TMPDIR to another folder")
    return root


class ScratchFolder:
    """A new, empty, private temporary folder held by this process until :meth:`remove` (or the end
    of a ``with`` block); see the module docstring.

    Attributes:
        path: the folder, ``<TMPDIR>/antislip-<uid>/<kind>-<random>``.

    Raises:
        TemporaryFolderError: the private root cannot be used (:func:`private_root`).
    """

    def __init__(self, kind: str):
        root = private_root()
        remove_abandoned(root)
        creating = Path(tempfile.mkdtemp(prefix=_CREATING, dir=root))
        self._lock: int | None = os.open(creating, os.O_RDONLY | os.O_DIRECTORY)
        fcntl.flock(self._lock, fcntl.LOCK_EX)
        self.path = root / f"{kind}-{creating.name[len(_CREATING):]}"
        os.rename(creating, self.path)

    def __enter__(self) -> Path:
        return self.path

    def __exit__(self, *exc_info) -> None:
        self.remove()

    def remove(self) -> None:
        """Remove the folder with everything in it and release it (again: nothing)."""
        if self._lock is None:
            return
        shutil.rmtree(self.path, ignore_errors=True)
        os.close(self._lock)
        self._lock = None


def remove_abandoned(root: Path) -> list[Path]:
    """Remove the scratch folders in ``root`` that no process holds (left by killed processes).

    Returns:
        the removed folders.
    """
    removed = []
    for entry in os.scandir(root):
        if entry.name.startswith(_CREATING) or not entry.is_dir(follow_symlinks=False):
            continue
        try:
            handle = os.open(entry.path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
        except OSError:  # removed meanwhile by another run's clean-up
            continue
        try:
            with contextlib.suppress(BlockingIOError):
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                shutil.rmtree(entry.path, ignore_errors=True)
                removed.append(Path(entry.path))
        finally:
            os.close(handle)
    return removed
