"""Identifying and configuring CANopen nodes by SDO, before a run (never in the cycle).

``read_identity`` reads what ``motioncard probe`` shows and the driver checks: device type (0x1000),
identity (0x1018:1-4), SYNC counter overflow (0x1019, optional). ``configure_cia402_drive`` sets a
CiA 402 drive up for the 1 ms scheduler in CSV, following the CiA 301 remapping procedure (PDO
invalid by COB-ID bit 31, mapping count 0, the entries, the count, valid again). Objects that many
real drives lack or keep read-only (0x1006, 0x1019, 0x60C2, the RPDO deadline 0x1400:05, TPDO2-4)
are optional: absent (0x06020000, 0x06090011) or read-only (0x06010002) is noted, not fatal; a
read-only value that already says what we want is fine. Every other refusal is an error that names
the node, the object and the abort code.
"""

from __future__ import annotations

import struct

from driver.protocol import cia402, ids
from driver.protocol.dictionary import DEVICE_TYPE_CARD, PRODUCT_CARD
from driver.protocol.sdo import ABORT_CODES, SdoAbort
from machine.errors import DeviceError
from machine.model import Profile

OPTIONAL_ABORTS = (0x06020000, 0x06090011, 0x06010002)
NOT_VALID = 0x80000000
CSV = int(cia402.Mode.CYCLIC_SYNCHRONOUS_VELOCITY)


def u32(data: bytes | None) -> int | None:
    """An SDO upload's bytes as the UNSIGNED32 they hold (shorter answers zero-padded); None stays None."""
    return None if data is None else int.from_bytes(data[:4].ljust(4, b"\0"), "little")


def i32(data: bytes) -> int:
    """An SDO upload's bytes as the INTEGER32 they hold (shorter answers zero-padded)."""
    return int.from_bytes(data[:4].ljust(4, b"\0"), "little", signed=True)


def profile_of(device_type: int, product: int | None) -> Profile | None:
    """The profile of a device from its device type 0x1000 and product code 0x1018:2: CIA402 for a
    CiA 402 device, CARD for motioncard's card node, None for anything else."""
    if device_type & 0xFFFF == cia402.PROFILE_NUMBER:
        return Profile.CIA402
    if device_type == DEVICE_TYPE_CARD and product == PRODUCT_CARD:
        return Profile.CARD
    return None


def read_identity(backend, axis: int, timeout_s: float = 0.5) -> dict | None:
    """Device type, identity and SYNC counter overflow of ``axis``'s node; None when it does not
    answer SDO at all. Optional objects that are absent read as None."""
    device_type = u32(backend.sdo_upload(axis, 0x1000, 0, timeout_s))
    if device_type is None:
        return None
    info = {"node_id": backend.node_ids[axis], "device_type": device_type}
    for sub, name in ((1, "vendor_id"), (2, "product_code"), (3, "revision"), (4, "serial")):
        info[name] = _optional(lambda: u32(backend.sdo_upload(axis, 0x1018, sub, timeout_s)))
    overflow = _optional(lambda: backend.sdo_upload(axis, 0x1019, 0, timeout_s))
    info["sync_counter_overflow"] = overflow[0] if overflow else 0
    info["profile"] = profile_of(device_type, info["product_code"])
    return info


def read_mapping(backend, axis: int, comm_index: int, timeout_s: float = 0.5) -> dict | None:
    """COB-ID, validity, transmission type and mapped objects of one PDO (None when it is absent)."""
    cob = _optional(lambda: u32(backend.sdo_upload(axis, comm_index, 1, timeout_s)))
    if cob is None:
        return None
    kind = _optional(lambda: backend.sdo_upload(axis, comm_index, 2, timeout_s))
    count = _optional(lambda: backend.sdo_upload(axis, comm_index + 0x200, 0, timeout_s))
    entries = []
    for sub in range(1, (count[0] if count else 0) + 1):
        entries.append(u32(backend.sdo_upload(axis, comm_index + 0x200, sub, timeout_s)))
    return {"cob_id": cob & 0x7FF, "valid": not cob & NOT_VALID, "transmission": kind[0] if kind else None,
            "objects": [f"0x{e >> 16:04X}:{(e >> 8) & 0xFF}/{e & 0xFF}" for e in entries if e is not None]}


