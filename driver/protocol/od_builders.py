"""The building blocks of a node's object dictionary (CiA 301), as ``canopen.objectdictionary``
objects: variables with ranges, records and arrays, PDO communication and mapping records, and the
communication objects every emulated node has. ``driver.protocol.dictionary`` (the card and the
CiA 402 drive) and ``driver.protocol.io_dictionary`` (the CiA 401 module, the CiA 406 encoder)
build on them.
"""

from __future__ import annotations

from typing import Any

from canopen import objectdictionary as od
from canopen.objectdictionary import datatypes as dt

from driver.protocol import ids
from machine.model import AxisSpec, Machine
from machine.version import __version__

VENDOR_ID = 0x00000000
DICTIONARY_DATES = {"card": "12-17-2026", "cia402": "12-17-2026", "cia401": "12-23-2026", "cia406": "12-23-2026"}   # of each revision (EDS FileInfo dates)
DEVICE_NAME = "motioncard emulated servo pack"
COB_ID_NOT_VALID = 0x80000000
ERROR_HISTORY_LENGTH = 8
DUMMY_UNSIGNED8 = 0x0005               # CiA 301 dummy mapping of a data type entry (the reserved byte)


def _var(name: str, index: int, subindex: int = 0, data_type: int = dt.UNSIGNED32, access: str = "ro",
         default: Any = None, default_raw: str | None = None, mappable: bool = False, description: str = "",
         unit: str = "", low: int | None = None, high: int | None = None) -> od.ODVariable:
    """One object; ``low`` / ``high`` its value range (EDS LowLimit / HighLimit; integers only)."""
    v = od.ODVariable(name, index, subindex)
    v.min, v.max = low, high
    v.data_type, v.access_type, v.pdo_mappable = data_type, access, mappable
    if default_raw is not None:
        v.default_raw = default_raw
        v.relative = "$NODEID" in default_raw
        if not v.relative:
            default = int(default_raw, 0)             # an absolute COB-ID: the value itself
    v.default = default
    v.description, v.unit = description, unit
    return v


def _record(name: str, index: int, entries: list[od.ODVariable], array: bool = False):
    rec = od.ODArray(name, index) if array else od.ODRecord(name, index)
    count = _var("Highest sub-index supported", index, 0, dt.UNSIGNED8, "const", len(entries))
    rec.add_member(count)
    for i, e in enumerate(entries, start=1):
        e.index, e.subindex = index, i
        rec.add_member(e)
    return rec


def _mapping_entry(index: int, subindex: int, data_type: int) -> int:
    bits = od.ODVariable("", index, subindex)
    bits.data_type = data_type
    return (index << 16) | (subindex << 8) | len(bits)


def _cob(base: int, node_id: int | None) -> str:
    """A COB-ID relative to the node id (``$NODEID+0x180``), or absolute for ``node_id``."""
    return f"$NODEID+0x{base:X}" if node_id is None else f"0x{base + node_id:X}"


def _pdo(dictionary: od.ObjectDictionary, comm_index: int, name: str, base: int, transmission: int,
         objects, node_id: int | None, valid: bool = True, dummy_tail: bool = False, event_timer_ms: int = 0,
         access: str = "const", slots: int = 0) -> None:
    """A PDO's communication and mapping records. ``access`` "rw" makes them configurable (then the
    mapping has ``slots`` entries, the unused ones 0, and RPDOs get the event timer as a deadline,
    sub-index 5, as CiA 301 has it); "const" describes a fixed PDO."""
    cob = _cob(base | (0 if valid else COB_ID_NOT_VALID), node_id)
    comm = [_var("COB-ID", comm_index, data_type=dt.UNSIGNED32, access=access, default_raw=cob),
            _var("Transmission type", comm_index, data_type=dt.UNSIGNED8, access=access, default=transmission)]
    if comm_index >= 0x1800 or access != "const":
        comm += [_var("Inhibit time", comm_index, data_type=dt.UNSIGNED16, access=access, default=0, unit="100 us"),
                 _var("Reserved", comm_index, data_type=dt.UNSIGNED8, access=access, default=0),
                 _var("Event timer", comm_index, data_type=dt.UNSIGNED16, access=access, default=event_timer_ms,
                      unit="ms")]
    dictionary.add_object(_record(f"{name} communication parameter", comm_index, comm))
    entries = [_mapping_entry(o[0], o[3] if len(o) > 3 else 0, o[2]) for o in objects]   # (index, name, type[, sub])
    if dummy_tail:
        entries.append(_mapping_entry(DUMMY_UNSIGNED8, 0, dt.UNSIGNED8))
    count = len(entries)
    entries += [0] * max(0, slots - count)
    mapping = [_var(f"Mapped object {k}", comm_index + 0x200, data_type=dt.UNSIGNED32, access=access, default=e)
               for k, e in enumerate(entries, start=1)]
    rec = _record(f"{name} mapping parameter", comm_index + 0x200, mapping)
    rec[0].access_type, rec[0].default = access, count
    dictionary.add_object(rec)


