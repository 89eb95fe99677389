"""What an FMU archive may hold before the master reads or unpacks it.

An FMU is a zip file from somewhere else: it is checked before anything of it is used, and a
broken or hostile one is refused with one line naming the file, the member and what is wrong
(:class:`~antislip_fmu.errors.ConfigurationError`, so the command exits with 2):

* it must be a readable zip archive with a ``modelDescription.xml``;
* every member name must be a relative POSIX path inside the archive: no leading ``/``, no drive
  letter, no backslash, no ``..`` component (FMI 2.0 requires forward slashes);
* every member must be a regular file or a folder: no symbolic link or other special file;
* at most :data:`MAX_MEMBERS` members and :data:`MAX_UNPACKED_BYTES` unpacked (the sizes the
  archive declares, which the zip reader holds each member to), so an archive that unpacks to
  gigabytes (a "zip bomb") is refused before anything is written;
* unpacking (:func:`extract`) reads every member through its checksum: a corrupt member is
  refused, and what was unpacked of it is removed by the caller with its folder.
"""

from __future__ import annotations

import os
import re
import shutil
import stat
import zipfile
import zlib
from pathlib import Path

from ..errors import ConfigurationError

__all__ = ["MAX_MEMBERS", "MAX_UNPACKED_BYTES", "check_archive", "extract"]

#: Most members an FMU archive may have (this project's FMUs have about 90).
MAX_MEMBERS = 10_000
#: Most bytes an FMU archive may unpack to (this project's FMUs unpack to about 9 MiB).
MAX_UNPACKED_BYTES = 512 * 2**20
#: A drive letter (``C:``) at the start of a member name.
_DRIVE = re.compile(r"^[A-Za-z]:")


def _member_problem(info: zipfile.ZipInfo) -> str | None:
    """Why a member must not be unpacked, or None."""
    name = info.filename
    if "\\" in name:
        return "has a backslash (FMI requires forward slashes)"
    if name.startswith("/") or _DRIVE.match(name):
        return "is an absolute path"
    if ".." in name.split("/"):
        return "leads out of the archive ('..')"
    kind = stat.S_IFMT(info.external_attr >> 16)
    if kind and kind not in (stat.S_IFREG, stat.S_IFDIR):
        return "is a symbolic link" if kind == stat.S_IFLNK else "is not a regular file"
    return None


def check_archive(path: str | os.PathLike) -> list[zipfile.ZipInfo]:
    """The members of the FMU archive at ``path``, checked as the module docstring says.

    Raises:
        ConfigurationError: the file is not a readable zip archive, has no ``modelDescription.xml``,
            has a member that is not allowed, or unpacks to too many members or bytes.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
        raise ConfigurationError(f"{path}: not a readable FMU archive (zip): {exc}") from None
    if len(members) > MAX_MEMBERS:
        raise ConfigurationError(f"{path}: {len(members)} members in the archive; at most {MAX_MEMBERS} are allowed")
    for info in members:
        problem = _member_problem(info)
        if problem:
            raise ConfigurationError(f"{path}: archive member {info.filename!r} {problem}: refused")
    unpacked = sum(info.file_size for info in members)
    if unpacked > MAX_UNPACKED_BYTES:
        raise ConfigurationError(f"{path}: the archive unpacks to {unpacked / 2**20:.0f} MiB; at most "
                                 f"{MAX_UNPACKED_BYTES // 2**20} MiB are allowed")
    if not any(info.filename == "modelDescription.xml" for info in members):
        raise ConfigurationError(f"{path}: no modelDescription.xml in the archive: not an FMU")
    return members


def extract(path: str | os.PathLike, target: str | os.PathLike) -> Path:
    """Unpack the FMU archive at ``path`` (checked with :func:`check_archive`) into the new folder
    ``target``; return it. Each member is read through its checksum.

    Raises:
        ConfigurationError: the archive is not allowed, or a member is corrupt (what was unpacked
            stays in ``target``: remove the folder).
    """
    members = check_archive(path)
    target = Path(target)
    target.mkdir(parents=True)
    with zipfile.ZipFile(path) as archive:
        for info in members:
            destination = target.joinpath(*info.filename.split("/"))
            if info.is_dir():
                destination.mkdir(parents=True, exist_ok=True)
                continue
            destination.parent.mkdir(parents=True, exist_ok=True)
            try:
                with archive.open(info) as source, open(destination, "wb") as sink:
                    shutil.copyfileobj(source, sink)
            except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as exc:
                raise ConfigurationError(f"{path}: archive member {info.filename!r} is corrupt: {exc}") from None
    return target