def _optional(read):
    try:
        return read()
    except SdoAbort as e:
        if e.code in OPTIONAL_ABORTS:
            return None
        raise


def _fail(node_id: int, what: str) -> DeviceError:
    return DeviceError(f"node {node_id}: {what}")


def _write(backend, axis: int, index: int, sub: int, fmt: str, value: int, timeout_s: float,
           optional: bool = False) -> str | None:
    """One expedited download; for an optional object, return why it was skipped instead of failing."""
    node_id = backend.node_ids[axis]
    try:
        if not backend.sdo_download(axis, index, sub, struct.pack(fmt, value), timeout_s):
            raise _fail(node_id, f"no SDO answer writing 0x{index:04X}:{sub}")
        return None
    except SdoAbort as e:
        if optional and e.code in OPTIONAL_ABORTS:
            if e.code == 0x06010002:
                current = backend.sdo_upload(axis, index, sub, timeout_s)
                if current is not None and current[:struct.calcsize(fmt)] == struct.pack(fmt, value):
                    return None                           # read-only, and already what we want
            return f"0x{index:04X}:{sub} {ABORT_CODES.get(e.code, hex(e.code))}"
        raise _fail(node_id, f"refused writing 0x{index:04X}:{sub} = {value} "
                             f"(abort 0x{e.code:08X}: {ABORT_CODES.get(e.code, 'unknown code')})") from None


def _map_pdo(backend, axis: int, comm: int, cob_id: int, entries: list[int], timeout_s: float) -> None:
    """The CiA 301 procedure: invalid, count 0, entries, count, transmission type 1, valid."""
    _write(backend, axis, comm, 1, "<I", cob_id | NOT_VALID, timeout_s)
    _write(backend, axis, comm + 0x200, 0, "<B", 0, timeout_s)
    for sub, entry in enumerate(entries, start=1):
        _write(backend, axis, comm + 0x200, sub, "<I", entry, timeout_s)
    _write(backend, axis, comm + 0x200, 0, "<B", len(entries), timeout_s)
    _write(backend, axis, comm, 2, "<B", 1, timeout_s)
    _write(backend, axis, comm, 1, "<I", cob_id, timeout_s)


def configure_cia402_drive(backend, axis: int, period_s: float, deadline_ms: int, deadline_s: float,
                           timeout_s: float = 0.5) -> dict:
    """Identify ``axis``'s node (waiting for it until ``deadline_s`` on the backend clock) and set
    it up for CSV (module docstring of ``driver.card.cia402_backend``); return its identity with the
    skipped optional settings under ``"skipped"``."""
    node_id = backend.node_ids[axis]
    info = None
    while info is None:
        info = read_identity(backend, axis, timeout_s)
        if info is None and backend.clock() >= deadline_s:
            raise _fail(node_id, "does not answer SDO (no CANopen device, or not booted)")
    if info["profile"] is not Profile.CIA402:
        raise _fail(node_id, f"device type 0x{info['device_type']:08X} is not a CiA 402 drive (low word "
                             f"0x0192); set its axis's `profile` in the machine file to what it is")
    modes = _optional(lambda: u32(backend.sdo_upload(axis, 0x6502, 0, timeout_s)))
    if modes is not None and not modes & cia402.supported_mode_bit(cia402.Mode.CYCLIC_SYNCHRONOUS_VELOCITY):
        raise _fail(node_id, f"supported drive modes 0x{modes:08X} (0x6502) lack cyclic synchronous velocity")
    rpdo, tpdo = ids.cob_id(ids.RPDO1_BASE, node_id), ids.cob_id(ids.TPDO1_BASE, node_id)
    _map_pdo(backend, axis, 0x1400, rpdo, [0x60400010, 0x60FF0020], timeout_s)
    _map_pdo(backend, axis, 0x1800, tpdo, [0x60410010, 0x60640020], timeout_s)
    skipped = [s for s in (
        _write(backend, axis, 0x1400, 5, "<H", deadline_ms, timeout_s, optional=True),
        *(_disable(backend, axis, 0x1800 + k, timeout_s) for k in (1, 2, 3)),
        _write(backend, axis, 0x1006, 0, "<I", int(round(period_s * 1e6)), timeout_s, optional=True),
        _write(backend, axis, 0x60C2, 1, "<B", int(round(period_s * 1e3)), timeout_s, optional=True),
        _write(backend, axis, 0x60C2, 2, "<b", -3, timeout_s, optional=True),
    ) if s]
    _write(backend, axis, 0x6060, 0, "<b", CSV, timeout_s)
    watched = backend.watch_master(axis)
    info["skipped"] = skipped + ([watched] if watched else [])
    return info


