"""Field paths into a scenario document, and setting values in a copy of it before it is read.

A field path names one value of a scenario file by its tables and keys, as written in the file:
``plant.M`` (table ``[plant]``, key ``M``), ``controller.mode``, ``command.amplitude``,
``scenario.stop_time``, ``road[1].surface`` (the second ``[[road]]`` entry). Tables that the
scenario leaves out (``[plant]`` when it overrides nothing) are created; array entries must exist.
A study's runs (:mod:`antislip_fmu.studies.expand`) and ``antislip run --set`` set values this way;
the document is then read by :mod:`.reader` as if the file said so, with the file's checks.
"""

from __future__ import annotations

import copy
import re
from typing import Any, Mapping

_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


class FieldPathError(ValueError):
    """A field path that is malformed or does not fit the scenario document (message says why)."""


def parse_field_path(path: str) -> tuple[tuple[str, int | None], ...]:
    """Split ``"road[1].surface"`` into ``(("road", 1), ("surface", None))``.

    Raises:
        FieldPathError: not of the form ``table.key`` with optional ``[index]`` after a name.
    """
    segments = path.split(".") if isinstance(path, str) else []
    parsed = []
    for segment in segments:
        match = _SEGMENT.match(segment)
        if match is None:
            raise FieldPathError(f"{path!r} is not a field path such as 'plant.M', 'command.amplitude' "
                                 f"or 'road[0].surface'")
        parsed.append((match.group(1), int(match.group(2)) if match.group(2) is not None else None))
    if len(parsed) < 2:
        raise FieldPathError(f"{path!r} must name a table and a key, such as 'plant.M' or 'scenario.stop_time'")
    return tuple(parsed)


def apply_overrides(document: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of the scenario ``document`` with each ``field path -> value`` of ``overrides`` set.

    Raises:
        FieldPathError: a path runs through a value that is not a table, or indexes past an array.
    """
    result = copy.deepcopy(dict(document))
    for path, value in overrides.items():
        node: Any = result
        segments = parse_field_path(path)
        for position, (name, index) in enumerate(segments):
            last = position == len(segments) - 1
            where = ".".join(s if i is None else f"{s}[{i}]" for s, i in segments[:position + 1])
            if not isinstance(node, dict):
                raise FieldPathError(f"{path!r}: the scenario's value before {name!r} is not a table")
            if index is None:
                if last:
                    node[name] = value
                else:
                    node = node.setdefault(name, {})
                continue
            entries = node.get(name)
            if not isinstance(entries, list) or index >= len(entries):
                count = len(entries) if isinstance(entries, list) else 0
                raise FieldPathError(f"{path!r}: the scenario has {count} entries in {name!r}, "
                                     f"so {where} does not exist")
            if last:
                entries[index] = value
            else:
                node = entries[index]
    return result
