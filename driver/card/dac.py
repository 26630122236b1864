"""Volts to command codes, one converter per axis: the single definition the card and the replay check use.

The code is the card's D/A code, or for an axis on a CiA 402 drive its target velocity in encoder
increments per second (``AxisSpec.command``): the controller speaks volts either way."""

from __future__ import annotations

import math

from machine.model import CommandSpec, DacSpec


class DacConverter:
    """Clamp to the converter's range (counted), round to the nearest code, saturate at the code limits."""
    __slots__ = ("range_v", "lsb_v", "min_code", "max_code", "clamped")

    def __init__(self, dac: DacSpec | CommandSpec):
        self.range_v = dac.range_v
        self.lsb_v = dac.lsb_v
        self.min_code = dac.min_code
        self.max_code = dac.max_code
        self.clamped = 0

    def code(self, volts: float) -> int:
        r = self.range_v
        if not volts <= r or not volts >= -r:            # also catches NaN
            self.clamped += 1
            volts = 0.0 if volts != volts else math.copysign(r, volts)
        code = round(volts / self.lsb_v)
        if code > self.max_code:
            return self.max_code
        if code < self.min_code:
            return self.min_code
        return code