def _disable(backend, axis: int, comm: int, timeout_s: float) -> str | None:
    """Invalidate a TPDO the scheduler does not read (bus load); absent or fixed is fine."""
    cob = _optional(lambda: u32(backend.sdo_upload(axis, comm, 1, timeout_s)))
    if cob is None or cob & NOT_VALID:
        return None
    return _write(backend, axis, comm, 1, "<I", cob | NOT_VALID, timeout_s, optional=True)


def restore_card_layout(backend, axis: int, defaults, timeout_s: float = 0.5) -> list[str]:
    """Put a card node's PDOs back to the card layout of ``defaults`` (its object dictionary) where
    another master remapped them (the driver's codec speaks only that layout): identifier,
    transmission type and mapping; whether each PDO is on stays the node's. Return what it
    rewrote; a PDO already as the dictionary says is left alone."""
    rewritten = []
    for comm in sorted(i for i in defaults if 0x1400 <= i <= 0x15FF or 0x1800 <= i <= 0x19FF):
        rec, mapping = defaults[comm], defaults[comm + 0x200]
        want = {"cob": rec[1].default, "type": rec[2].default, "count": mapping[0].default,
                "entries": [mapping[k].default for k in range(1, mapping[0].default + 1)]}
        have = {"cob": u32(backend.sdo_upload(axis, comm, 1, timeout_s)),
                "type": (backend.sdo_upload(axis, comm, 2, timeout_s) or b"\0")[0],
                "count": (backend.sdo_upload(axis, comm + 0x200, 0, timeout_s) or b"\0")[0]}
        have["entries"] = [u32(backend.sdo_upload(axis, comm + 0x200, k, timeout_s)) for k in range(1, have["count"] + 1)]
        if have["cob"] is None:
            continue                              # no such PDO on this node
        # the layout, not whether the PDO is on: a node sends its exact position (TPDO2) or not by
        # its own machine (an emulator started with --no-quantization), which the driver follows
        valid = not have["cob"] & NOT_VALID
        have["cob"] &= ~NOT_VALID
        want["cob"] &= ~NOT_VALID
        if have == want:
            continue
        _write(backend, axis, comm, 1, "<I", want["cob"] | NOT_VALID, timeout_s)
        _write(backend, axis, comm + 0x200, 0, "<B", 0, timeout_s)
        for k, entry in enumerate(want["entries"], start=1):
            _write(backend, axis, comm + 0x200, k, "<I", entry, timeout_s)
        _write(backend, axis, comm + 0x200, 0, "<B", want["count"], timeout_s)
        _write(backend, axis, comm, 2, "<B", want["type"], timeout_s)
        if valid:
            _write(backend, axis, comm, 1, "<I", want["cob"], timeout_s)
        rewritten.append(f"0x{comm:04X}")
    return rewritten


def write_optional(backend, axis: int, index: int, sub: int, fmt: str, value: int, timeout_s: float = 0.5) -> str | None:
    """Write an object the node may lack: None when written (or already so), else why not."""
    return _write(backend, axis, index, sub, fmt, value, timeout_s, optional=True)


POSITION_OBJECTS = {Profile.CARD: 0x2010, Profile.CIA402: 0x6064, Profile.CIA406: 0x6004}     # encoder count / position actual value (INTEGER32)


def read_position_counts(backend, axis: int, profile: str, timeout_s: float = 0.5) -> int:
    """The position ``axis``'s node reports now, in counts, by SDO (card 0x2010, CiA 402 0x6064, CiA 406 0x6004): what
    a move in machine coordinates is planned from. Raises ``DeviceError`` naming the node when it
    does not answer."""
    index = POSITION_OBJECTS[profile]
    try:
        data = backend.sdo_upload(axis, index, 0, timeout_s)
    except SdoAbort as e:
        raise DeviceError(f"node {backend.node_ids[axis]}: reading its position 0x{index:04X}: {e}") from None
    if data is None:
        raise DeviceError(f"node {backend.node_ids[axis]} does not answer SDO (its position 0x{index:04X}): "
                              "is it on the bus?")
    return i32(data)
