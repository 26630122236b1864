"""An emulator wired straight to the driver inside one process: no OS bus, no threads.

``LoopbackBus`` is a python-can bus for the driver whose frames go synchronously into an in-process
``Emulator``; what the emulator sends back is queued for the driver's next ``recv``. Everything runs
on the injected clock, so it is deterministic and as fast as the code itself: the pure-simulation
path of lockstep runs and the rig of the unit tests. The frames are the real protocol frames.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any, Callable

import can
from can.bus import BusABC

from motioncard.machine import Machine

from .server import Emulator


class _EmulatorSide(BusABC):
    def __init__(self, outbox: deque):
        self._outbox = outbox
        self.channel_info = "loopback (emulator side)"
        super().__init__(channel="loopback")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._outbox.append(msg)

    def _recv_internal(self, timeout: float | None):
        return None, False


class LoopbackBus(BusABC):
    """The driver's side. ``emulator`` is the in-process emulator behind it."""

    def __init__(self, machine: Machine, clock: Callable[[], float] = time.monotonic, *,
                 receive_own_messages: bool = False, **kwargs: Any):
        self._rx: deque[can.Message] = deque()
        self._clock = clock
        self.channel_info = "loopback (driver side)"
        self.emulator = Emulator(_EmulatorSide(self._rx), machine, clock)
        self.connected = True            # False: frames vanish both ways (an emulator that died)
        self.sent: list[can.Message] | None = None   # set to a list to capture the driver's frames
        self._own = receive_own_messages
        super().__init__(channel="loopback", **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.sent is not None:
            self.sent.append(msg)
        if self._own:
            self._rx.append(msg)
        if self.connected:
            self.emulator.handle(msg, self._clock())

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Never waits: on a simulated clock nothing can arrive while the caller waits."""
        return self._recv_internal(timeout)[0]

    def _recv_internal(self, timeout: float | None):
        if self.connected:
            self.emulator.poll_timers(self._clock())
        else:
            self._rx.clear()
        if self._rx:
            return self._rx.popleft(), False
        return None, False
