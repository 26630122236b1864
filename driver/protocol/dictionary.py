"""The object dictionary of a node, CiA 301, as ``canopen.objectdictionary`` objects; its EDS file.

The ``card`` profile describes the node exactly as it behaves (``emulator/node.py``, the frame
layouts of ``codec.py``): the communication objects of CiA 301 and the PDOs with their default
mapping onto manufacturer objects (0x2000-0x2023), plus the axis's parameters read-only (0x2100-).
Nothing is described that the node does not do: the PDO records are configurable by SDO in
PRE-OPERATIONAL (``emulator/pdo.py``; the defaults are the card layout, which the DBC, the logs and
the driver's codec use), TPDO2 (the exact position) carries COB-ID bit 31 (not valid) when the
machine quantizes its encoders (then the node never sends it), the counters TPDO3 is
event-driven at the heartbeat period (transmission type 254, event timer = 0x1017), and TPDO4 (the
limit and home switches, the index latch: 0x2015-0x2017, every SYNC) is not valid until a master
enables it.

Device type 0x00000000 (0x1000 low word 0: no standard device profile; the card profile is
manufacturer-specific); identity (0x1018): vendor 0 (no CiA vendor id is registered for this
project), product code ``PRODUCT_CARD``, revision ``REVISION_CARD``, serial the node id.

COB-IDs are written relative (``$NODEID+0x180``), so one EDS serves every node id and
``canopen.objectdictionary.import_od(path, node_id)`` resolves them (or absolute for one node id);
``eds_text`` writes it with canopen's own exporter, so the library reads back exactly what it wrote.
``data/card.eds`` is the one for the packaged machine's axis x (a test keeps it equal to this code).
"""

from __future__ import annotations

import io
from dataclasses import replace
from typing import Any

from canopen import objectdictionary as od
from canopen.objectdictionary import datatypes as dt
from canopen.objectdictionary.eds import export_eds

from driver.protocol import cia402, codec, ids
from driver.protocol.io_dictionary import encoder_dictionary
from driver.protocol.od_builders import (  # noqa: F401  (re-exported: the names other modules import from here)
    CONSUMER_HEARTBEAT_SLOTS,
    COB_ID_NOT_VALID,
    DEVICE_NAME,
    DICTIONARY_DATES,
    DUMMY_UNSIGNED8,
    ERROR_HISTORY_LENGTH,
    VENDOR_ID,
    _communication_objects,
    _mapping_entry,
    _pdo,
    _record,
    _var,
)
from machine.errors import MotionCardError
from machine.model import PROFILES, AxisSpec, Machine, Profile
from machine.version import __version__

DEVICE_TYPE_CARD = 0x00000000
PRODUCT_CARD = 0x4D430001              # "MC" 0001
REVISION_CARD = 3                      # of the card profile's dictionary: raised when it changes (2: 0x1016, rw 0x1017; 3: TPDO4 inputs)
PRODUCT_CIA402 = 0x4D430402            # "MC" 0402
REVISION_CIA402 = 2                    # 2: modes PP, PV, HM, IP, CSP, the machine's switches
PDO_TRANSMISSION_SYNC = 1               # act on / send at every SYNC
PDO_TRANSMISSION_EVENT = 254            # manufacturer-specific event (here: the heartbeat timer)

# manufacturer objects: (index, name, data type, access, PDO-mappable)
COMMAND_OBJECTS = ((0x2000, "D/A code", dt.INTEGER32), (0x2001, "Control word", dt.UNSIGNED16),
                   (0x2002, "Command cycle", dt.UNSIGNED8))
FEEDBACK_OBJECTS = ((0x2010, "Encoder count", dt.INTEGER32), (0x2011, "Status word", dt.UNSIGNED16),
                    (0x2012, "SYNC counter echo", dt.UNSIGNED8), (0x2013, "Consecutive misses", dt.UNSIGNED8))
POSITION_OBJECT = (0x2014, "Position mm", dt.REAL64)
COUNTER_OBJECTS = ((0x2020, "Malformed frames", dt.UNSIGNED16), (0x2021, "Missed commands", dt.UNSIGNED16),
                   (0x2022, "Watchdog trips", dt.UNSIGNED16), (0x2013, "Consecutive misses", dt.UNSIGNED8),
                   (0x2023, "NMT state", dt.UNSIGNED8))
