"""The machine around an emulated drive: limit switches, the home switch and the encoder's index pulse.

Pure and per sample: ``AxisInputs.update(position_mm)`` is called once per plant step with the axis's
true position (the switches and the index track see the carriage, not the encoder's noise) and
gives the digital inputs as CiA 402's 0x60FD has them (bit 0 negative limit switch, bit 1 positive
limit switch, bit 2 home switch) and, when an index pulse lies between the previous and the new
position, latches it: ``latched_count`` the encoder count at the pulse (its position times counts
per mm, rounded: what an encoder interface latches on the Z edge), ``latches`` counts them. A limit
switch is active at and beyond its position; the home switch on ``home_switch_side`` of its edge.

``estop`` is the machine's emergency-stop input, the same for every axis (``Emulator.set_estop``:
``motioncard emulate`` presses it on SIGUSR1 and releases it on SIGUSR2). The profiles report it in
their own bits: the card in 0x2015 bit 3 and its status word, a CiA 402 drive in 0x60FD bit 16
(manufacturer-specific), which also stops itself on it (quick stop, EMCY 0x9000 external error).
"""

from __future__ import annotations

import math

from driver.protocol.cia402 import DI_ESTOP as DRIVE_ESTOP        # 0x60FD bit 16 (manufacturer-specific)
from driver.protocol.cia402 import DI_HOME_SWITCH as HOME_SWITCH    # 0x60FD bits (CiA 402)
from driver.protocol.cia402 import DI_NEGATIVE_LIMIT as NEGATIVE_LIMIT
from driver.protocol.cia402 import DI_POSITIVE_LIMIT as POSITIVE_LIMIT
from driver.protocol.ids import INPUT_STATUS_SHIFT, SW_ESTOP
from machine.model import AxisSwitches

CARD_ESTOP = SW_ESTOP >> INPUT_STATUS_SHIFT                         # the card's 0x2015 bit 3


class AxisInputs:
    """An axis's switches and encoder index as its node sees them, from the position: limit and home
    switches, index pulses and their latch, the E-stop.
    """
    __slots__ = ("neg", "pos", "home", "home_above", "pitch", "offset", "cpm", "inputs", "last_mm",
                 "latched_count", "latched_mm", "latches", "index_seen", "up", "down", "on_pulse", "estop")

    def __init__(self, switches: AxisSwitches, counts_per_mm: float):
        self.neg = -math.inf if switches.negative_limit_mm is None else switches.negative_limit_mm
        self.pos = math.inf if switches.positive_limit_mm is None else switches.positive_limit_mm
        self.home = switches.home_switch_mm
        self.home_above = switches.home_switch_side == "positive"
        self.pitch = switches.index_pitch_mm
        self.offset = switches.index_offset_mm
        self.cpm = counts_per_mm
        self.estop = False                 # the machine's E-stop input (not reset by a node reset)
        self.reset()

    def reset(self, position_mm: float = 0.0) -> None:
        """Power-on state at ``position_mm``: no latch, no index seen (the E-stop input is kept)."""
        self.last_mm = position_mm
        self.latched_count = 0
        self.latched_mm = 0.0
        self.latches = 0
        self.index_seen = False            # an index pulse passed in the last update
        self.inputs = self.levels(position_mm)
        self._bracket(position_mm)

    def _bracket(self, x: float) -> None:
        """The nearest index pulses above and below ``x`` (not at it): crossing one is a latch."""
        pitch = self.pitch
        if pitch is None:
            self.up, self.down, self.on_pulse = math.inf, -math.inf, False
            return
        below = self.offset + math.floor((x - self.offset) / pitch) * pitch
        if below > x:                                    # rounding at a pulse: below must be <= x < up
            below -= pitch
        elif below + pitch <= x:
            below += pitch
        self.up = below + pitch
        self.on_pulse = below == x                       # standing on one: leaving it moves the bracket
        self.down = below if below < x else below - pitch

    def levels(self, x: float) -> int:
        """The switch bits at position ``x`` (mm)."""
        bits = 0
        if x <= self.neg:
            bits |= NEGATIVE_LIMIT
        if x >= self.pos:
            bits |= POSITIVE_LIMIT
        home = self.home
        if home is not None and (x > home if self.home_above else x < home):
            bits |= HOME_SWITCH
        return bits

    def update(self, x: float) -> int:
        """The carriage moved from the last position to ``x`` (mm): new inputs, and the index latch.
        Per sample two comparisons decide whether a pulse was passed (pulses in (last, x] moving up,
        [x, last) moving down; the one nearest ``x`` is latched)."""
        if x >= self.up or x <= self.down:
            pitch, last = self.pitch, self.last_mm
            if x > last:
                pulse = self.offset + math.floor((x - self.offset) / pitch) * pitch
            else:
                pulse = self.offset + math.ceil((x - self.offset) / pitch) * pitch
            self.latched_mm = pulse
            self.latched_count = round(pulse * self.cpm)
            self.latches += 1
            self.index_seen = True
            self._bracket(x)
        else:
            self.index_seen = False
            if self.on_pulse and x != self.last_mm:
                self._bracket(x)
        self.last_mm = x
        self.inputs = bits = self.levels(x)
        return bits
