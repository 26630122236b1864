"""An emulator wired straight to the driver inside one process: no OS bus, no threads.

``LoopbackBus`` is a python-can bus for the driver whose frames go synchronously into an in-process
``Emulator``; what the emulator sends back is queued for the driver's next ``recv``. Everything runs
on the injected clock, so it is deterministic and as fast as the code itself: the pure-simulation
path of lockstep runs and the rig of the unit tests. The frames are the real protocol frames.

With a simulated clock (one with an ``advance(dt)`` method) time is what the bus makes it: each
SYNC advances it one period (the emulated plant's time is SYNC time), and waiting in ``recv`` with
nothing to receive advances it by the wait, so heartbeats and timeouts happen as they would.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any, Callable

import can
from can.bus import BusABC

from driver.protocol import ids
from machine.model import Machine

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
                 receive_own_messages: bool = False, advance_on_sync: bool = True, **kwargs: Any):
        self._rx: deque[can.Message] = deque()
        self._clock = clock
        self._advance = getattr(clock, "advance", None)
        self._advance_on_sync = advance_on_sync      # False: the caller moves time per cycle itself
        self._period_s = machine.period_s
        self.channel_info = "loopback (driver side)"
        self.emulator = Emulator(_EmulatorSide(self._rx), machine, clock)
        self.connected = True            # False: frames vanish both ways (an emulator that died)
        self.sent: list[can.Message] | None = None   # set to a list to capture the driver's frames
        self._own = receive_own_messages
        super().__init__(channel="loopback", **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Hand ``msg`` to the in-process emulator, which handles it now (a SYNC first advances a
        simulated clock by a period when the bus was built to); its answers are queued for ``recv``.
        ``timeout`` is not used."""
        if self.sent is not None:
            self.sent.append(msg)
        if self._own:
            self._rx.append(msg)
        if self._advance is not None and self._advance_on_sync and msg.arbitration_id == ids.SYNC_ID:
            self._advance(self._period_s)
        if self.connected:
            self.emulator.handle(msg, self._clock())

    def shutdown(self) -> None:
        """Shut the bus down, and the emulator's side of it."""
        if not self._is_shutdown:
            self.emulator.bus.shutdown()
            super().shutdown()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Never blocks; applies ``can_filters``. On a simulated clock an empty wait lets ``timeout`` pass
        (in steps up to the emulator's next timer, so a heartbeat due within the wait arrives).

        Overrides ``BusABC.recv`` because that measures the timeout on the wall clock, and this bus
        lives on the injected one: with a simulated clock ``BusABC.recv`` would call
        ``_recv_internal`` again and again, each call letting another ``timeout`` of simulated time pass."""
        end = None if not timeout or self._advance is None else self._clock() + timeout
        while True:
            msg = self._recv_internal(0.0)[0]
            while msg is None and end is not None and self._clock() < end:
                step = min(end, self.emulator.next_heartbeat_s) - self._clock()
                self._advance(max(step, 0.0))
                msg = self._recv_internal(0.0)[0]
                if step <= 0:
                    break
            if msg is None or self._matches_filters(msg):
                return msg

    def _recv_internal(self, timeout: float | None):
        """What the emulator has answered so far, after running its timers (never waits)."""
        if self.connected:
            now = self._clock()
            self.emulator.poll_timers(now)
            if not self._rx:
                self.emulator.check_sync_timeout(now)
        else:
            self._rx.clear()
        if self._rx:
            return self._rx.popleft(), False
        return None, False