INPUT_OBJECTS = ((0x2015, "Digital inputs", dt.UNSIGNED8), (0x2016, "Index latch", dt.INTEGER32),
                 (0x2017, "Index latches", dt.UNSIGNED8), (0x2012, "SYNC counter echo", dt.UNSIGNED8))
HOMED_DESCRIPTION = ("1: the axis was homed since this node last booted or was reset (cleared by both): "
                     "what `require_homing` checks")
CARD_PDO_SLOTS = 8                     # mapping entries per card PDO (the default layouts use 1-5)


def card_dictionary(machine: Machine, axis: AxisSpec, node_id: int | None = None) -> od.ObjectDictionary:
    """The ``card`` profile's object dictionary of ``axis``'s node (module docstring); COB-IDs
    relative to the node id, or absolute for ``node_id``."""
    d = od.ObjectDictionary()
    _communication_objects(d, machine, axis, node_id, DEVICE_TYPE_CARD, PRODUCT_CARD, REVISION_CARD, Profile.CARD)
    d.device_information.nr_of_RXPDO = 1
    d.device_information.nr_of_TXPDO = 4
    heartbeat_ms = int(round(machine.emulator.heartbeat_period_s * 1e3))
    rw = {"access": "rw", "slots": CARD_PDO_SLOTS}
    _pdo(d, 0x1400, "RPDO1 (command)", ids.RPDO1_BASE, PDO_TRANSMISSION_SYNC, COMMAND_OBJECTS, node_id,
         dummy_tail=True, **rw)
    _pdo(d, 0x1800, "TPDO1 (feedback)", ids.TPDO1_BASE, PDO_TRANSMISSION_SYNC, FEEDBACK_OBJECTS, node_id, **rw)
    _pdo(d, 0x1801, "TPDO2 (exact position)", ids.TPDO2_BASE, PDO_TRANSMISSION_SYNC, (POSITION_OBJECT,), node_id,
         valid=not machine.emulator.encoder_quantization, **rw)
    _pdo(d, 0x1802, "TPDO3 (counters)", ids.TPDO3_BASE, PDO_TRANSMISSION_EVENT, COUNTER_OBJECTS, node_id,
         event_timer_ms=heartbeat_ms, **rw)
    _pdo(d, 0x1803, "TPDO4 (inputs and index latch)", ids.TPDO4_BASE, PDO_TRANSMISSION_SYNC, INPUT_OBJECTS, node_id,
         valid=False, **rw)
    seen = set()
    for index, name, data_type in COMMAND_OBJECTS:
        d.add_object(_var(name, index, data_type=data_type, access="rww", default=0, mappable=True))
    descriptions = {0x2015: "bit 0 negative limit switch, bit 1 positive limit switch, bit 2 home switch, "
                            "bit 3 E-stop (also in the status word, bits 8-11)",
                    0x2016: "the encoder count at the last index pulse (Z channel)",
                    0x2017: "index pulses latched, modulo 256: a change is a new latch"}
    for index, name, data_type in FEEDBACK_OBJECTS + (POSITION_OBJECT,) + COUNTER_OBJECTS + INPUT_OBJECTS:
        if index not in seen:
            seen.add(index)
            d.add_object(_var(name, index, data_type=data_type, access="ro", default=0, mappable=True,
                              description=descriptions.get(index, "")))
    d.add_object(_var("Encoder home offset", 0x2018, data_type=dt.INTEGER32, access="rw", default=0, unit="counts",
                      description="subtracted from every count the node reports (0x2010, 0x2016, TPDO1): the "
                                  "driver's homing sets it so that the home reads the home offset; 0 after a reset"))
    d.add_object(_var("Homed", 0x2019, data_type=dt.UNSIGNED8, access="rw", default=0, low=0, high=1,
                      description=HOMED_DESCRIPTION))
    for index, name, data_type, value, unit in (
        (0x2100, "Encoder counts per mm", dt.REAL64, axis.counts_per_mm, "counts/mm"),
        (0x2101, "D/A range", dt.REAL64, axis.dac.range_v, "V"),
        (0x2102, "D/A bits", dt.UNSIGNED8, axis.dac.bits, "bit"),
        (0x2103, "Velocity scale", dt.REAL64, axis.velocity_scale_mm_s_per_v, "mm/s per V"),
    ):
        d.add_object(_var(name, index, data_type=data_type, access="const", default=value, unit=unit))
    return d


