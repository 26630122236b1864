"""Attributes over the rows the compiled kernels work on (``emulator.plant_kernel``,
``emulator.drive_motion_kernel``): a plant or a drive keeps its state in a float64 row, and its
attributes are elements of that row, read through ``cast``."""

from __future__ import annotations

from operator import attrgetter
from typing import Callable


def row_property(row: str, index: int, doc: str, cast: Callable = float, settable: bool = True) -> property:
    """Element ``index`` of the object's row attribute ``row`` (looked up on every access: a plant that
    adopts a lane row gets a new row), as ``cast`` of it; written as is when ``settable``."""
    fetch = attrgetter(row)

    def get(self):
        return cast(fetch(self)[index])

    def put(self, value) -> None:
        fetch(self)[index] = value
    return property(get, put if settable else None, doc=doc)
