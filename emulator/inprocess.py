"""The emulator behind python-can's ``virtual`` bus in the same process and thread.

``PumpedVirtualBus`` is the driver's bus: frames go through a real python-can ``virtual`` channel
(its queues, its copies), and the emulator, listening on the same channel, is run ("pumped") in the
caller's thread whenever the driver sends or waits, instead of in a thread of its own: CPython would
otherwise pay a GIL hand-over and a thread wake-up for every frame.
"""

from __future__ import annotations

import itertools
import time
from typing import Any, Callable

import can
from can.bus import BusABC

from machine.model import Machine

from .server import Emulator

_channels = itertools.count()


class PumpedVirtualBus(BusABC):
    """The driver's bus: a python-can ``virtual`` channel with an ``Emulator`` on it that runs in the
    caller's thread whenever the driver sends or receives (see the module docstring)."""

    def __init__(self, machine: Machine, clock: Callable[[], float] = time.monotonic, **kwargs: Any):
        channel = f"pumped-{next(_channels)}"
        self.channel_info = f"virtual channel {channel!r} with an in-process emulator"
        self._inner = can.Bus(interface="virtual", channel=channel)
        self._emulator_bus = can.Bus(interface="virtual", channel=channel)
        self.emulator = Emulator(self._emulator_bus, machine, clock)
        self._sent = 0                     # frames sent since the emulator last ran
        super().__init__(channel=channel, **kwargs)

    def _pump(self) -> None:
        """Let the emulator handle every frame sent to it (exactly as many as were sent)."""
        emu_recv = self._emulator_bus.recv
        handle = self.emulator.handle
        for _ in range(self._sent):
            msg = emu_recv(0.0)
            if msg is None:
                break
            handle(msg)
        self._sent = 0
        self.emulator.poll_timers()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` to the emulator's side (``timeout`` is not used); the emulator handles it when
        the driver next receives."""
        self._inner.send(msg)
        self._sent += 1

    def _recv_internal(self, timeout: float | None):
        """Run the emulator on what was sent to it, then take what it answered (never waits itself:
        ``BusABC.recv`` repeats this, and so the pumping, until its timeout)."""
        if self._sent:
            self._pump()
        else:
            self.emulator.poll_timers()
        return self._inner.recv(0.0), False

    def shutdown(self) -> None:
        """Shut the bus down, and the emulator's side of it."""
        if not self._is_shutdown:
            self._inner.shutdown()
            self._emulator_bus.shutdown()
            super().shutdown()