# CiA 402 process objects: (index, name, data type, access, default, unit, description)
DRIVE_OBJECTS = (
    (0x603F, "Error code", dt.UNSIGNED16, "ro", 0, "", "the EMCY code of the last fault"),
    (0x6040, "Controlword", dt.UNSIGNED16, "rww", 0, "", "CiA 402 device control"),
    (0x6041, "Statusword", dt.UNSIGNED16, "ro", 0, "", "CiA 402 device state"),
    (0x6060, "Modes of operation", dt.INTEGER8, "rww", 0, "",
     "1 PP, 3 PV, 6 homing, 7 IP, 8 CSP, 9 CSV; torque modes 4, 10 refused (0x06090030): the emulated "
     "servo pack is a velocity loop"),
    (0x6061, "Modes of operation display", dt.INTEGER8, "ro", 0, "", ""),
    (0x6064, "Position actual value", dt.INTEGER32, "ro", 0, "inc", "encoder increments (0x2100 per mm)"),
    (0x606C, "Velocity actual value", dt.INTEGER32, "ro", 0, "inc/s", "encoder increments per second"),
    (0x60FF, "Target velocity", dt.INTEGER32, "rww", 0, "inc/s",
     "encoder increments per second, applied at the SYNC after it arrives"),
)
DRIVE_PDO_SLOTS = 8                      # mapping entries per PDO (CiA 301 allows up to 64)
DRIVE_PDOS = 4                           # RPDO1-4 and TPDO1-4
RPDO_BASES = (ids.RPDO1_BASE, 0x300, 0x400, 0x500)
TPDO_BASES = (ids.TPDO1_BASE, ids.TPDO2_BASE, ids.TPDO3_BASE, 0x480)
# default mapping, as drives ship it: RPDO1 controlword + target velocity, TPDO1 statusword + position
DRIVE_RPDO1 = ((0x6040, "", dt.UNSIGNED16), (0x60FF, "", dt.INTEGER32))
DRIVE_TPDO1 = ((0x6041, "", dt.UNSIGNED16), (0x6064, "", dt.INTEGER32))
DRIVE_TPDO2 = ((0x6041, "", dt.UNSIGNED16), (0x606C, "", dt.INTEGER32))


def drive_max_velocity_inc_s(axis: AxisSpec) -> int:
    """The emulated drive's speed limit: what the card's D/A could command (range x scale), in inc/s."""
    return axis.command.max_code if axis.profile is Profile.CIA402 else replace(axis, profile=Profile.CIA402).command.max_code


def cia402_dictionary(machine: Machine, axis: AxisSpec, node_id: int | None = None) -> od.ObjectDictionary:
    """The ``cia402`` profile's object dictionary: a servo drive in the modes of
    ``cia402.DRIVE_MODES`` (``_motion_objects``: PP, PV, homing, IP, CSP; CSV) with 4 RPDOs and 4 TPDOs, configurable by SDO in PRE-OPERATIONAL (``emulator/pdo.py`` has the
    rules). Default mapping RPDO1 = 0x6040 + 0x60FF and TPDO1 = 0x6041 + 0x6064, both on every SYNC;
    TPDO2 (0x6041 + 0x606C) present but not valid; the RPDO1 deadline (event timer) is the
    watchdog's, ``watchdog_misses`` periods."""
    d = od.ObjectDictionary()
    _communication_objects(d, machine, axis, node_id, cia402.DEVICE_TYPE_SERVO, PRODUCT_CIA402, REVISION_CIA402,
                           Profile.CIA402)
    d.device_information.nr_of_RXPDO = DRIVE_PDOS
    d.device_information.nr_of_TXPDO = DRIVE_PDOS
    deadline_ms = int(round(machine.emulator.watchdog_misses * machine.period_s * 1e3))
    for k in range(DRIVE_PDOS):
        _pdo(d, 0x1400 + k, f"RPDO{k + 1}", RPDO_BASES[k], PDO_TRANSMISSION_SYNC, DRIVE_RPDO1 if k == 0 else (),
             node_id, valid=k == 0, event_timer_ms=deadline_ms if k == 0 else 0, access="rw", slots=DRIVE_PDO_SLOTS)
        _pdo(d, 0x1800 + k, f"TPDO{k + 1}", TPDO_BASES[k], PDO_TRANSMISSION_SYNC,
             {0: DRIVE_TPDO1, 1: DRIVE_TPDO2}.get(k, ()), node_id, valid=k == 0, access="rw", slots=DRIVE_PDO_SLOTS)
    for index, name, data_type, access, default, unit, description in DRIVE_OBJECTS:
        d.add_object(_var(name, index, data_type=data_type, access=access, default=default, unit=unit,
                          mappable=True, description=description))
    d.add_object(_var("Abort connection option code", 0x6007, data_type=dt.INTEGER16, access="rw",
                      default=int(cia402.AbortConnectionOption.FAULT),
                      description="master lost (0x1016): 0 none, 1 fault, 2 disable voltage, 3 quick stop"))
    d.add_object(_record("Interpolation time period", 0x60C2, [
        _var("Interpolation time period value", 0x60C2, data_type=dt.UNSIGNED8, access="rw",
             default=int(round(machine.period_s * 1e3)), low=1,
             description="IP: value x 10^index s, a whole number (1-255) of SYNC periods"),
        _var("Interpolation time index", 0x60C2, data_type=dt.INTEGER8, access="rw", default=-3, low=-6, high=0)]))
    d.add_object(_var("Supported drive modes", 0x6502, access="const", default=cia402.supported_modes_word()))
    _motion_objects(d, machine, axis)
    d.add_object(_var("Max motor speed", 0x6080, access="const", default=drive_max_velocity_inc_s(axis),
                      unit="inc/s", description="target velocities beyond it are clipped (statusword bit 11)"))
    d.add_object(_var("Encoder counts per mm", 0x2100, data_type=dt.REAL64, access="const",
                      default=axis.counts_per_mm, unit="counts/mm"))
    return d


