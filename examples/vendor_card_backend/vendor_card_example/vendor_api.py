"""A stand-in for a PCI motion card vendor's library, with the calls such libraries have.

A real one is a C library (reached with ctypes or cffi) that talks to the card through its driver:
open the card, write a D/A converter, switch an amplifier-enable output, strobe the latch of all
encoder counters at once, read a latched counter. This one has no card: each ``latch`` first moves
the axes one sampling period with the D/A codes written since the previous latch (the servo packs'
velocity loops, friction, disturbance, encoder quantization: motioncard's ``AxisPlant``, the model
its emulator runs) and then latches the counters, which is what the hardware does between two
strobes of a 1 ms cycle.
"""

from __future__ import annotations

from emulator.plant import AxisPlant, axis_seed
from machine.model import Machine

DAC_MIN, DAC_MAX = -32768, 32767


class VendorCardError(RuntimeError):
    """What the vendor's library reports as an error code."""


class VendorCard:
    """One card with a D/A channel, an amplifier enable and an encoder counter per axis."""

    def __init__(self, machine: Machine):
        self.channels = len(machine.axes)
        self._plants = [AxisPlant(a, machine.emulator, machine.period_s, axis_seed(machine.emulator.seed, a.index))
                        for a in machine.axes]
        self._dac = [0] * self.channels
        self._amp = [False] * self.channels
        self._latched = [0] * self.channels
        self.is_open = False

    def open(self) -> None:
        if self.is_open:
            raise VendorCardError("card already open")
        self.is_open = True

    def close(self) -> None:
        self._dac = [0] * self.channels
        self._amp = [False] * self.channels
        self.is_open = False

    def _check(self, channel: int) -> None:
        if not self.is_open:
            raise VendorCardError("card not open")
        if not 0 <= channel < self.channels:
            raise VendorCardError(f"channel {channel} out of range 0..{self.channels - 1}")

    def write_dac(self, channel: int, code: int) -> None:
        """Set the D/A converter of ``channel`` to ``code`` (16-bit two's complement)."""
        self._check(channel)
        if not DAC_MIN <= code <= DAC_MAX:
            raise VendorCardError(f"D/A code {code} out of range {DAC_MIN}..{DAC_MAX}")
        self._dac[channel] = code

    def enable_amplifier(self, channel: int, on: bool) -> None:
        self._check(channel)
        self._amp[channel] = bool(on)

    def latch(self) -> None:
        """Strobe the counters' latch: the axes move one period under the held D/A codes, then every
        counter is latched."""
        if not self.is_open:
            raise VendorCardError("card not open")
        for i, p in enumerate(self._plants):
            p.step(self._dac[i], self._amp[i])
            self._latched[i] = p.count

    def read_counter(self, channel: int) -> int:
        """The latched count of ``channel`` (int32)."""
        self._check(channel)
        return self._latched[channel]

    def power_on_reset(self) -> None:
        """The card's reset: outputs zero, amplifiers off, axes at rest at count 0."""
        for p in self._plants:
            p.reset()
        self._dac = [0] * self.channels
        self._amp = [False] * self.channels
        self._latched = [0] * self.channels
