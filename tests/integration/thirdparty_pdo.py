"""What the third-party stand-ins (``thirdparty_drive``, ``thirdparty_io``) share around python
``canopen``'s ``LocalNode``: PDOs as CiA 301 has them, read back from the node's own object
dictionary after every configuration write (RPDOs of type 0-240 applied at the next SYNC, 254/255 at
once; TPDOs of type n sent every n-th SYNC, 254/255 on a change or, with an event timer, when it runs
out). Written here from CiA 301, sharing nothing with ``emulator/``."""

from __future__ import annotations

import signal
import struct
import sys
import time

import canopen
from canopen.objectdictionary import datatypes as dt

CHARS = {dt.INTEGER8: "b", dt.UNSIGNED8: "B", dt.INTEGER16: "h", dt.UNSIGNED16: "H", dt.INTEGER32: "i",
         dt.UNSIGNED32: "I"}


class LocalPdoApp:
    """A ``LocalNode`` from ``eds`` with its PDOs; a subclass gives ``values()`` (object key ->
    value for its TPDOs), ``set_object(key, value)`` (an RPDO's or SDO's write) and ``cycle()`` (what
    happens at a SYNC between the RPDOs and the TPDOs). Object keys are (index, sub-index)."""

    PDOS = 4

    def __init__(self, network: canopen.Network, node_id: int, eds: str):
        self.node = canopen.LocalNode(node_id, eds)
        network.add_node(self.node)
        self.network = network
        self.od = self.node.object_dictionary
        self.pending: dict[int, bytes] = {}
        self.subscribed: list[int] = []
        self.rx: dict[int, tuple] = {}
        self.tx: list[list] = []
        self.dirty = True
        network.subscribe(0x80, self.on_sync)
        self._layouts()

    def _u(self, index: int, sub: int) -> int:
        return int.from_bytes(self.node.get_data(index, sub), "little")

    def _has(self, index: int) -> bool:
        return index in self.od

    def _layout(self, mapping: int) -> tuple[struct.Struct, list[tuple[int, int]]]:
        fmt, objects = "<", []
        for sub in range(1, self._u(mapping, 0) + 1):
            entry = self._u(mapping, sub)
            index, subindex = entry >> 16, (entry >> 8) & 0xFF
            obj = self.od[index]
            var = obj[subindex] if subindex or not isinstance(obj, canopen.objectdictionary.ODVariable) else obj
            fmt += CHARS[var.data_type]
            objects.append((index, subindex))
        return struct.Struct(fmt), objects

    def _layouts(self) -> None:
        for can_id in self.subscribed:
            self.network.unsubscribe(can_id, self.on_rpdo)
        self.rx, self.tx, self.subscribed = {}, [], []
        for k in range(self.PDOS):
            if self._has(0x1400 + k):
                cob = self._u(0x1400 + k, 1)
                if not cob & 0x80000000:
                    self.rx[cob & 0x7FF] = (self._u(0x1400 + k, 2), *self._layout(0x1600 + k))
            if self._has(0x1800 + k):
                cob = self._u(0x1800 + k, 1)
                if not cob & 0x80000000:
                    timer = self._u(0x1800 + k, 5) if 5 in self.od[0x1800 + k] else 0
                    self.tx.append([cob & 0x7FF, self._u(0x1800 + k, 2), *self._layout(0x1A00 + k), 0, b"", timer, 0.0])
        for can_id in self.rx:
            self.network.subscribe(can_id, self.on_rpdo)
            self.subscribed.append(can_id)
        self.dirty = False

    def pdo_written(self, index: int) -> bool:
        """An SDO write of a PDO record: the layouts are read back at the next frame."""
        if 0x1400 <= index <= 0x1BFF:
            self.dirty = True
            return True
        return False

    def _apply(self, can_id: int, data: bytes) -> None:
        _, layout, objects = self.rx[can_id]
        for key, value in zip(objects, layout.unpack(data)):
            self.set_object(key, value)

    def on_rpdo(self, can_id: int, data, timestamp) -> None:
        if self.node.nmt.state != "OPERATIONAL" or can_id not in self.rx:
            return
        kind, layout, _ = self.rx[can_id]
        if len(data) != layout.size:
            return
        if kind <= 240:
            self.pending[can_id] = bytes(data)
        else:
            self._apply(can_id, bytes(data))

    def on_sync(self, can_id: int, data, timestamp) -> None:
        if self.dirty:
            self._layouts()
        if self.node.nmt.state != "OPERATIONAL":
            return
        for cob, data_ in list(self.pending.items()):
            self._apply(cob, data_)
        self.pending.clear()
        self.cycle()
        self.send_tpdos(sync=True)

    def send_tpdos(self, sync: bool) -> None:
        """At a SYNC (``sync``) the synchronous TPDOs and the changed event-driven ones; between SYNCs
        the event-driven ones whose event timer ran out."""
        values = self.values()
        now = time.monotonic()
        for pdo in self.tx:
            cob, kind, layout, objects, count, last, timer_ms, sent_s = pdo
            frame = layout.pack(*[values.get(key, 0) for key in objects])
            if kind <= 240:
                if not sync:
                    continue
                pdo[4] = count = count + 1
                if kind == 0 or count < kind:
                    continue
                pdo[4] = 0
            elif frame == last and not (timer_ms and now - sent_s >= timer_ms * 1e-3):
                continue
            pdo[5], pdo[7] = frame, now
            self.network.send_message(cob, frame)

    # -- what a subclass gives ------------------------------------------------------------------
    def values(self) -> dict[tuple[int, int], int]:
        return {}

    def set_object(self, key: tuple[int, int], value: int) -> None:
        """An RPDO's or an SDO's write of ``key``."""

    def cycle(self) -> None:
        """What happens at a SYNC, after the RPDOs of the cycle before are applied."""


def serve(network: canopen.Network, devices: list[LocalPdoApp]) -> int:
    """Boot the devices (boot-up message, PRE-OPERATIONAL, heartbeat), say "ready" on stderr, serve
    until SIGTERM or SIGINT, then stop the heartbeats and leave the bus."""
    for d in devices:
        d.node.nmt.state = "INITIALISING"              # boot-up message
        d.node.nmt.state = "PRE-OPERATIONAL"           # and the heartbeat of 0x1017
    stop = []
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    print("ready", file=sys.stderr, flush=True)
    while not stop:
        time.sleep(0.05)
    for d in devices:
        d.node.nmt.stop_heartbeat()
    network.disconnect()
    return 0
