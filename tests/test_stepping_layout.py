"""The ctypes mirror of the C stepping loop's structures (antislip_fmu/cosim/kernel.py) against
``stepping.h``, field by field: names in order, offsets, sizes and C types.

The field names and declared types are read from the header's ``typedef struct { ... } name;``
blocks; a C program generated from them, compiled with the header, proves each type (``_Static_assert``
with ``__builtin_types_compatible_p``) and prints ``offsetof`` and ``sizeof`` of every field and
structure, which must equal the mirror's ``Structure.field.offset`` and ``.size``.
"""

from __future__ import annotations

import ctypes
import re
import subprocess
from pathlib import Path

import pytest

from antislip_fmu.cosim import kernel
from antislip_fmu.native.compiler import c_compiler

STEPPING_H = Path(kernel.__file__).with_name("stepping.h")

#: The C type each ctypes scalar type of the mirror stands for.
SCALARS = {ctypes.c_int: "int", ctypes.c_double: "double", ctypes.c_size_t: "size_t",
           ctypes.c_longlong: "long long", ctypes.c_ubyte: "unsigned char"}


def header_structures(text: str) -> dict[str, list[tuple[str, str]]]:
    """``{structure: [(field, declared C type), ...]}`` of the ``typedef struct`` blocks of a header
    (one field per declaration, as stepping.h writes them; comments ignored)."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    structures = {}
    for body, name in re.findall(r"typedef\s+struct\s*\{(.*?)\}\s*(\w+)\s*;", text, flags=re.S):
        fields = []
        for declaration in filter(None, (d.strip() for d in body.split(";"))):
            match = re.fullmatch(r"(.*?[\s*])(\w+)", declaration, flags=re.S)
            assert match, f"{name}: cannot read the declaration {declaration!r}"
            fields.append((match.group(2), " ".join(match.group(1).replace("*", " * ").split())))
        structures[name] = fields
    return structures


def function_pointer_types(text: str) -> set[str]:
    """The names of the header's function pointer typedefs (``typedef int (*name)(...)``)."""
    return set(re.findall(r"typedef\s+[^;]*?\(\s*\*\s*(\w+)\s*\)", text))


def c_type_of(ctype: type, mirror_names: dict[type, str]) -> str | None:
    """The C type a ctypes field type stands for (``None`` for ``c_void_p``: any untyped pointer)."""
    if ctype is ctypes.c_void_p:
        return None
    if ctype in SCALARS:
        return SCALARS[ctype]
    pointee = getattr(ctype, "_type_", None)
    if isinstance(pointee, type) and issubclass(ctype, ctypes._Pointer):
        return f"{mirror_names.get(pointee) or SCALARS[pointee]} *"
    raise AssertionError(f"no C type known for the ctypes type {ctype.__name__}")


