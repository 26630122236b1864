"""Reading one RS274/NGC line into its words: comments, ``%`` delimiters, and what is refused here.

LinuxCNC's rules: case and spaces do not matter, ``( ... )`` is a comment (no nesting), ``;`` starts
a comment to the end of the line, a word is a letter and a number. A line that is only ``O`` and
digits is a Fanuc-style program number and is accepted. Parameters (``#``), expressions (``[``),
O-word control flow and block delete (``/``) are refused with the line. Pure; no I/O.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from machine.errors import MotionCardError

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)"
_WORD = re.compile(rf"([A-Z])({_NUMBER})")
_PROGRAM_NUMBER = re.compile(r"O\d+")
LETTERS = "DFGHIJKLMNPQRSTXYZ"          # the address letters this dialect uses (ABCUVW: axes this card has not)


@dataclass
class LineWords:
    """The words of one line: G codes as strings ("1", "61.1"), M codes as ints, the rest by letter."""
    g: list[str] = field(default_factory=list)
    m: list[int] = field(default_factory=list)
    values: dict[str, float] = field(default_factory=dict)
    text: str = ""                      # the line as written, for events and messages

    def has(self, letters: str) -> bool:
        """The line has a word of any of ``letters``."""
        return any(c in self.values for c in letters)


def strip_comments(raw: str, where: str) -> str:
    """The line without comments and spaces, in upper case."""
    out, depth_open = [], False
    for ch in raw:
        if depth_open:
            if ch == "(":
                raise MotionCardError(f"{where}: nested comment '(' inside '( ... )' in {raw.strip()!r}")
            if ch == ")":
                depth_open = False
            continue
        if ch == "(":
            depth_open = True
        elif ch == ";":
            break
        elif ch == ")":
            raise MotionCardError(f"{where}: ')' without '(' in {raw.strip()!r}")
        else:
            out.append(ch)
    if depth_open:
        raise MotionCardError(f"{where}: comment '(' not closed in {raw.strip()!r}")
    return "".join(out).replace(" ", "").replace("\t", "").upper()


def program_lines(text: str):
    """(line number, raw line) of the program: between ``%`` delimiters when the first non-blank line
    is ``%`` (then the second ``%`` ends it), else every line."""
    lines = text.splitlines()
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    delimited = first is not None and lines[first].strip() == "%"
    for i, raw in enumerate(lines):
        if delimited:
            if i == first:
                continue
            if raw.strip() == "%":
                return
        yield i + 1, raw


def line_words(raw: str, where: str) -> LineWords | None:
    """The words of one line, or None for a line with none (blank, comment, program number)."""
    line = strip_comments(raw, where)
    if not line:
        return None
    shown = raw.strip()
    if line.startswith("/"):
        raise MotionCardError(f"{where}: block delete '/' is not supported in {shown!r}; remove the '/' or the line")
    for mark, what in (("#", "parameters (#)"), ("[", "expressions ([...])")):
        if mark in line:
            raise MotionCardError(f"{where}: {what} are not supported in {shown!r}; "
                                  "supported: plain words (letter and number) only")
    if line.startswith("O"):
        if _PROGRAM_NUMBER.fullmatch(line):
            return None                                  # O1000: a program number
        raise MotionCardError(f"{where}: O-word control flow {shown!r} is not supported "
                              "(subroutines, loops and conditions); only a program number line like O1000")
    rest = _WORD.sub("", line)
    if rest:
        raise MotionCardError(f"{where}: cannot read {rest!r} in {shown!r} (a word is a letter and a number)")
    words = LineWords(text=shown)
    for letter, value in _WORD.findall(line):
        if letter == "G":
            words.g.append(_g_code(value, where, shown))
        elif letter == "M":
            code = float(value)
            if code != int(code):
                raise MotionCardError(f"{where}: M{value} is not an M code (whole numbers only) in {shown!r}")
            words.m.append(int(code))
        elif letter == "N":
            continue
        elif letter in LETTERS:
            if letter in words.values:
                raise MotionCardError(f"{where}: {letter} given twice in {shown!r}")
            words.values[letter] = float(value)
        else:
            raise MotionCardError(f"{where}: word {letter}{value}: the axes are X Y Z (this card drives no "
                                  f"A B C U V W axes), and {letter} is no other word this dialect knows")
    return words


def _g_code(value: str, where: str, shown: str) -> str:
    number = float(value)
    tenths = round(number * 10)
    if abs(number * 10 - tenths) > 1e-6 or number < 0:
        raise MotionCardError(f"{where}: G{value} is not a G code in {shown!r}")
    whole, frac = divmod(tenths, 10)
    return f"{whole}.{frac}" if frac else str(whole)
