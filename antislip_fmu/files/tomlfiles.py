"""Reading the project's TOML files (scenarios, studies) with one clear error for each way it fails, and
single TOML values written on a command line."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any


def read_toml(path: Path, error: type[Exception], kind: str) -> dict[str, Any]:
    """The parsed TOML document at ``path``.

    Args:
        path: the file.
        error: the exception class to raise (its message starts with the file's path).
        kind: what the file should be (``"scenario"``, ``"study"``), for the messages.

    Raises:
        error: the file is missing, unreadable, not TOML, or nested too deeply to parse.
    """
    label = str(path)
    if not path.is_file():
        raise error(f"{label}: no such {kind} file")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{label}: cannot read the file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{label}: not valid TOML ({exc})") from None
    except RecursionError:
        raise error(f"{label}: nested too deeply to be a {kind} file") from None


def parse_toml_value(text: str) -> Any:
    """A value written as in a TOML file (``0.09``, ``true``, ``"ice"``, ``[0.1, 0.2]``); text that is not
    one TOML value is the string itself, so a bare word (``traction``) is a string."""
    try:
        document = tomllib.loads(f"value = {text}")
    except tomllib.TOMLDecodeError:
        return text
    return document["value"] if len(document) == 1 else text