CONSUMER_HEARTBEAT_SLOTS = 4           # 0x1016 entries: the producers (master) a node watches


def _communication_objects(d: od.ObjectDictionary, machine: Machine, axis: AxisSpec | None, node_id: int | None,
                           device_type: int, product: int, revision: int, profile: str, what: str = "") -> None:
    """CiA 301 objects both profiles have: device type, error register and history, SYNC, names,
    consumer (0x1016) and producer (0x1017) heartbeat, identity, SYNC counter overflow."""
    d.device_information.allowed_baudrates = {machine.bitrate_bps}
    d.device_information.product_name = DEVICE_NAME
    d.device_information.vendor_number = VENDOR_ID
    d.device_information.product_number = product
    period_us = int(round(machine.period_s * 1e6))
    heartbeat_ms = int(round(machine.emulator.heartbeat_period_s * 1e3))
    for v in (
        _var("Device type", 0x1000, access="const", default=device_type),
        _var("Error register", 0x1001, data_type=dt.UNSIGNED8, default=0),
        _var("COB-ID SYNC", 0x1005, access="const", default=ids.SYNC_ID),
        _var("Communication cycle period", 0x1006, access="const", default=period_us, unit="us"),
        _var("Manufacturer device name", 0x1008, data_type=dt.VISIBLE_STRING, access="const",
             default=f"{DEVICE_NAME} ({profile} profile), {what or f'axis {axis.name}'}"),
        _var("Manufacturer hardware version", 0x1009, data_type=dt.VISIBLE_STRING, access="const", default="emulated"),
        _var("Manufacturer software version", 0x100A, data_type=dt.VISIBLE_STRING, access="const", default=__version__),
        _var("Producer heartbeat time", 0x1017, data_type=dt.UNSIGNED16, access="rw", default=heartbeat_ms,
             unit="ms", description="0 stops the heartbeat"),
        _var("Synchronous counter overflow value", 0x1019, data_type=dt.UNSIGNED8, access="const",
             default=ids.SYNC_COUNTER_MAX),
    ):
        d.add_object(v)
    errors = [_var(f"Standard error field {i}", 0x1003, data_type=dt.UNSIGNED32, default=0)
              for i in range(1, ERROR_HISTORY_LENGTH + 1)]
    history = _record("Pre-defined error field", 0x1003, errors, array=True)
    history[0].access_type, history[0].default = "rw", 0          # number of errors; writing 0 clears
    d.add_object(history)
    consumers = [_var(f"Consumer heartbeat time {i}", 0x1016, data_type=dt.UNSIGNED32, access="rw", default=0,
                      description="bits 16-23 the producer's node id, bits 0-15 the time in ms (0: not watched)")
                 for i in range(1, CONSUMER_HEARTBEAT_SLOTS + 1)]
    d.add_object(_record("Consumer heartbeat time", 0x1016, consumers, array=True))
    d.add_object(_record("Identity object", 0x1018, [
        _var("Vendor-ID", 0x1018, access="const", default=VENDOR_ID),
        _var("Product code", 0x1018, access="const", default=product),
        _var("Revision number", 0x1018, access="const", default=revision),
        _var("Serial number", 0x1018, access="const", default_raw=_cob(0, node_id))]))
