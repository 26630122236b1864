"""A CardBackend with the emulated axes inside it: the pure simulation, no bus and no frames.

Same plant (``emulator.plant.AxisPlant``), same timing contract (a latch steps each plant with the
code written during the previous cycle), so the controller sees exactly what it would see over a
bus with a perfect emulator; it runs as fast as the numerics allow (the lockstep "simulation"
throughput of ``motioncard bench``).
"""

from __future__ import annotations

from typing import Callable

from driver.card.backend import CardBackend
from driver.protocol.ids import CW_ENABLE, NmtState
from machine.model import Machine

from .plant import AxisPlant


class DirectBackend(CardBackend):
    def __init__(self, machine: Machine, clock: Callable[[], float]):
        super().__init__([a.node_id for a in machine.axes], clock)
        self.plants = [AxisPlant(a, machine.emulator, machine.period_s, machine.emulator.seed + 7919 * a.index)
                       for a in machine.axes]
        self.exact = not machine.emulator.encoder_quantization
        self._codes = [0] * len(self.plants)
        self._enabled = [False] * len(self.plants)
        self._operational = False
        for n in self.nodes:
            n.state = NmtState.PRE_OPERATIONAL

    def _start(self) -> None:
        self._operational = True
        for n in self.nodes:
            n.state = NmtState.OPERATIONAL

    def _stop(self) -> None:
        self._operational = False
        for n in self.nodes:
            n.state = NmtState.PRE_OPERATIONAL

    def _reset(self) -> None:
        for p in self.plants:
            p.reset()
        self._stop()

    def _latch(self, cycle: int) -> float:
        fb = self.feedback
        for i, p in enumerate(self.plants):
            p.step(self._codes[i], self._enabled[i] and self._operational)
            f = fb[i]
            f.count = p.count                      # already wrapped to int32 by the encoder
            f.echo = cycle
            f.fresh = self._operational
            if self.exact:
                f.position_mm_exact = p.measured_mm
                f.has_exact = True
        return self.clock()

    def _collect(self, cycle: int, deadline_s: float) -> int:
        return len(self.plants) if self._operational else 0

    def _output(self, axis: int, code: int, control: int, cycle: int) -> None:
        self._codes[axis] = code
        self._enabled[axis] = bool(control & CW_ENABLE)

    def _service(self, deadline_s: float) -> None:
        pass