INT32_LOW, INT32_HIGH = -(1 << 31), (1 << 31) - 1
U32_HIGH, U16_HIGH = 0xFFFFFFFF, 0xFFFF


def _motion_objects(d: od.ObjectDictionary, machine: Machine, axis: AxisSpec) -> None:
    """The objects of modes 1, 3, 6, 7, 8 (``emulator/drive_motion.py``), the machine's switches and
    the drive's position loop, with their ranges; defaults from the machine file (its axis limits)."""
    cpm = axis.counts_per_mm
    top = drive_max_velocity_inc_s(axis)
    vmax = min(top, round(axis.limits.max_velocity_mm_s * cpm))
    acc = max(1, round(axis.limits.max_acceleration_mm_s2 * cpm))
    def inc(mm: float, high: int = U32_HIGH) -> int:
        return max(1, min(high, round(mm * cpm)))
    for index, name, data_type, access, default, unit, description, low, high, mappable in (
        (0x605A, "Quick stop option code", dt.INTEGER16, "rw", int(cia402.QuickStopOption.QUICK_STOP_RAMP), "",
         "0 disable drive, 1 slow down ramp (0x6084), 2 quick stop ramp, 5 / 6 the same and stay in "
         "QUICK STOP ACTIVE; also how a limit switch stops the axis", 0, 6, False),
        (0x605D, "Halt option code", dt.INTEGER16, "rw", 1, "", "1 slow down ramp (the only one)", 1, 1, False),
        (0x6062, "Position demand value", dt.INTEGER32, "ro", 0, "inc", "the trajectory's position", None, None, True),
        (0x6063, "Position actual internal value", dt.INTEGER32, "ro", 0, "inc",
         "the encoder count, without the home offset", None, None, True),
        (0x6065, "Following error window", dt.UNSIGNED32, "rw", inc(axis.limits.following_error_mm), "inc",
         "position modes: beyond it for 0x6066 the drive faults (EMCY 0x8611); 0xFFFFFFFF off", 0, U32_HIGH, False),
        (0x6066, "Following error time out", dt.UNSIGNED16, "rw", 10, "ms", "", 0, U16_HIGH, False),
        (0x6067, "Position window", dt.UNSIGNED32, "rw", inc(0.05), "inc",
         "PP target reached; 50 um: the P loop holds a servo pack's command offset as a static error "
         "(offset / K_p, 30 um on the paper's x axis)", 0, U32_HIGH, False),
        (0x6068, "Position window time", dt.UNSIGNED16, "rw", 10, "ms", "", 0, U16_HIGH, False),
        (0x606B, "Velocity demand value", dt.INTEGER32, "ro", 0, "inc/s", "what the drive commands its velocity loop",
         None, None, True),
        (0x606D, "Velocity window", dt.UNSIGNED16, "rw", inc(1.0, U16_HIGH), "inc/s", "PV target reached", 0,
         U16_HIGH, False),
        (0x606E, "Velocity window time", dt.UNSIGNED16, "rw", 10, "ms", "", 0, U16_HIGH, False),
        (0x606F, "Velocity threshold", dt.UNSIGNED16, "rw", inc(0.5, U16_HIGH), "inc/s", "PV speed = 0 (bit 12)", 0,
         U16_HIGH, False),
        (0x6070, "Velocity threshold time", dt.UNSIGNED16, "rw", 10, "ms", "", 0, U16_HIGH, False),
        (0x607A, "Target position", dt.INTEGER32, "rww", 0, "inc", "PP set-point, CSP target every SYNC",
         None, None, True),
        (0x607C, "Home offset", dt.INTEGER32, "rw", 0, "inc", "the home position reads this after homing",
         None, None, False),
        (0x607F, "Max profile velocity", dt.UNSIGNED32, "rw", vmax, "inc/s",
         "PP / PV speeds beyond it are clipped (bit 11)", 1, top, False),
        (0x6081, "Profile velocity", dt.UNSIGNED32, "rww", max(1, vmax // 4), "inc/s", "PP cruise speed", 1, U32_HIGH,
         True),
        (0x6083, "Profile acceleration", dt.UNSIGNED32, "rww", acc, "inc/s^2", "PP, PV, IP halt", 1, U32_HIGH, True),
        (0x6084, "Profile deceleration", dt.UNSIGNED32, "rww", acc, "inc/s^2", "PP, PV, halts", 1, U32_HIGH, True),
        (0x6086, "Motion profile type", dt.INTEGER16, "rw", int(cia402.MotionProfileType.LINEAR_RAMP), "",
         "0 linear ramp (the only one: no S-curve)", 0, 0, False),
        (0x6098, "Homing method", dt.INTEGER8, "rw", 0, "",
         "1, 2, 3-6, 17, 18, 19-22, 33, 34, 35, 37 (driver/protocol/homing.py)", -128, 127, False),
        (0x609A, "Homing acceleration", dt.UNSIGNED32, "rw", acc, "inc/s^2", "", 1, U32_HIGH, False),
        (0x60B1, "Velocity offset", dt.INTEGER32, "rww", 0, "inc/s", "CSP: added to the velocity feedforward",
         None, None, True),
        (0x60C0, "Interpolation sub mode select", dt.INTEGER16, "rw", 0, "", "0 linear interpolation (the only one)",
         0, 0, False),
        (0x60F4, "Following error actual value", dt.INTEGER32, "ro", 0, "inc", "position demand - actual",
         None, None, True),
        (0x60FD, "Digital inputs", dt.UNSIGNED32, "ro", 0, "",
         "bit 0 negative limit switch, bit 1 positive limit switch, bit 2 home switch, bit 16 E-stop "
         "(manufacturer-specific)", None, None, True),
    ):
        d.add_object(_var(name, index, data_type=data_type, access=access, default=default, unit=unit,
                          description=description, low=low, high=high, mappable=mappable))
    d.add_object(_record("Software position limit", 0x607D, [
        _var("Min position limit", 0x607D, data_type=dt.INTEGER32, access="rw", default=INT32_LOW, unit="inc"),
        _var("Max position limit", 0x607D, data_type=dt.INTEGER32, access="rw", default=INT32_HIGH, unit="inc")]))
    d.add_object(_record("Homing speeds", 0x6099, [
        _var("Speed during search for switch", 0x6099, data_type=dt.UNSIGNED32, access="rw", default=inc(10.0, top),
             unit="inc/s", low=1, high=top),
        _var("Speed during search for zero", 0x6099, data_type=dt.UNSIGNED32, access="rw", default=inc(1.0, top),
             unit="inc/s", low=1, high=top)]))
    d.add_object(_record("Interpolation data record", 0x60C1, [
        _var("Interpolation data record 1", 0x60C1, data_type=dt.INTEGER32, access="rww", default=0, unit="inc",
             mappable=True, description="IP: the position at the end of the next interpolation period")]))
    d.add_object(_var("Drive position loop gain", 0x2110, data_type=dt.REAL32, access="rw",
                      default=axis.emulation.drive.position_gain_per_s or 0.0, unit="1/s",
                      description="K_p of the drive's position loop, (0, 1000]; 0 in the EDS: the drive sets the "
                                  "gain for 0.707 damping of its axis's loop (case A's rule) at boot"))
    d.add_object(_var("Homed", 0x2019, data_type=dt.UNSIGNED8, access="ro", default=0,
                      description=HOMED_DESCRIPTION + " (set by homing mode 6 when it completes)"))
    d.add_object(_var("Drive velocity feedforward", 0x2111, data_type=dt.REAL32, access="rw",
                      default=axis.emulation.drive.velocity_feedforward, description="[0, 2]"))




BUILDERS = {Profile.CARD: card_dictionary, Profile.CIA402: cia402_dictionary, Profile.CIA406: encoder_dictionary}


def dictionary(machine: Machine, axis_name: str, profile: Profile | str | None = None,
               node_id: int | None = None) -> od.ObjectDictionary:
    """The object dictionary of ``axis_name``'s node in ``profile`` (default: the axis's own)."""
    axis = machine.axis(axis_name)
    profile = axis.profile if profile is None else profile
    if profile not in BUILDERS:
        raise MotionCardError(f"profile {profile!r}: must be one of {', '.join(BUILDERS)}")
    if node_id is not None and not ids.MIN_NODE_ID <= node_id <= ids.MAX_NODE_ID:
        raise MotionCardError(f"node id {node_id}: must be in [{ids.MIN_NODE_ID}, {ids.MAX_NODE_ID}]")
    return BUILDERS[profile](machine, axis, node_id)


def eds_text(machine: Machine, axis_name: str, profile: Profile | str | None = None,
             node_id: int | None = None) -> str:
    """The EDS file of ``axis_name``'s node, written by ``canopen``'s exporter (the same text for the
    same machine: the file dates are the dictionary's revision date, not the clock's)."""
    profile = machine.axis(axis_name).profile if profile is None else profile
    od_ = dictionary(machine, axis_name, profile, node_id)          # checks the profile and the node id
    buf = io.StringIO()
    info = {"FileName": f"motioncard-{profile}.eds",
            "FileVersion": {Profile.CARD: REVISION_CARD, Profile.CIA402: REVISION_CIA402}.get(profile, 1), "FileRevision": 0,
            "EdsVersion": "4.0", "Description": f"{DEVICE_NAME}, {profile} profile, axis {axis_name} of {machine.name}",
            "CreationDate": DICTIONARY_DATES[profile], "CreationTime": "12:00PM", "CreatedBy": "motioncard",
            "ModificationDate": DICTIONARY_DATES[profile], "ModificationTime": "12:00PM", "ModifiedBy": "motioncard"}
    export_eds(od_, buf, info)
    return buf.getvalue()


def mapping_layout(dictionary_: od.ObjectDictionary, comm_index: int) -> str:
    """The ``struct`` format (little-endian) a PDO's mapping describes, e.g. '<iHBB' for TPDO1: the
    check that the dictionary says what ``codec.py`` does."""
    chars = {dt.INTEGER8: "b", dt.UNSIGNED8: "B", dt.INTEGER16: "h", dt.UNSIGNED16: "H", dt.INTEGER32: "i",
             dt.UNSIGNED32: "I", dt.REAL32: "f", dt.REAL64: "d"}
    mapping = dictionary_[comm_index + 0x200]
    out = "<"
    for sub in range(1, mapping[0].default + 1):
        entry = mapping[sub].default
        index, subindex = entry >> 16, (entry >> 8) & 0xFF
        if index == DUMMY_UNSIGNED8:
            out += "B"
            continue
        obj = dictionary_[index]
        var = obj if isinstance(obj, od.ODVariable) else obj[subindex]
        if len(var) != entry & 0xFF:
            raise ValueError(f"mapping 0x{comm_index + 0x200:04X}:{sub} gives {entry & 0xFF} bits for "
                             f"0x{index:04X}, which has {len(var)}")
        out += chars[var.data_type]
    return out


CODEC_LAYOUTS = {0x1400: codec.COMMAND.format, 0x1800: codec.FEEDBACK.format, 0x1801: codec.POSITION.format,
                 0x1802: codec.COUNTERS.format, 0x1803: codec.INPUTS.format}
