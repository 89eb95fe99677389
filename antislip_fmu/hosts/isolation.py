"""Run a command on this machine as if it had no Python installed.

An FMU that carries its runtime must start where no Python exists. To try that here, the command
runs in a private mount namespace (``unshare -m``, which needs root) in which every Python
installation of this machine is covered: an empty read-only tmpfs over each interpreter's folders
(a pyenv root, a virtual environment, the ``lib/pythonX.Y`` standard libraries of ``/usr`` and
``/usr/local``) and ``/dev/null`` bound over each interpreter executable and libpython file. The
command then starts from ``env -i`` with only ``PATH=/usr/bin:/bin`` (and ``HOME`` if given). The
rest of the machine, and the command's own files, stay as they are; nothing outside the namespace
changes.
"""

from __future__ import annotations

import glob
import os
import shutil
import sys
from pathlib import Path

from ..errors import AntislipError

#: Prefixes shared with the rest of the system: only their Python parts are covered, never the whole.
SYSTEM_PREFIXES = ("/", "/usr", "/usr/local")
#: Where interpreter executables and shared libpythons are looked for.
EXECUTABLE_GLOBS = ("/usr/bin/python*", "/usr/local/bin/python*", "/bin/python*")
LIBRARY_GLOBS = ("/usr/lib/libpython*", "/usr/lib/x86_64-linux-gnu/libpython*", "/lib/x86_64-linux-gnu/libpython*",
                 "/usr/local/lib/libpython*", "/lib/libpython*")
STDLIB_GLOBS = ("/usr/lib/python[0-9]*", "/usr/local/lib/python[0-9]*", "/usr/lib64/python[0-9]*")

#: The shell script run inside the namespace: cover each folder given before ``--`` with a tmpfs
#: and each file after it with /dev/null, then run the rest from a bare environment. Any failing
#: mount stops it with an error (set -e), so the command never runs with Python half hidden.
HIDING_SCRIPT = r'''
set -e
home=$1; shift
while [ "$1" != "--" ]; do mount -t tmpfs -o ro,size=4k,mode=0555 antislip-no-python "$1"; shift; done
shift
while [ "$1" != "--" ]; do mount --bind /dev/null "$1"; shift; done
shift
if [ -n "$home" ]; then exec env -i PATH=/usr/bin:/bin HOME="$home" "$@"; fi
exec env -i PATH=/usr/bin:/bin "$@"
'''


class NamespaceUnavailable(AntislipError):
    """A private mount namespace cannot be made here (not root, or no ``unshare``)."""


def python_installations(also_hide: tuple[str | os.PathLike, ...] = ()) -> tuple[list[str], list[str]]:
    """(folders, files) that make up the Python installations of this machine: every pyenv root,
    this interpreter's prefixes and virtual environment, the system standard libraries, interpreter
    executables and shared libpythons, and the folders ``also_hide`` (only those that exist)."""
    folders = {os.path.realpath(f) for f in also_hide}
    pyenv = os.environ.get("PYENV_ROOT") or str(Path.home() / ".pyenv")
    for prefix in (pyenv, sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix,
                   os.environ.get("VIRTUAL_ENV", "")):
        if not prefix:
            continue
        if os.path.realpath(prefix) in SYSTEM_PREFIXES:
            folders.update(glob.glob(os.path.join(prefix, "lib", "python[0-9]*")))
        else:
            folders.add(os.path.realpath(prefix))
    for pattern in STDLIB_GLOBS:
        folders.update(os.path.realpath(p) for p in glob.glob(pattern))
    folders = {f for f in folders if os.path.isdir(f)}
    # a folder inside another covered one needs no mount of its own (and could no longer be reached)
    folders = sorted(f for f in folders if not any(f != g and f.startswith(g + "/") for g in folders))
    files = set()
    for pattern in EXECUTABLE_GLOBS + LIBRARY_GLOBS:
        files.update(os.path.realpath(p) for p in glob.glob(pattern) if os.path.isfile(p))
    files = sorted(f for f in files if not any(f.startswith(g + "/") for g in folders))
    return folders, files


def require_namespace() -> str:
    """The ``unshare`` program, when a private mount namespace can be made here.

    Raises:
        NamespaceUnavailable: not root, or ``unshare`` (util-linux) is missing.
    """
    unshare = shutil.which("unshare")
    if unshare is None:
        raise NamespaceUnavailable("hiding Python needs unshare (util-linux), which is not installed")
    if os.geteuid() != 0:
        raise NamespaceUnavailable("hiding Python needs a private mount namespace, which only root can make here")
    return unshare


def without_python(command: list[str], home: str | os.PathLike | None = None,
                   also_hide: tuple[str | os.PathLike, ...] = ()) -> list[str]:
    """``command`` wrapped to run with every Python installation of this machine hidden, from a
    bare environment (``PATH=/usr/bin:/bin``, and ``HOME`` when given).

    Args:
        command: the program and its arguments. Its own files must lie outside the covered folders
            (copy them to a temporary folder first: a program shipped inside a virtual environment
            is covered with it).
        home: ``HOME`` of the command, if any.
        also_hide: more folders to cover (other virtual environments), where they exist.

    Raises:
        NamespaceUnavailable: see :func:`require_namespace`.
    """
    unshare = require_namespace()
    folders, files = python_installations(also_hide)
    return [unshare, "--mount", "--propagation", "private", "sh", "-c", HIDING_SCRIPT, "hide-python",
            str(home or ""), *folders, "--", *files, "--", *command]
