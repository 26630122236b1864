"""The plug-in: motioncard's ``CardBackend`` hooks over the vendor's library, and the factory that the
entry point ``vendor-example`` in the group ``motioncard.backends`` names.

What each hook does with the card (driver/card/backend.py has the contract):

* ``_start`` / ``_stop``: open the card (outputs live, amplifiers still off until a command enables
  them) / zero every D/A, amplifiers off, close it. ``_reset``: the card's power-on reset.
* ``_latch(cycle)``: strobe the counters' latch and read every counter: the values of ``cycle``;
  the D/A codes written in the previous cycle acted over the period before it (the timing contract).
* ``_collect``: the counters were read at the latch; every axis is complete while the card is open.
* ``_output(axis, code, control, cycle)``: write the D/A code and the amplifier enable (bit
  ``CW_ENABLE`` of the control word); both hold until the next write.
* ``_service``: this card has no heartbeats or emergencies; a library error in a hook is a fault
  event and a lost axis (a status value, not an exception in the control loop).
"""

from __future__ import annotations

from typing import Callable

from driver.card.backend import CardBackend
from driver.protocol.ids import CW_ENABLE, NmtState
from machine.model import Machine

from .vendor_api import VendorCard, VendorCardError


class VendorCardBackend(CardBackend):
    """A ``CardBackend`` over one ``VendorCard``: D/A channel i and counter i are axis i."""

    def __init__(self, card: VendorCard, node_ids: list[int], clock: Callable[[], float]):
        super().__init__(node_ids, clock)
        self.card = card
        self._running = False
        for n in self.nodes:
            n.state = NmtState.PRE_OPERATIONAL

    def _state(self, running: bool) -> None:
        self._running = running
        for n in self.nodes:
            n.state = NmtState.OPERATIONAL if running else NmtState.PRE_OPERATIONAL

    def _fault(self, axis: int, exc: VendorCardError) -> None:
        node = self.nodes[axis]
        if not node.lost:
            node.lost = True
            self.emit(node.node_id, "fault", f"vendor library: {exc}")

    def _start(self) -> None:
        if not self.card.is_open:
            self.card.open()
        self._state(True)

    def _stop(self) -> None:
        if self.card.is_open:
            for axis in range(self.card.channels):
                self.card.write_dac(axis, 0)
                self.card.enable_amplifier(axis, False)
            self.card.close()
        self._state(False)

    def _reset(self) -> None:
        self.card.power_on_reset()
        self._state(False)

    def _latch(self, cycle: int) -> float:
        if not self._running:
            return self.clock()
        try:
            self.card.latch()
        except VendorCardError as exc:
            self._fault(0, exc)
            return self.clock()
        now = self.clock()
        for axis, f in enumerate(self.feedback):
            f.count = self.card.read_counter(axis)
            f.echo = cycle
            f.stamp_s = now
            f.fresh = True
        return now

    def _collect(self, cycle: int, deadline_s: float) -> int:
        return sum(f.fresh for f in self.feedback) if self._running else 0

    def _output(self, axis: int, code: int, control: int, cycle: int) -> None:
        if not self._running:
            return
        try:
            self.card.write_dac(axis, code)
            self.card.enable_amplifier(axis, bool(control & CW_ENABLE))
        except VendorCardError as exc:
            self._fault(axis, exc)

    def _service(self, deadline_s: float) -> None:
        """Nothing arrives between cycles on this card."""

    def close(self) -> None:
        if self.card.is_open:
            self._stop()


def open_card(machine: Machine, *, clock: Callable[[], float], realtime: bool) -> VendorCardBackend:
    """The factory the entry point names: the card for ``machine``'s axes (one channel each, in the
    machine's order), not yet started. ``realtime`` changes nothing here: the scheduler paces the
    latches, and this card answers at once."""
    return VendorCardBackend(VendorCard(machine), [a.node_id for a in machine.axes], clock)