def compiled_layout(structures: dict[str, list[tuple[str, str]]], tmp_path: Path) -> dict[str, dict[str, tuple]]:
    """``{structure: {field: (offset, size), "": (0, sizeof)}}`` as the C compiler lays them out."""
    lines = ["#include <stdio.h>", "#include <stddef.h>", '#include "stepping.h"', "int main(void)", "{"]
    for name, fields in structures.items():
        lines.append(f'    printf("{name}  %zu %zu\\n", (size_t)0, sizeof({name}));')
        for field, declared in fields:
            lines.append(f"    _Static_assert(__builtin_types_compatible_p(__typeof__((({name} *)0)->{field}), "
                         f'{declared}), "{name}.{field} is not {declared}");')
            lines.append(f'    printf("{name} {field} %zu %zu\\n", offsetof({name}, {field}), '
                         f"sizeof((({name} *)0)->{field}));")
    lines += ["    return 0;", "}"]
    program = tmp_path / "layout.c"
    program.write_text("\n".join(lines) + "\n")
    binary = tmp_path / "layout"
    done = subprocess.run([c_compiler(), "-std=gnu11", "-Wall", "-Wextra", "-Werror", f"-I{STEPPING_H.parent}",
                           "-o", str(binary), str(program)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    layout: dict[str, dict[str, tuple]] = {}
    for line in subprocess.run([str(binary)], check=True, capture_output=True, text=True).stdout.splitlines():
        name, field, offset, size = line.split(" ")
        layout.setdefault(name, {})[field] = (int(offset), int(size))
    return layout


def mirror_problems(structures: dict[str, list[tuple[str, str]]], layout: dict[str, dict[str, tuple]],
                    function_pointers: set[str], mirrors: dict[str, type]) -> list[str]:
    """Every difference between the C structures and their ctypes ``mirrors``, one line each."""
    problems = []
    if set(mirrors) != set(structures):
        problems.append(f"structures in stepping.h: {sorted(structures)}; mirrored: {sorted(mirrors)}")
    # a pointer field names its structure by the mirror class (the kernel's, or a replacement's)
    mirror_names = {mirror: name for name, mirror in [*kernel.STRUCTURES.items(), *mirrors.items()]}
    for name in sorted(set(mirrors) & set(structures)):
        mirror, fields = mirrors[name], structures[name]
        c_names = [field for field, _ in fields]
        mirrored = [field for field, _ in mirror._fields_]
        if mirrored != c_names:
            problems.append(f"{name}: fields {c_names} in C, {mirrored} in {mirror.__name__}")
            continue
        if ctypes.sizeof(mirror) != layout[name][""][1]:
            problems.append(f"{name}: sizeof {layout[name][''][1]} in C, {ctypes.sizeof(mirror)} in {mirror.__name__}")
        for (field, declared), (_, ctype) in zip(fields, mirror._fields_):
            described = getattr(mirror, field)
            if (described.offset, described.size) != layout[name][field]:
                problems.append(f"{name}.{field}: offset, size {layout[name][field]} in C, "
                                f"{(described.offset, described.size)} in {mirror.__name__}")
            wanted = declared.replace("const ", "")
            expected = c_type_of(ctype, mirror_names)
            if expected is None:  # c_void_p: any pointer or function pointer
                if not (wanted.endswith("*") or wanted in function_pointers):
                    problems.append(f"{name}.{field}: {declared} in C is no pointer, c_void_p in {mirror.__name__}")
            elif expected != wanted:
                problems.append(f"{name}.{field}: {declared} in C, {ctype.__name__} ({expected}) in {mirror.__name__}")
    return problems


@pytest.fixture(scope="module")
def header():
    """stepping.h: its text, its structures, and their compiled layout."""
    text = STEPPING_H.read_text()
    structures = header_structures(text)
    return text, structures


def test_the_header_declares_the_seven_structures_of_ks_layout(header):
    _, structures = header
    assert list(structures) == list(kernel.STRUCTURES)


def test_the_ctypes_mirror_matches_stepping_h_field_by_field(header, tmp_path):
    text, structures = header
    layout = compiled_layout(structures, tmp_path)
    assert mirror_problems(structures, layout, function_pointer_types(text), kernel.STRUCTURES) == []


def test_a_broken_mirror_is_named_field_by_field(header, tmp_path):
    """Two fields of ks_threshold swapped, and ks_stepper.site a long long: each is reported, although
    ks_stepper keeps its 24 bytes (the size check at load time would pass it)."""
    text, structures = header
    layout = compiled_layout(structures, tmp_path)
    fields = list(kernel._Threshold._fields_)
    fields[1], fields[2] = fields[2], fields[1]
    swapped = type("_Threshold", (ctypes.Structure,), {"_fields_": fields})
    retyped = type("_Stepper", (ctypes.Structure,), {"_fields_": [("do_step", ctypes.c_void_p),
                                                                  ("component", ctypes.c_void_p),
                                                                  ("site", ctypes.c_longlong)]})
    mirrors = {**kernel.STRUCTURES, "ks_threshold": swapped, "ks_stepper": retyped}
    problems = mirror_problems(structures, layout, function_pointer_types(text), mirrors)
    assert ctypes.sizeof(retyped) == ctypes.sizeof(kernel._Stepper)
    assert any(p.startswith("ks_stepper.site: offset, size (16, 4) in C, (16, 8)") for p in problems), problems
    assert any(p.startswith("ks_stepper.site: int in C, c_") and "(long long)" in p for p in problems), problems
    assert any(p.startswith("ks_threshold: fields ['source', 'is_real', 'comparison'") for p in problems), problems
