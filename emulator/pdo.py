"""Configurable PDOs of a node: the communication and mapping records, the CiA 301 rules for
changing them by SDO, and their compiled frame layouts.

``canopen`` has no slave-side PDOs that act (its ``LocalNode`` sends no TPDO on SYNC and does not
write received RPDOs into its dictionary: ../shared/reference/canopen-notes.md), so the node keeps
its PDOs here and the SDO server only forwards reads and writes of 0x1400-0x15FF, 0x1600-0x17FF,
0x1800-0x19FF and 0x1A00-0x1BFF to ``PdoTable.read`` / ``write``.

Rules (CiA 301 7.5.2.35-38), each refusal an SDO abort code:

* changes only in PRE-OPERATIONAL (this device: dynamic mapping while OPERATIONAL is not offered):
  0x08000022 otherwise;
* the COB-ID's CAN identifier (bits 0-10) may change only while the PDO is not valid (bit 31 set,
  or set in the same write): 0x06090030; 29-bit identifiers (bit 29) and identifiers outside
  0x001-0x7FF are refused: 0x06090030;
* transmission types: RPDO 0-240, 254, 255; TPDO 0-240, 254, 255 (252/253, RTR, refused): 0x06090030;
* a mapping entry may be written only while the PDO is not valid and its count is 0: 0x06010000;
  the object must exist (0x06020000), be mappable in this direction (0x06040041: TPDOs map readable
  objects, RPDOs writable ones or the dummy entries 0x0002-0x0007), with the entry's length its
  length in bits, whole bytes (0x06040041);
* the count may be written only while the PDO is not valid (0x06010000), at most the entries
  (0x06090030), their bits at most 64 (0x06040042);
* a PDO made valid must have a frame of 1-8 bytes and an identifier no other PDO of the node uses
  (0x06090030).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from canopen import objectdictionary as od
from canopen.objectdictionary import datatypes as dt

COB_ID_NOT_VALID = 0x80000000
COB_ID_NO_RTR = 0x40000000
COB_ID_EXTENDED = 0x20000000
CAN_ID_MASK = 0x7FF

ABORT_UNSUPPORTED_ACCESS = 0x06010000
ABORT_NO_OBJECT = 0x06020000
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_MAPPING_LENGTH = 0x06040042
ABORT_VALUE_RANGE = 0x06090030
ABORT_NO_SUBINDEX = 0x06090011
ABORT_DEVICE_STATE = 0x08000022

STRUCT_CHARS = {dt.BOOLEAN: None, dt.INTEGER8: "b", dt.UNSIGNED8: "B", dt.INTEGER16: "h", dt.UNSIGNED16: "H",
                dt.INTEGER32: "i", dt.UNSIGNED32: "I", dt.REAL32: "f", dt.INTEGER64: "q", dt.UNSIGNED64: "Q",
                dt.REAL64: "d"}
DUMMY_TYPES = {0x0002: "b", 0x0003: "h", 0x0004: "i", 0x0005: "B", 0x0006: "H", 0x0007: "I"}
SYNC_TYPES_MAX = 240
EVENT_TYPES = (254, 255)


class PdoRefused(Exception):
    """An SDO write the PDO rules refuse; ``code`` is the abort code."""

    def __init__(self, code: int, why: str):
        super().__init__(f"0x{code:08X}: {why}")
        self.code = code


@dataclass
class PdoChannel:
    """One PDO: ``receive`` for an RPDO. ``layout`` and ``objects`` are compiled when it is valid."""
    receive: bool
    number: int                         # 1-based
    comm_index: int
    cob_raw: int
    transmission: int
    inhibit_100us: int
    event_timer_ms: int
    entries: list[int]
    count: int
    layout: struct.Struct | None = None
    objects: tuple[int, ...] = ()       # mapped indices (0 for a dummy), in frame order
    last_data: bytes = b""              # TPDO: what it sent last (event-driven change detection)
    last_event_s: float = field(default=-1e9)
    missed: int = 0                     # RPDO deadline: SYNCs without this PDO
    seen: bool = False                  # RPDO: received since the node became OPERATIONAL
    fresh: bool = False                 # RPDO: received since the last SYNC
    pending: bytes | None = None        # synchronous RPDO: the data to apply at the next SYNC
    syncs: int = 0                      # TPDO types 1-240: SYNCs since it was last sent
    getters: tuple = ()                 # TPDO: the node's value getter per mapped object (the node sets it)

    @property
    def valid(self) -> bool:
        """The channel is on (bit 31 of its COB-ID clear)."""
        return not self.cob_raw & COB_ID_NOT_VALID

    @property
    def cob_id(self) -> int:
        """Its 11-bit identifier."""
        return self.cob_raw & CAN_ID_MASK


def dictionary_variable(dictionary: od.ObjectDictionary, index: int, subindex: int) -> od.ODVariable | None:
    """The variable at ``index:subindex`` of ``dictionary``, or None."""
    if index not in dictionary:
        return None
    obj = dictionary[index]
    if isinstance(obj, od.ODVariable):
        return obj if subindex == 0 else None
    return obj.subindices.get(subindex)


class PdoTable:
    """Every PDO of a node, initialised from its dictionary's defaults (``driver.protocol.dictionary``)."""

    def __init__(self, dictionary: od.ObjectDictionary):
        self.dictionary = dictionary
        self.channels: dict[int, PdoChannel] = {}
        for comm in sorted(i for i in dictionary if 0x1400 <= i <= 0x15FF or 0x1800 <= i <= 0x19FF):
            rec, mapping = dictionary[comm], dictionary[comm + 0x200]
            count = mapping[0].default
            entries = [mapping[s].default for s in range(1, len(mapping))]
            subs = {s: rec[s].default for s in range(1, len(rec))}
            ch = PdoChannel(receive=comm < 0x1800, number=comm % 0x200 + 1, comm_index=comm,
                            cob_raw=subs[1], transmission=subs[2], inhibit_100us=subs.get(3, 0),
                            event_timer_ms=subs.get(5, 0), entries=entries, count=count)
            self._compile(ch)
            self.channels[comm] = ch
        self.receive = [c for c in self.channels.values() if c.receive]
        self.transmit = [c for c in self.channels.values() if not c.receive]
        self.version = 0                      # raised on every change (the node's routes follow it)

    # -- compiled layouts -------------------------------------------------------------------------
    def _layout(self, ch: PdoChannel, entries: list[int]) -> tuple[str, tuple[int, ...], int]:
        fmt, objects, bits = "<", [], 0
        for entry in entries:
            index, subindex, length = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
            bits += length
            if ch.receive and index in DUMMY_TYPES and subindex == 0:
                char = DUMMY_TYPES[index]
                if struct.calcsize("<" + char) * 8 != length:
                    raise PdoRefused(ABORT_NOT_MAPPABLE, f"dummy 0x{index:04X} is not {length} bits")
                fmt += char
                objects.append(0)
                continue
            var = dictionary_variable(self.dictionary, index, subindex)
            if var is None:
                raise PdoRefused(ABORT_NO_OBJECT, f"0x{index:04X}:{subindex} does not exist")
            direction = var.writable if ch.receive else var.readable
            char = STRUCT_CHARS.get(var.data_type)
            if not var.pdo_mappable or not direction or char is None:
                raise PdoRefused(ABORT_NOT_MAPPABLE, f"0x{index:04X}:{subindex} cannot be mapped to "
                                                     f"{'an RPDO' if ch.receive else 'a TPDO'}")
            if len(var) != length:
                raise PdoRefused(ABORT_NOT_MAPPABLE, f"0x{index:04X}:{subindex} has {len(var)} bits, not {length}")
            fmt += char
            objects.append(index)
        if bits > 64:
            raise PdoRefused(ABORT_MAPPING_LENGTH, f"{bits} bits mapped, a frame holds 64")
        return fmt, tuple(objects), bits

    def _compile(self, ch: PdoChannel) -> None:
        fmt, objects, _ = self._layout(ch, ch.entries[:ch.count])
        ch.layout, ch.objects = struct.Struct(fmt), objects
        ch.last_data = b""

    # -- SDO access ------------------------------------------------------------------------------
    def handles(self, index: int) -> bool:
        """``index`` is one of the communication or mapping records."""
        return index in self.channels or index - 0x200 in self.channels

    def _channel(self, index: int) -> tuple[PdoChannel, bool]:
        if index in self.channels:
            return self.channels[index], False
        return self.channels[index - 0x200], True

    def read(self, index: int, subindex: int) -> int:
        """Object ``index``:``subindex`` of the PDO communication or mapping parameters."""
        ch, is_mapping = self._channel(index)
        if is_mapping:
            return ch.count if subindex == 0 else ch.entries[subindex - 1]
        return {1: ch.cob_raw, 2: ch.transmission, 3: ch.inhibit_100us, 4: 0, 5: ch.event_timer_ms}[subindex]

    def write(self, index: int, subindex: int, value: int, pre_operational: bool) -> None:
        """Apply an SDO write (already type- and length-checked by the SDO server) or refuse it."""
        ch, is_mapping = self._channel(index)
        if not pre_operational:
            raise PdoRefused(ABORT_DEVICE_STATE, "PDOs are configured in PRE-OPERATIONAL")
        if is_mapping:
            self._write_mapping(ch, subindex, value)
        else:
            self._write_communication(ch, subindex, value)
        self.version += 1

    def _write_mapping(self, ch: PdoChannel, subindex: int, value: int) -> None:
        if ch.valid:
            raise PdoRefused(ABORT_UNSUPPORTED_ACCESS, f"PDO 0x{ch.comm_index:04X} is valid: set COB-ID bit 31 first")
        if subindex == 0:
            if value > len(ch.entries):
                raise PdoRefused(ABORT_VALUE_RANGE, f"count {value}: at most {len(ch.entries)}")
            fmt, objects, _ = self._layout(ch, ch.entries[:value])
            ch.count, ch.layout, ch.objects = value, struct.Struct(fmt), objects
            return
        if ch.count != 0:
            raise PdoRefused(ABORT_UNSUPPORTED_ACCESS, f"mapping 0x{ch.comm_index + 0x200:04X} is in use: "
                                                       "write 0 to sub-index 0 first")
        if value:
            self._layout(ch, [value])            # the entry on its own must be mappable
        ch.entries[subindex - 1] = value

    def _write_communication(self, ch: PdoChannel, subindex: int, value: int) -> None:
        if subindex == 1:
            can_id = value & CAN_ID_MASK
            if value & COB_ID_EXTENDED or value & 0x1FFFF800 or not can_id:
                raise PdoRefused(ABORT_VALUE_RANGE, f"COB-ID 0x{value:08X}: 11-bit identifiers 0x001-0x7FF only")
            becomes_valid = not value & COB_ID_NOT_VALID
            if ch.valid and becomes_valid and can_id != ch.cob_id:
                raise PdoRefused(ABORT_VALUE_RANGE, "COB-ID of a valid PDO: set bit 31 before changing it")
            if becomes_valid:
                if ch.layout is None or ch.layout.size == 0:
                    raise PdoRefused(ABORT_VALUE_RANGE, f"PDO 0x{ch.comm_index:04X} maps nothing")
                clash = [c for c in self.channels.values() if c is not ch and c.valid and c.cob_id == can_id]
                if clash:
                    raise PdoRefused(ABORT_VALUE_RANGE, f"COB-ID 0x{can_id:03X} is used by 0x{clash[0].comm_index:04X}")
            ch.cob_raw = value
            ch.last_data, ch.seen, ch.missed, ch.pending = b"", False, 0, None
        elif subindex == 2:
            if not (value <= SYNC_TYPES_MAX or value in EVENT_TYPES):
                raise PdoRefused(ABORT_VALUE_RANGE, f"transmission type {value}: 0-240, 254 or 255")
            ch.transmission = value
        elif subindex == 3:
            ch.inhibit_100us = value
        elif subindex == 5:
            ch.event_timer_ms = value
        elif subindex != 4:
            raise PdoRefused(ABORT_NO_SUBINDEX, f"0x{ch.comm_index:04X} has no sub-index {subindex}")


