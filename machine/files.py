"""Reading a user's text file (machine, spec, G-code), with the one error line a command prints."""

from __future__ import annotations

from pathlib import Path

from machine.errors import MotionCardError


def read_text(path: str | Path, what: str, error: type[MotionCardError] = MotionCardError) -> str:
    """The UTF-8 text of ``path``; ``error`` naming the file and ``what`` it is when it cannot be read."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
