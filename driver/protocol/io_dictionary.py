"""The object dictionaries of standard I/O that gives a PC the motion card's job over CAN: a CiA 401
module (analog outputs to the servo packs' velocity inputs, a digital output per servo-on, digital
inputs for the switches) and one CiA 406 encoder per axis.

* Module (CiA 401): device type 0x000B0191 (profile 401; I/O functionality bits 0 digital inputs,
  1 digital outputs, 3 analog outputs). 0x6000:1 digital inputs (8 bits), 0x6200:1 digital outputs
  (8 bits: bit k is servo-on of the axis wired to it), 0x6411:1-4 analog outputs (I16, +-32767 full
  scale), 0x6443:1-4 analog output error mode (1: go to the error value on a communication fault),
  0x6444:1-4 error value (I32, 0), and each output's range as CiA 401-1's analog output set-up
  states it (``output_range_objects``): 0x6450:1-4 SI unit (CiA 303-2: mV), 0x6447:1-4 scaling
  integer (the output at full scale, +32767, in that unit), 0x6446:1-4 offset integer (the output at
  0): an output wired to an axis is that axis's D/A range (``[axes.<n>.dac] range_v``), the others
  +-10 V; read-only, as on modules whose range is set by hardware. Default PDOs as CiA 401 has them: RPDO1 (0x200 + id) the digital
  outputs, RPDO2 (0x300 + id) the four analog outputs, TPDO1 (0x180 + id) the digital inputs, all
  event-driven (255); the driver sets transmission type 1 by SDO.
* Encoder (CiA 406): device type 0x00080196 (profile 406; encoder type 8, absolute linear encoder),
  0x6004 position value (U32, counts; the driver reads it as int32), 0x6003 preset value (U32,
  writable: the position reads it from then on), 0x6005:1 position step (U32, nm per count), TPDO1
  (0x180 + id) the position value, event-driven with a 1 ms event timer by default; the driver sets
  type 1. Manufacturer-specific, as on motioncard's other nodes: 0x2019 homed (1 once a preset was
  written since the encoder booted or was reset; what ``require_homing`` checks).
"""

from __future__ import annotations

import io

from canopen import objectdictionary as od
from canopen.objectdictionary import datatypes as dt
from canopen.objectdictionary.eds import export_eds

from driver.protocol import ids
from driver.protocol.od_builders import DICTIONARY_DATES, _communication_objects, _pdo, _record, _var
from machine.model import AxisSpec, Machine

PROFILE_401 = 0x0191
PROFILE_406 = 0x0196
IO_DIGITAL_INPUTS, IO_DIGITAL_OUTPUTS, IO_ANALOG_OUTPUTS = 0x0001, 0x0002, 0x0008
DEVICE_TYPE_MODULE = ((IO_DIGITAL_INPUTS | IO_DIGITAL_OUTPUTS | IO_ANALOG_OUTPUTS) << 16) | PROFILE_401
ENCODER_ABSOLUTE_LINEAR = 0x0008
DEVICE_TYPE_ENCODER = (ENCODER_ABSOLUTE_LINEAR << 16) | PROFILE_406
PRODUCT_MODULE = 0x4D430401                # "MC" 0401
PRODUCT_ENCODER = 0x4D430406               # "MC" 0406
REVISION_IO = 1
ANALOG_OUTPUTS = 4
EVENT_DRIVEN = 255
RPDO2_BASE = 0x300
HOMED_OBJECT = 0x2019                      # the emulated encoder's homed flag (as on card nodes and drives)
OUTPUT_OFFSET, OUTPUT_SCALING, OUTPUT_SI_UNIT = 0x6446, 0x6447, 0x6450   # CiA 401-1 analog output set-up
SI_VOLT = 0x26                             # CiA 303-2 unit code of the volt (byte 2 of an SI unit)
SI_MILLIVOLT = (0xFD << 24) | (SI_VOLT << 16)   # 10^-3 V: 0xFD260000
DEFAULT_OUTPUT_RANGE_V = 10.0


def volts_per_unit(si_unit: int) -> float | None:
    """The volts of one unit of a CiA 303-2 SI unit (byte 3 the signed power of ten, byte 2 the
    unit, bytes 1-0 the denominator and a reserved byte, both 0); None when it is not a voltage."""
    if (si_unit >> 16) & 0xFF != SI_VOLT or si_unit & 0xFFFF:
        return None
    exponent = (si_unit >> 24) & 0xFF
    return 10.0 ** (exponent - 256 if exponent > 127 else exponent)


def output_range_v(scaling: int, offset: int, si_unit: int) -> tuple[float, float] | None:
    """(full scale, offset) of an analog output in volts from its CiA 401-1 scaling (0x6447, the
    output at field value +32767), offset (0x6446, the output at 0) and SI unit (0x6450); None when
    the unit is not a voltage."""
    per_unit = volts_per_unit(si_unit)
    return None if per_unit is None else (scaling * per_unit, offset * per_unit)


def output_ranges_mv(machine: Machine) -> list[int]:
    """What the module states for each output 1-4 (0x6447:k in mV): the D/A range of the axis wired
    to it, else +-10 V."""
    ranges = [int(round(DEFAULT_OUTPUT_RANGE_V * 1000))] * ANALOG_OUTPUTS
    for axis in machine.axes:
        if axis.io is not None:
            ranges[axis.io.output - 1] = int(round(axis.dac.range_v * 1000))
    return ranges