class PdoRuntime:
    """What a node does with its configurable PDOs in the cycle: the valid ones sorted by what the
    cycle does with them, each TPDO's value getters (``getters``: object index -> callable), and
    sending. Recompiled after every configuration change (``compile``); ``reset`` goes back to the
    dictionary's defaults (NMT reset communication). ``is_default``: the configuration is the
    dictionary's own, so a profile may keep a precompiled fast path for it."""

    def __init__(self, dictionary: od.ObjectDictionary, send, getters: dict):
        self.dictionary = dictionary
        self._send = send
        self.getters = getters
        self._defaults = self._signature(PdoTable(dictionary))
        self.reset()

    @staticmethod
    def _signature(table: PdoTable) -> tuple:
        return tuple((c.cob_raw, c.transmission, c.event_timer_ms, c.count, tuple(c.entries))
                     for c in table.channels.values())

    def reset(self) -> None:
        """Back to the dictionary's default PDOs."""
        self.table = PdoTable(self.dictionary)
        self.compile()

    def compile(self) -> None:
        """Build each channel's packer and getters from its mapping (after a change)."""
        zero = (lambda: 0)
        t = self.table
        for ch in t.transmit:
            ch.getters = tuple(self.getters.get(i, zero) for i in ch.objects)
        self.receive = [ch for ch in t.receive if ch.valid]
        self.sync_tx = [ch for ch in t.transmit if ch.valid and ch.transmission <= SYNC_TYPES_MAX]
        self.event_tx = [ch for ch in t.transmit if ch.valid and ch.transmission > SYNC_TYPES_MAX]
        self.is_default = self._signature(t) == self._defaults

    def write(self, index: int, subindex: int, value: int, pre_operational: bool) -> int | None:
        """An SDO write of a PDO record: None when applied (and recompiled), else the abort code."""
        try:
            self.table.write(index, subindex, value, pre_operational)
        except PdoRefused as e:
            return e.code
        self.compile()
        return None

    @staticmethod
    def frame(ch: PdoChannel) -> bytes:
        """The data of transmit channel ``ch`` now."""
        return ch.layout.pack(*[g() for g in ch.getters])

    def send_sync(self) -> None:
        """At a SYNC: TPDOs of type n every n-th SYNC, type 0 when what they carry changed."""
        for ch in self.sync_tx:
            t = ch.transmission
            if t:
                ch.syncs += 1
                if ch.syncs < t:
                    continue
                ch.syncs = 0
            data = self.frame(ch)
            if t or data != ch.last_data:
                self._send(ch.cob_id, data)
                ch.last_data = data

    def send_events(self, now_s: float, timers: bool = False) -> None:
        """Event-driven TPDOs (254/255): on a change of what they carry, or when their event timer ran out."""
        for ch in self.event_tx:
            data = self.frame(ch)
            due = timers and ch.event_timer_ms and now_s - ch.last_event_s >= ch.event_timer_ms * 1e-3
            if data != ch.last_data or due:
                self._send(ch.cob_id, data)
                ch.last_data, ch.last_event_s = data, now_s
