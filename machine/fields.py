"""Typed, path-aware reading of nested TOML tables.

Every accessor names the full dotted path of the field in its error, says what was found and what
is allowed, and ``finish()`` refuses fields nobody asked for (a misspelt key is an error, not a
silently ignored setting).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator

from machine.errors import MachineError

_REQUIRED = object()


@dataclass(frozen=True)
class FieldUse:
    """One field the validator asked for: its dotted ``path``, its ``kind`` (number, integer, boolean,
    string, numbers, table), its default (``REQUIRED`` when it has none) and what it allows."""
    path: str
    kind: str
    default: Any
    allowed: str


REQUIRED = "required"
OPTIONAL = "optional"           # no default: read only when it is there
_recording: list[FieldUse] | None = None


@contextmanager
def recording() -> Iterator[list[FieldUse]]:
    """Within it, every accessor call of every ``Table`` is recorded (``machine.field_reference``
    builds the manual's field reference so: from the validator itself, so that it cannot drift)."""
    global _recording
    outer, _recording = _recording, []
    try:
        yield _recording
    finally:
        _recording = outer


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class Table:
    """A view of one TOML table at a dotted ``path`` inside the file ``source``."""

    def __init__(self, data: Any, path: str, source: str):
        if not isinstance(data, dict):
            raise MachineError(f"{source}: {path or '<top level>'} = {_show(data)}: must be a table")
        self._data = data
        self.path = path
        self.source = source
        self._used: set[str] = set()

    # -- helpers -------------------------------------------------------------------------------
    def where(self, key: str) -> str:
        """The dotted path of ``key`` in this table, as errors and the field reference name it."""
        return f"{self.path}.{key}" if self.path else key

    def fail(self, key: str, value: Any, problem: str) -> MachineError:
        """A ``MachineError`` for field ``key`` = ``value``: the file, the path, the value and the
        ``problem``.
        """
        return MachineError(f"{self.source}: {self.where(key)} = {_show(value)}: {problem}")

    def _note(self, key: str, kind: str, default: Any, allowed: Callable[[], str] = str) -> None:
        """Under ``recording()``, what the accessor asks for; ``allowed`` builds its text only then."""
        if _recording is not None:
            _recording.append(FieldUse(self.where(key), kind, REQUIRED if default is _REQUIRED else default,
                                       allowed()))

    def _get(self, key: str, default: Any) -> Any:
        self._used.add(key)
        if key in self._data:
            return self._data[key]
        if default is _REQUIRED:
            raise MachineError(f"{self.source}: {self.where(key)} is missing (required)")
        return default

    def keys(self) -> "_Keys":
        """The table's keys. A membership test on them (``"travel_mm" in t.keys()``) is how the
        validator reads a field only when it is there; under ``recording()`` it marks that field
        optional."""
        return _Keys(self)

    # -- accessors -----------------------------------------------------------------------------
    def table(self, key: str, default: Any = _REQUIRED) -> "Table":
        """The sub-table ``key`` (``default`` when it is missing and one is given)."""
        self._note(key, "table", default)
        value = self._get(key, default)
        return Table(value, self.where(key), self.source)

    def number(self, key: str, default: Any = _REQUIRED, *, low: float | None = None,
               high: float | None = None, low_open: bool = False, high_open: bool = False,
               unit: str = "") -> float:
        """Field ``key`` as a float within [``low``, ``high``] (open ends with ``low_open``/``high_open``;
        ``unit`` for the error text), or ``default``.
        """
        self._note(key, "number", default, lambda: self._range(low, high, low_open, high_open, unit).strip())
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, value, f"must be a number{self._range(low, high, low_open, high_open, unit)}")
        value = float(value)
        if not math.isfinite(value) or not self._inside(value, low, high, low_open, high_open):
            raise self.fail(key, value, f"must be a finite number{self._range(low, high, low_open, high_open, unit)}")
        return value

    def integer(self, key: str, default: Any = _REQUIRED, *, low: int | None = None,
                high: int | None = None) -> int:
        """Field ``key`` as an int within [``low``, ``high``], or ``default``."""
        self._note(key, "integer", default, lambda: self._range(low, high, False, False, "").strip())
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, value, f"must be an integer{self._range(low, high, False, False, '')}")
        if not self._inside(value, low, high, False, False):
            raise self.fail(key, value, f"must be an integer{self._range(low, high, False, False, '')}")
        return value

    def boolean(self, key: str, default: Any = _REQUIRED) -> bool:
        """Field ``key`` as a bool (true or false in the file), or ``default``."""
        self._note(key, "boolean", default)
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, value, "must be true or false")
        return value

    def string(self, key: str, default: Any = _REQUIRED, *, choices: Iterable[str] | None = None) -> str:
        """Field ``key`` as a string, one of ``choices`` when given, or ``default``."""
        allowed = tuple(choices) if choices is not None else None
        self._note(key, "string", default, lambda: "one of " + ", ".join(map(str, allowed)) if allowed else "")
        value = self._get(key, default)
        if not isinstance(value, str) or (allowed is not None and value not in allowed):
            what = f"one of {', '.join(repr(c) for c in allowed)}" if allowed else "a string"
            raise self.fail(key, value, f"must be {what}")
        return value

    def numbers(self, key: str, default: Any = _REQUIRED, *, length: int | None = None,
                min_length: int = 1) -> tuple[float, ...]:
        """A list of finite numbers (coefficients, a band, ...)."""
        self._note(key, "numbers", default, lambda: f"exactly {length} entries" if length is not None else
                   f"at least {min_length} entries")
        value = self._get(key, default)
        if not isinstance(value, list) or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
            raise self.fail(key, value, "must be a list of numbers")
        if length is not None and len(value) != length:
            raise self.fail(key, value, f"must have exactly {length} entries, has {len(value)}")
        if len(value) < min_length:
            raise self.fail(key, value, f"must have at least {min_length} entries, has {len(value)}")
        bad = [v for v in value if not math.isfinite(float(v))]
        if bad:
            raise self.fail(key, value, f"entries must be finite, found {bad[0]!r}")
        return tuple(float(v) for v in value)

    def finish(self) -> None:
        """Refuse any key of the table that no accessor read: a misspelt field names itself and the keys
        allowed.
        """
        unknown = [k for k in self._data if k not in self._used]
        if unknown:
            key = unknown[0]
            allowed = ", ".join(sorted(self._used)) or "none"
            raise self.fail(key, self._data[key], f"unknown field (allowed here: {allowed})")

    # -- range text ----------------------------------------------------------------------------
    @staticmethod
    def _inside(v: float, low, high, low_open: bool, high_open: bool) -> bool:
        if low is not None and (v < low or (low_open and v == low)):
            return False
        if high is not None and (v > high or (high_open and v == high)):
            return False
        return True

    @staticmethod
    def _range(low, high, low_open: bool, high_open: bool, unit: str) -> str:
        if low is None and high is None:
            return f" ({unit})" if unit else ""
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        left = "(" if low_open or low is None else "["
        right = ")" if high_open or high is None else "]"
        return f" in {left}{lo}, {hi}{right}" + (f" {unit}" if unit else "")


class _Keys:
    """``Table.keys()``: iterates the keys; ``in`` tells ``recording()`` the field is optional."""

    def __init__(self, table: Table):
        self._table = table

    def __contains__(self, key: object) -> bool:
        if _recording is not None and isinstance(key, str):
            _recording.append(FieldUse(self._table.where(key), "optional", OPTIONAL, ""))
        return key in self._table._data

    def __iter__(self) -> Iterator[str]:
        return iter(self._table._data)

    def __len__(self) -> int:
        return len(self._table._data)
