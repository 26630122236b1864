"""Volts to command codes, one converter per axis: the single definition the card and the replay check use.

The code is the card's D/A code, or for an axis on a CiA 402 drive its target velocity in encoder
increments per second (``AxisSpec.command``): the controller speaks volts either way."""

from __future__ import annotations

import math

from design import jit
from design.jit import kernel
from machine.model import CommandSpec, DacSpec


@kernel
def dac_code(volts: float, range_v: float, lsb_v: float, min_code: float, max_code: float) -> tuple[float, bool]:
    """(code, clamped): ``volts`` clamped to +-range_v (NaN is 0 V; both count as clamped), rounded to the
    nearest code (half to even, as Python's ``round``), saturated at the code limits. The one definition
    of the D/A: ``DacConverter`` and the controller's tick kernel call it. The code is a float holding an
    integer (exact below 2^53)."""
    clamped = False
    if not volts <= range_v or not volts >= -range_v:    # also catches NaN
        clamped = True
        volts = 0.0 if volts != volts else math.copysign(range_v, volts)
    code = float(round(volts / lsb_v))
    if code > max_code:
        return max_code, clamped
    if code < min_code:
        return min_code, clamped
    return code, clamped


class DacConverter:
    """Clamp to the converter's range (counted), round to the nearest code, saturate at the code limits."""
    __slots__ = ("range_v", "lsb_v", "min_code", "max_code", "clamped")

    def __init__(self, dac: DacSpec | CommandSpec):
        self.range_v = dac.range_v
        self.lsb_v = dac.lsb_v
        self.min_code = dac.min_code
        self.max_code = dac.max_code
        self.clamped = 0
        jit.first_call("D/A", lambda: dac_code(0.0, 1.0, 1.0, -1.0, 1.0))   # compiled (or loaded) now, not mid-run

    def code(self, volts: float) -> int:
        """The D/A code of ``volts``: clamped to the converter's range (counted in ``clamped``) and
        rounded.
        """
        code, clamped = dac_code(float(volts), self.range_v, self.lsb_v, float(self.min_code), float(self.max_code))
        if clamped:
            self.clamped += 1
        return int(code)
