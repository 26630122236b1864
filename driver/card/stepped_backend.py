"""A ``CardBackend`` over axes that are stepped in the same process: no bus, no frames.

``SteppedBackend`` drives any ``SteppedAxes``: an object that, on each latch, moves every axis one
sampling period with the D/A codes written during the previous cycle (the timing contract of
design/timing.py) and then holds the new encoder counts. The emulator's ``DirectAxes``
(emulator/direct.py) is one: with it the controller sees exactly what it would see over a bus with a
perfect emulator, as fast as the numerics allow (the "simulation" throughput of ``motioncard
bench``). The backend knows nothing of how the axes are modelled, so the driver never imports the
emulator; the application layer puts the two together.
"""

from __future__ import annotations

from typing import Callable, Protocol, Sequence

from driver.card.backend import CardBackend
from driver.protocol.ids import CW_ENABLE, NmtState


class SteppedAxes(Protocol):
    """Axes moved one sampling period per ``step``; the state after it is in ``counts`` and
    ``positions_mm``."""

    exact: bool                    # True: ``positions_mm`` is an exact encoder (no quantization)
    counts: Sequence[int]          # int32 encoder counts, per axis, after the latest step
    positions_mm: Sequence[float]  # measured positions, mm, per axis, after the latest step

    def step(self, codes: Sequence[int], enabled: Sequence[bool]) -> None:
        """One sampling period: axis i sees D/A code ``codes[i]`` when ``enabled[i]``, else no command."""

    def reset(self) -> None:
        """Back to the power-on state (at rest, at position zero)."""


class SteppedBackend(CardBackend):
    """A card whose axes are ``axes``, stepped once per latch in this process. The nodes are ``OPERATIONAL``
    between ``start`` and ``stop``; every value is fresh then, and none before."""

    def __init__(self, axes: SteppedAxes, node_ids: list[int], clock: Callable[[], float]):
        """Parameters
        ----------
        axes : SteppedAxes
            What is stepped: ``emulator.direct.DirectAxes`` or anything with its ``step`` and readings.
        node_ids : list of int
            The node id each axis reports as.
        clock : callable
            The backend's clock, in seconds (the pure simulation's is simulated).
        """
        super().__init__(node_ids, clock)
        self.axes = axes
        self._codes = [0] * len(node_ids)
        self._enabled = [False] * len(node_ids)
        self._live = [False] * len(node_ids)       # enabled and the nodes OPERATIONAL
        self._operational = False
        for n in self.nodes:
            n.state = NmtState.PRE_OPERATIONAL

    def _set_operational(self, on: bool) -> None:
        self._operational = on
        for n in self.nodes:
            n.state = NmtState.OPERATIONAL if on else NmtState.PRE_OPERATIONAL

    def _start(self) -> None:
        self._set_operational(True)

    def _stop(self) -> None:
        self._set_operational(False)

    def _reset(self) -> None:
        self.axes.reset()
        self._set_operational(False)

    def _latch(self, cycle: int) -> float:
        axes, live, operational = self.axes, self._live, self._operational
        for i in range(len(live)):
            live[i] = self._enabled[i] and operational
        axes.step(self._codes, live)
        counts, positions, exact = axes.counts, axes.positions_mm, axes.exact
        for i, f in enumerate(self.feedback):
            f.count = counts[i]
            f.echo = cycle
            f.fresh = operational
            if exact:
                f.position_mm_exact = positions[i]
                f.has_exact = True
        return self.clock()

    def _collect(self, cycle: int, deadline_s: float) -> int:
        return len(self.feedback) if self._operational else 0

    def _output(self, axis: int, code: int, control: int, cycle: int) -> None:
        self._codes[axis] = code
        self._enabled[axis] = bool(control & CW_ENABLE)

    def _service(self, deadline_s: float) -> None:
        """Nothing to service: stepped axes send no heartbeats, emergencies or boot-ups."""
