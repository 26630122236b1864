"""LinuxCNC's tool table format: one tool per line, ``T<n> P<pocket> Z<length> D<diameter> ;comment``.

Words are separated by spaces, in any order; T is required and unique; values are in machine
units (millimetres here); X Y A B C U V W I J Q (lathe and rotary offsets) are read and ignored, as a
mill's tool length offset uses Z only. Pure: the command reads the file, this parses its text.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from machine.errors import MotionCardError

_ENTRY = re.compile(r"([A-Za-z])([-+]?(?:\d+\.?\d*|\.\d+))")
_KNOWN = set("TPXYZABCUVWDIJQ")


@dataclass(frozen=True)
class Tool:
    """One tool of a LinuxCNC tool table (T, P, Z and D columns and the comment)."""
    number: int
    pocket: int
    length_mm: float            # Z: the tool length offset G43 applies
    diameter_mm: float
    comment: str = ""


def parse_tool_table(text: str, source: str = "<tools>") -> dict[int, Tool]:
    """The tools of a tool table, by number; every error names ``source`` and the line."""
    tools: dict[int, Tool] = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        body, _, comment = raw.partition(";")
        if not body.strip():
            continue
        where = f"{source}:{lineno}"
        values: dict[str, float] = {}
        for token in body.split():
            m = _ENTRY.fullmatch(token)
            if not m or m.group(1).upper() not in _KNOWN:
                raise MotionCardError(f"{where}: cannot read {token!r} (tool table words: T P Z D, and X Y A B C U V "
                                      "W I J Q)")
            letter = m.group(1).upper()
            if letter in values:
                raise MotionCardError(f"{where}: {letter} given twice")
            values[letter] = float(m.group(2))
        if "T" not in values or values["T"] != int(values["T"]) or values["T"] < 0:
            raise MotionCardError(f"{where}: every tool line needs T and a whole tool number >= 0, got {body.strip()!r}")
        number = int(values["T"])
        if number in tools:
            raise MotionCardError(f"{where}: tool T{number} is listed twice")
        tools[number] = Tool(number, int(values.get("P", number)), values.get("Z", 0.0), values.get("D", 0.0),
                             comment.strip())
    return tools