def module_dictionary(machine: Machine, node_id: int | None = None) -> od.ObjectDictionary:
    """The CiA 401 module's dictionary (module docstring); COB-IDs relative, or absolute for ``node_id``."""
    d = od.ObjectDictionary()
    _communication_objects(d, machine, None, node_id, DEVICE_TYPE_MODULE, PRODUCT_MODULE, REVISION_IO, "cia401",
                           what="analog output module")
    d.device_information.nr_of_RXPDO = 2
    d.device_information.nr_of_TXPDO = 1
    d.add_object(_record("Read input 8 bit", 0x6000, [
        _var("Read input 1h to 8h", 0x6000, data_type=dt.UNSIGNED8, default=0, mappable=True)], array=True))
    d.add_object(_record("Write output 8 bit", 0x6200, [
        _var("Write output 1h to 8h", 0x6200, data_type=dt.UNSIGNED8, access="rww", default=0, mappable=True)],
        array=True))
    d.add_object(_record("Write analog output 16 bit", 0x6411, [
        _var(f"Analog output {k}", 0x6411, data_type=dt.INTEGER16, access="rww", default=0, mappable=True)
        for k in range(1, ANALOG_OUTPUTS + 1)], array=True))
    d.add_object(_record("Analog output error mode", 0x6443, [
        _var(f"Error mode output {k}", 0x6443, data_type=dt.UNSIGNED8, access="rw", default=1, low=0, high=1)
        for k in range(1, ANALOG_OUTPUTS + 1)], array=True))
    d.add_object(_record("Analog output error value integer", 0x6444, [
        _var(f"Error value output {k}", 0x6444, data_type=dt.INTEGER32, access="rw", default=0)
        for k in range(1, ANALOG_OUTPUTS + 1)], array=True))
    ranges = output_ranges_mv(machine)
    d.add_object(_record("Analog output offset integer", OUTPUT_OFFSET, [
        _var(f"Offset output {k}", OUTPUT_OFFSET, data_type=dt.INTEGER32, access="ro", default=0, unit="mV")
        for k in range(1, ANALOG_OUTPUTS + 1)], array=True))
    d.add_object(_record("Analog output scaling integer", OUTPUT_SCALING, [
        _var(f"Scaling output {k}", OUTPUT_SCALING, data_type=dt.INTEGER32, access="ro", default=ranges[k - 1],
             unit="mV", description="the output at full scale (+32767)") for k in range(1, ANALOG_OUTPUTS + 1)],
        array=True))
    d.add_object(_record("Analog output SI unit", OUTPUT_SI_UNIT, [
        _var(f"SI unit output {k}", OUTPUT_SI_UNIT, data_type=dt.UNSIGNED32, access="ro", default=SI_MILLIVOLT)
        for k in range(1, ANALOG_OUTPUTS + 1)], array=True))
    rw = {"access": "rw", "slots": 8}
    _pdo(d, 0x1400, "RPDO1 (digital outputs)", ids.RPDO1_BASE, EVENT_DRIVEN, ((0x6200, "", dt.UNSIGNED8, 1),), node_id,
         **rw)
    _pdo(d, 0x1401, "RPDO2 (analog outputs)", RPDO2_BASE, EVENT_DRIVEN,
         tuple((0x6411, "", dt.INTEGER16, k) for k in range(1, ANALOG_OUTPUTS + 1)), node_id, **rw)
    _pdo(d, 0x1800, "TPDO1 (digital inputs)", ids.TPDO1_BASE, EVENT_DRIVEN, ((0x6000, "", dt.UNSIGNED8, 1),), node_id,
         **rw)
    return d


def encoder_dictionary(machine: Machine, axis: AxisSpec, node_id: int | None = None) -> od.ObjectDictionary:
    """The CiA 406 encoder of ``axis`` (module docstring)."""
    d = od.ObjectDictionary()
    _communication_objects(d, machine, axis, node_id, DEVICE_TYPE_ENCODER, PRODUCT_ENCODER, REVISION_IO, "cia406",
                           what=f"encoder of axis {axis.name}")
    d.device_information.nr_of_RXPDO = 0
    d.device_information.nr_of_TXPDO = 1
    d.add_object(_var("Position value", 0x6004, data_type=dt.UNSIGNED32, default=0, mappable=True, unit="counts"))
    d.add_object(_var("Preset value", 0x6003, data_type=dt.UNSIGNED32, access="rw", default=0, unit="counts",
                      description="the position value reads this from the moment it is written"))
    d.add_object(_var("Homed", HOMED_OBJECT, data_type=dt.UNSIGNED8, access="ro", default=0,
                      description="1: a preset (0x6003) was written since the encoder booted or was reset"))
    step_nm = int(round(1e6 / axis.counts_per_mm))
    d.add_object(_record("Linear encoder measuring step settings", 0x6005, [
        _var("Position step setting", 0x6005, data_type=dt.UNSIGNED32, access="const", default=step_nm, unit="nm")]))
    _pdo(d, 0x1800, "TPDO1 (position value)", ids.TPDO1_BASE, EVENT_DRIVEN, ((0x6004, "", dt.UNSIGNED32),), node_id,
         event_timer_ms=1, access="rw", slots=8)
    return d


def module_eds_text(machine: Machine, node_id: int | None = None) -> str:
    """The CiA 401 module's EDS, written by ``canopen``'s exporter (dated by the dictionary's revision)."""
    buf = io.StringIO()
    date = DICTIONARY_DATES["cia401"]
    export_eds(module_dictionary(machine, node_id), buf, {
        "FileName": "motioncard-cia401.eds", "FileVersion": REVISION_IO, "FileRevision": 0, "EdsVersion": "4.0",
        "Description": f"motioncard emulated CiA 401 analog output module of {machine.name}", "CreationDate": date,
        "CreationTime": "12:00PM", "CreatedBy": "motioncard", "ModificationDate": date,
        "ModificationTime": "12:00PM", "ModifiedBy": "motioncard"})
    return buf.getvalue()
