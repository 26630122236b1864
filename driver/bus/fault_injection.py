"""A fault-injecting wrapper around any python-can bus, for testing what the system does with a bad bus.

``FaultBus(inner, drop=0.01, seed=1)`` passes frames both ways through ``inner`` and, at the given
rates (probability per frame), drops them, delays them (held back for ``delay_frames`` later frames),
duplicates them, reorders them (swaps with the next one) or corrupts their length (one byte cut off).
An outage (``outage(start_s, duration_s)``) drops everything in a time window. Every injected fault is
counted in ``stats`` and reported to ``on_fault(kind, direction, msg)`` (for the log). Seeded:
the same seed and the same traffic give the same faults.
"""

from __future__ import annotations

import random
import time
from collections import deque
from typing import Callable

import can
from can.bus import BusABC

FAULTS = ("drop", "delay", "duplicate", "reorder", "corrupt")


class FaultBus(BusABC):
    """A python-can bus over ``inner`` that drops, delays, duplicates, reorders or corrupts frames, each
    at its rate, and cuts the bus off during outages; every fault is counted in ``stats`` and reported
    to ``on_fault(kind, direction, msg)``. Seeded, so a fault pattern can be repeated."""

    def __init__(self, inner: can.BusABC, *, drop: float = 0.0, delay: float = 0.0, duplicate: float = 0.0,
                 reorder: float = 0.0, corrupt: float = 0.0, delay_frames: int = 3, seed: int = 0,
                 directions: tuple[str, ...] = ("tx", "rx"), clock: Callable[[], float] = time.monotonic,
                 on_fault: Callable[[str, str, can.Message], None] | None = None):
        rates = {"drop": drop, "delay": delay, "duplicate": duplicate, "reorder": reorder, "corrupt": corrupt}
        for name, rate in rates.items():
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"{name} rate {rate!r}: must be in [0, 1]")
        self.inner = inner
        self.rates = rates
        self.delay_frames = delay_frames
        self.directions = set(directions)
        self.clock = clock
        self.on_fault = on_fault
        self.rng = random.Random(seed)
        self.stats = {f"{d}_{k}": 0 for d in ("tx", "rx") for k in (*FAULTS, "outage")}
        self._outages: list[tuple[float, float, frozenset[str]]] = []
        self._held: dict[str, deque] = {"tx": deque(), "rx": deque()}      # delayed: [frames left, msg]
        self._rx_ready: deque[can.Message] = deque()
        self.channel_info = f"fault injection over {getattr(inner, 'channel_info', inner)}"
        super().__init__(channel=getattr(inner, "channel", None))

    def outage(self, start_s: float, duration_s: float, directions: tuple[str, ...] = ("tx", "rx")) -> None:
        """Drop every frame in ``directions`` (default both ways: the bus cut off) from ``start_s`` for
        ``duration_s`` (on ``clock``); ``("rx",)`` loses only what the nodes send (their feedback)."""
        bad = set(directions) - {"tx", "rx"}
        if bad or not directions:
            raise ValueError(f"outage directions {directions!r}: must be 'tx' and/or 'rx'")
        self._outages.append((start_s, start_s + duration_s, frozenset(directions)))

    # -- the faults ----------------------------------------------------------------------------
    def _fault(self, kind: str, direction: str, msg: can.Message) -> None:
        self.stats[f"{direction}_{kind}"] += 1
        if self.on_fault is not None:
            self.on_fault(kind, direction, msg)

    def _in_outage(self, direction: str) -> bool:
        now = self.clock()
        return any(a <= now < b and direction in dirs for a, b, dirs in self._outages)

    def _filter(self, msg: can.Message, direction: str) -> list[can.Message]:
        """What goes on instead of ``msg``: nothing, it, it twice, a corrupted copy, or delayed ones."""
        out: list[can.Message] = []
        held = self._held[direction]
        for item in list(held):                   # release delayed frames whose time has come
            item[0] -= 1
            if item[0] <= 0:
                held.remove(item)
                out.append(item[1])
        if self._in_outage(direction):
            self._fault("outage", direction, msg)
            return out
        if direction not in self.directions:
            return out + [msg]
        r = self.rng.random
        rates = self.rates
        if r() < rates["drop"]:
            self._fault("drop", direction, msg)
            return out
        if r() < rates["corrupt"] and len(msg.data) > 0:
            self._fault("corrupt", direction, msg)
            msg = can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                              is_extended_id=msg.is_extended_id, data=bytes(msg.data)[:-1], is_rx=msg.is_rx)
        if r() < rates["delay"]:
            self._fault("delay", direction, msg)
            held.append([self.delay_frames, msg])
            return out
        if r() < rates["reorder"]:
            self._fault("reorder", direction, msg)
            held.append([1, msg])                 # goes out after the next frame
            return out
        out.append(msg)
        if r() < rates["duplicate"]:
            self._fault("duplicate", direction, msg)
            out.append(msg)
        return out

    # -- BusABC --------------------------------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` through the faults of the ``tx`` direction (dropped, corrupted, delayed ...) to the
        inner bus (``timeout`` as python-can's).
        """
        for m in self._filter(msg, "tx"):
            self.inner.send(m, timeout)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame the faults let through that matches ``can_filters``, waiting at most ``timeout``
        on the injected clock. Overrides ``BusABC.recv``, which measures its timeout on the wall clock:
        under a simulated clock that would wait again after every empty wait of the inner bus."""
        deadline = None if timeout is None else self.clock() + timeout
        while True:
            left = None if deadline is None else max(0.0, deadline - self.clock())
            msg, _ = self._recv_internal(left)
            if msg is None or self._matches_filters(msg):
                return msg

    def _recv_internal(self, timeout: float | None):
        """One frame from the inner bus through the faults (a duplicate waits in ``_rx_ready``), or
        None after ``timeout`` on the injected clock."""
        deadline = None if timeout is None else self.clock() + timeout
        while not self._rx_ready:
            left = None if deadline is None else max(0.0, deadline - self.clock())
            msg = self.inner.recv(left)
            if msg is None:
                return None, False
            self._rx_ready.extend(self._filter(msg, "rx"))
            if deadline is not None and self.clock() >= deadline and not self._rx_ready:
                return None, False
        return self._rx_ready.popleft(), False

    def shutdown(self) -> None:
        """Shut the inner bus down too."""
        if not self._is_shutdown:
            self.inner.shutdown()
            super().shutdown()


def parse_spec(text: str) -> dict:
    """``drop=0.01,duplicate=0.001,seed=3,outage=2.0:0.02`` -> FaultBus keyword arguments (+ outages)."""
    out: dict = {"outages": []}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, eq, value = part.partition("=")
        try:
            if key in FAULTS:
                out[key] = float(value)
            elif key == "seed":
                out["seed"] = int(value)
            elif key == "outage":
                start, _, duration = value.partition(":")
                out["outages"].append((float(start), float(duration)))
            else:
                raise KeyError(key)
        except (ValueError, KeyError):
            raise ValueError(f"fault spec {part!r}: expected drop|delay|duplicate|reorder|corrupt=RATE, seed=N "
                             "or outage=START_S:DURATION_S") from None
    return out
