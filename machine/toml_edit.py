"""Edit a machine file's text by dotted field paths, keeping its comments and layout (tomlkit).

``edited_text(text, {"axes.x.velocity_num": [...]}, comments={"axes.x.velocity_num": "identified"})``
is the file with those values replaced (tables and keys created where missing) and each named
field carrying that end-of-line comment; the caller validates the result (``parse_machine``).
"""

from __future__ import annotations

from typing import Any, Mapping

import tomlkit
from tomlkit.exceptions import TOMLKitError

from machine.errors import MachineError


def edited_text(text: str, values: Mapping[str, Any], source: str = "<machine>",
                comments: Mapping[str, str] | None = None) -> str:
    """``text`` with each dotted field of ``values`` set (tables added where missing), every other line
    and comment kept as it was; ``comments`` puts a comment beside a changed field. ``source`` names
    the file in errors.
    """
    try:
        doc = tomlkit.parse(text)
    except TOMLKitError as exc:
        raise MachineError(f"{source}: not valid TOML: {exc}") from None
    for path, value in values.items():
        table, key = _parent(doc, path, source)
        table[key] = value
        note = (comments or {}).get(path)
        if note:
            table[key].comment(note)
    return tomlkit.dumps(doc)


def _parent(doc, path: str, source: str):
    keys = path.split(".")
    if not path or any(not k for k in keys):
        raise MachineError(f"{source}: {path!r} is not a dotted field path (e.g. axes.x.velocity_num)")
    table = doc
    for i, key in enumerate(keys[:-1]):
        if key not in table:
            table[key] = tomlkit.table()
        table = table[key]
        if not hasattr(table, "keys"):
            raise MachineError(f"{source}: {'.'.join(keys[:i + 1])} is a value, not a table: cannot set {path}")
    return table, keys[-1]
