"""The machine file's field reference, generated from the validator itself.

``reference()`` validates every packaged machine with ``machine.fields.recording`` on and keeps each
field the validator asked for: its dotted path (an axis's name generalised to ``<axis>``), its kind,
its default and what it allows. ``markdown()`` writes that as the manual's page
``docs/manual/machine-fields.md``; ``tests/machine/test_field_reference.py`` fails when the page and
the validator disagree, so the page cannot drift. Fields the validator reads only when they are
present (``[axes.<axis>.io]``, ``[design.tuned]`` ...) are listed when a packaged machine has them.

``python -m machine.field_reference`` prints the page.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable

from machine.fields import OPTIONAL, REQUIRED, FieldUse, recording
from machine.model import load_machine, packaged_machines


def general_path(path: str) -> str:
    """A dotted machine-file path with its axis's name as ``<axis>`` (``axes.x.limits.travel_mm`` ->
    ``axes.<axis>.limits.travel_mm``): every table under ``[axes]`` is an axis."""
    parts = path.split(".")
    if len(parts) >= 2 and parts[0] == "axes":
        parts[1] = "<axis>"
    return ".".join(parts)


def reference(paths: Iterable[Path] | None = None) -> list[FieldUse]:
    """Every field the validator reads in the machines at ``paths`` (default: the packaged ones), once,
    in the order the validator first asks for it."""
    seen: dict[str, FieldUse] = {}
    optional: set[str] = set()
    for path in (packaged_machines().values() if paths is None else paths):
        with recording() as uses:
            load_machine(path)
        for use in uses:
            general = general_path(use.path)
            if use.kind == "optional":                 # the validator asked whether it is there
                optional.add(general)
            elif general not in seen:
                seen[general] = FieldUse(general, use.kind, use.default, use.allowed)
    for general in optional & set(seen):
        f = seen[general]
        if f.default == REQUIRED:
            seen[general] = FieldUse(general, f.kind, OPTIONAL, f.allowed)
    return list(seen.values())


def _default(value) -> str:
    if value in (REQUIRED, OPTIONAL):
        return value
    if isinstance(value, float) and math.isinf(value):
        return "no limit"
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "none"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def markdown(fields: list[FieldUse]) -> str:
    """The manual's page: one table row per field, grouped by the TOML table it is in."""
    out = ["# Machine file: every field", "",
           "Generated from the validator (`python -m machine.field_reference > docs/manual/machine-fields.md`);",
           "a test fails when it and the validator disagree. What each field means is in",
           "[Describing your own machine](machine-file.md). `<axis>` stands for each axis's name;",
           "a field whose default is *required* must be in the file, an *optional* one has no default and acts only",
           "when it is there.", ""]
    tables: dict[str, list[FieldUse]] = {}            # in the order the validator first enters each
    for f in fields:
        if f.kind != "table":
            tables.setdefault(f.path.rpartition(".")[0], []).append(f)
    for table, rows in tables.items():
        out += ["", f"## `[{table}]`" if table else "## top level", "",
                "| field | kind | default | allowed |", "|---|---|---|---|"]
        for f in rows:
            allowed = f.allowed.replace("|", "\\|") if f.allowed else ""
            out.append(f"| `{f.path.rpartition('.')[2]}` | {f.kind} | {_default(f.default)} | {allowed} |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(markdown(reference()), end="")
