"""``CardBackend`` for standard CANopen I/O: a CiA 401 analog output module commands the servo packs,
a CiA 406 encoder per axis reads them (driver/protocol/io_dictionary.py).

* The cia406 axes' nodes (``node_ids``) are their encoders; the module (``module_node_id``) is one
  more node in ``nodes``, after the axes': its heartbeat, EMCY and silence stop a run like an axis's.
  Its reboot stops the run too (it has no position to re-home).
* The other axes of a mixed machine are what their profile says, run by ``Cia402Backend`` (this
  class's base): CiA 402 drives, and card nodes (``cards``), on the same SYNC. The rules are the
  base's: beside card nodes every drive must take the SYNC counter; the module and the encoders
  take SYNC with or without one.
* ``prepare()`` (nodes in PRE-OPERATIONAL): the module must be a CiA 401 device with analog outputs
  (0x1000), each encoder a CiA 406 device whose position step (0x6005:1, where it has one) is the
  machine file's resolution; then, by the CiA 301 procedure, the module's RPDO1 = 0x6200:1 (the
  servo-on bits), RPDO2 = 0x6411:1-4 (the analog outputs), TPDO1 = 0x6000:1 (the inputs), each
  encoder's TPDO1 = 0x6004, all transmission type 1, and the used outputs' error mode 1 with value
  0 (0x6443, 0x6444: 0 V when the module loses the master). Where the module states a used
  output's range (CiA 401-1: 0x6447 scaling, 0x6446 offset, 0x6450 SI unit), it must be the
  axis's D/A of the machine file: a voltage, symmetric about 0 V, full scale ``range_v``.
* Per cycle: ``output`` keeps each axis's D/A code (its analog output, +-32767 = +-range_v) and
  servo-on (the control word's ENABLE); after the last axis the two RPDOs go out, acting at the next
  SYNC. An encoder's TPDO1 received after SYNC k is cycle k's (it has no SYNC echo).
* The switches: where the machine file wires limit switches, home switches or the E-stop to the
  module's inputs, each axis's feedback status carries them in the card's bits 8-11 (so a limit
  stops a run and ``CardHoming`` searches the home switch as on a card node). The module's inputs
  of cycle k and each encoder's position of cycle k are paired: an encoder frame that comes before
  the inputs (a lower COB-ID wins arbitration on a real bus) is held until they come; if they do not
  come within the cycle, the axis gets the inputs last seen (``stale_inputs`` counts those cycles).
"""

from __future__ import annotations

import struct
import time
from typing import Callable

import can

from driver.card.backend import NodeInfo
from driver.card.cia402_backend import Cia402Backend
from driver.card.configuration import OPTIONAL_ABORTS, _map_pdo, _write, i32, read_identity, u32
from driver.protocol import ids
from driver.protocol.codec import FrameKind, wrap_int32
from driver.protocol.ids import CW_ENABLE, NmtCommand
from driver.protocol.sdo import SdoAbort
from driver.protocol.io_dictionary import (
    ANALOG_OUTPUTS,
    IO_ANALOG_OUTPUTS,
    OUTPUT_OFFSET,
    OUTPUT_SCALING,
    OUTPUT_SI_UNIT,
    PROFILE_401,
    PROFILE_406,
    RPDO2_BASE,
    output_range_v,
    volts_per_unit,
)
from machine.errors import DeviceError
from machine.model import IO_SWITCH_INPUTS, Machine, Profile

ANALOG = struct.Struct(f"<{ANALOG_OUTPUTS}h")
POSITION = struct.Struct("<I")
SWITCH_STATUS = tuple(zip(IO_SWITCH_INPUTS, (ids.SW_NEGATIVE_LIMIT, ids.SW_POSITIVE_LIMIT, ids.SW_HOME_SWITCH)))


def switch_masks(machine: Machine) -> list[tuple[tuple[int, int], ...]]:
    """Per axis, (module input mask, status bit) of each switch wired to the module, the E-stop included."""
    estop = () if machine.io_estop_input is None else ((1 << machine.io_estop_input, ids.SW_ESTOP),)
    return [tuple((1 << getattr(a.io, key), bit) for key, bit in SWITCH_STATUS if getattr(a.io, key) is not None)
            + estop if a.io is not None else () for a in machine.axes]


def _entry(index: int, sub: int, bits: int) -> int:
    return (index << 16) | (sub << 8) | bits


class _Node:
    """SDO access to one node by id, shaped like a one-axis backend for driver.card.configuration."""

    def __init__(self, backend: "IoBackend", node_id: int):
        self.backend, self.node_ids = backend, [node_id]

    def sdo_upload(self, axis: int, index: int, sub: int, timeout_s: float = 0.5):
        return self.backend.node_sdo_upload(self.node_ids[0], index, sub, timeout_s)

    def sdo_download(self, axis: int, index: int, sub: int, data: bytes, timeout_s: float = 0.5) -> bool:
        return self.backend.node_sdo_download(self.node_ids[0], index, sub, data, timeout_s)


class IoBackend(Cia402Backend):
    """The card as a CiA 401 module and CiA 406 encoders, beside drives and card nodes (module docstring)."""

    def __init__(self, bus: can.BusABC, machine: Machine, clock: Callable[[], float] = time.monotonic, **kw):
        """Parameters
        ----------
        bus : can.BusABC
            Any python-can bus, opened by the caller.
        machine : Machine
            The machine: its cia406 axes' encoders and the module (``[io] module_node_id``), its drives
            and card nodes.
        clock : callable
            The backend's clock, in seconds.
        **kw
            ``Cia402Backend``'s keywords.
        """
        node_ids = [a.node_id for a in machine.axes]
        super().__init__(bus, node_ids, clock, period_s=machine.period_s,
                         drives=[a.profile is Profile.CIA402 for a in machine.axes], **kw)
        self.machine = machine
        self.module_node_id = machine.io_module_node_id
        self.io_axes = [a.profile is Profile.CIA406 for a in machine.axes]
        self.wiring = [(a.io.output, a.io.servo_on_bit) if a.io is not None else (0, 0) for a in machine.axes]
        for i, n in enumerate(node_ids):
            if not self.io_axes[i]:
                continue
            self.cards[i] = False
            self._expect_exact[i] = False                  # an encoder sends counts only
            self.routes.pop(ids.cob_id(ids.TPDO2_BASE, n), None)
            self.routes.pop(ids.cob_id(ids.TPDO3_BASE, n), None)
            self.routes[ids.cob_id(ids.TPDO1_BASE, n)] = (FrameKind.ENCODER, i)
        self._last_io_axis = max(i for i, io in enumerate(self.io_axes) if io)
        m = len(node_ids)                                  # the module's index in ``nodes``
        self.nodes.append(NodeInfo(self.module_node_id))
        self._last_heard.append(float("-inf"))
        for base, kind in ((ids.TPDO1_BASE, FrameKind.IO_INPUTS), (ids.EMCY_BASE, FrameKind.EMCY),
                           (ids.HEARTBEAT_BASE, FrameKind.HEARTBEAT)):
            self.routes[ids.cob_id(base, self.module_node_id)] = (kind, m)
        self._handlers[FrameKind.ENCODER] = (self._decode_position, self._on_position_value)
        self._handlers[FrameKind.IO_INPUTS] = (self._decode_inputs, self._on_inputs)
        self._analog = [0] * ANALOG_OUTPUTS
        self._servo = 0
        self._analog_id = ids.cob_id(RPDO2_BASE, self.module_node_id)
        self._digital_id = ids.cob_id(ids.RPDO1_BASE, self.module_node_id)
        self.digital_inputs = 0
        self.identities: list[dict] = []
        n = len(node_ids)
        self._switch_masks = switch_masks(machine)
        self._wait_inputs = any(self._switch_masks)      # inputs wired: pair them with the positions
        self._input_status = [0] * n                     # status bits 8-11 from the inputs last seen
        self._inputs_in = False                          # this cycle's inputs have come
        self._held = [False] * n                         # an encoder's position waits for them
        self._held_count = [0] * n
        self.stale_inputs = 0

    # -- frames in ---------------------------------------------------------------------------------
    @staticmethod
    def _decode_position(data: bytes):
        return POSITION.unpack(data)[0] if len(data) == POSITION.size else None

    @staticmethod
    def _decode_inputs(data: bytes):
        return data[0] if len(data) >= 1 else None

    def _on_position_value(self, i: int, value: int) -> None:
        count = wrap_int32(value)
        if self._wait_inputs and not self._inputs_in:
            self._held[i] = True
            self._held_count[i] = count
            return
        self._deliver(i, count)

    def _deliver(self, i: int, count: int) -> None:
        bit = self.wiring[i][1]
        status = (ids.SW_ENABLED if self._servo >> bit & 1 else 0) | self._input_status[i]
        if self.nodes[-1].faulted:
            status |= ids.SW_FAULT
        self._on_feedback(i, (count, status, self._cycle, 0))

    def _on_inputs(self, i: int, bits: int) -> None:
        self.digital_inputs = bits
        status = self._input_status
        for axis, masks in enumerate(self._switch_masks):
            word = 0
            for mask, bit in masks:
                if bits & mask:
                    word |= bit
            status[axis] = word
        self._inputs_in = True
        self._release_held()

    def _release_held(self) -> None:
        held = self._held
        for axis in range(len(held)):
            if held[axis]:
                held[axis] = False
                self._deliver(axis, self._held_count[axis])

    def _latch(self, cycle: int) -> float:
        self._inputs_in = False
        return super()._latch(cycle)

    def _collected(self) -> None:
        if any(self._held):                               # no inputs this cycle: the last ones
            self.stale_inputs += 1
            self._release_held()

    # -- the cycle -----------------------------------------------------------------------------------
    def _output(self, axis: int, code: int, control: int, cycle: int) -> None:
        if not self.io_axes[axis]:
            super()._output(axis, code, control, cycle)
            return
        output, bit = self.wiring[axis]
        self._analog[output - 1] = max(-32767, min(32767, code))
        if control & CW_ENABLE:
            self._servo |= 1 << bit
        else:
            self._servo &= ~(1 << bit)
        if axis == self._last_io_axis:                     # every module axis written: both RPDOs for the next SYNC
            self._send(self._analog_id, ANALOG.pack(*self._analog))
            self._send(self._digital_id, bytes([self._servo & 0xFF]))

    def _stop(self) -> None:
        self._analog = [0] * ANALOG_OUTPUTS
        self._servo = 0
        self._send(self._analog_id, ANALOG.pack(*self._analog))
        self._send(self._digital_id, b"\x00")
        super()._stop()

    # -- before the run ------------------------------------------------------------------------------
    def prepare(self, deadline_s: float, deadline_ms: int, defaults: list | None = None) -> None:
        """Identify and configure the module and the encoders by SDO (module docstring); one line
        naming the node and the reason for each that cannot be used; then the drives and the card
        nodes of a mixed machine, as ``Cia402Backend.prepare`` does with ``deadline_s``,
        ``deadline_ms`` and ``defaults``."""
        self.nmt(NmtCommand.ENTER_PRE_OPERATIONAL)
        module = _Node(self, self.module_node_id)
        device_type = self._device_type(module, deadline_s)
        if device_type & 0xFFFF != PROFILE_401 or not (device_type >> 16) & IO_ANALOG_OUTPUTS:
            raise DeviceError(f"node {self.module_node_id} ([io] module_node_id): device type 0x{device_type:08X} "
                                  "is not a CiA 401 module with analog outputs (0x....0191, bit 3 of the high word)")
        t = 0.5
        m = self.module_node_id
        _map_pdo(module, 0, 0x1400, ids.cob_id(ids.RPDO1_BASE, m), [_entry(0x6200, 1, 8)], t)
        _map_pdo(module, 0, 0x1401, ids.cob_id(RPDO2_BASE, m), [_entry(0x6411, k, 16) for k in range(1, 5)], t)
        _map_pdo(module, 0, 0x1800, ids.cob_id(ids.TPDO1_BASE, m), [_entry(0x6000, 1, 8)], t)
        for axis, spec in enumerate(self.machine.axes):
            if self.io_axes[axis]:
                self._check_output_range(module, spec, t)
        for output, _ in self.wiring:
            _write(module, 0, 0x6443, output, "<B", 1, t, optional=True)
            _write(module, 0, 0x6444, output, "<i", 0, t, optional=True)
        self.identities = [dict(read_identity(module, 0, t), profile="cia401")]
        for axis, spec in enumerate(self.machine.axes):
            if not self.io_axes[axis]:
                continue
            node_id = self.node_ids[axis]
            device_type = self._device_type(_Node(self, node_id), deadline_s)
            if device_type & 0xFFFF != PROFILE_406:
                raise DeviceError(f"node {node_id} (axis {spec.name}): device type 0x{device_type:08X} is not a "
                                      "CiA 406 encoder (0x....0196)")
            step = self.sdo_upload(axis, 0x6005, 1, timeout_s=t)
            want = int(round(1e6 / spec.counts_per_mm))
            if step is not None and u32(step) != want:
                raise DeviceError(f"node {node_id} (axis {spec.name}): position step 0x6005:1 = {u32(step)} nm, "
                                      f"the machine file's {spec.counts_per_mm:g} counts/mm is {want} nm")
            _map_pdo(self, axis, 0x1800, ids.cob_id(ids.TPDO1_BASE, node_id), [_entry(0x6004, 0, 32)], t)
            self.identities.append(dict(read_identity(self, axis, t), profile="cia406"))
        if not all(self.io_axes):
            io_identities = self.identities
            super().prepare(deadline_s, deadline_ms, defaults)
            self.identities = io_identities + self.identities

    def _check_output_range(self, module: _Node, spec, timeout_s: float) -> None:
        """The module's stated range of ``spec``'s output against ``[axes.<n>.dac]`` (module
        docstring): nothing to check where the module has no scaling object; a mismatch of more
        than half a unit of the module's statement is one line naming both."""
        k = spec.io.output
        where = f"node {self.module_node_id} ([io] module_node_id): analog output {k} (axis {spec.name})"
        def read(index: int) -> bytes | None:               # None: the module has no such object
            try:
                data = module.sdo_upload(0, index, k, timeout_s)
            except SdoAbort as e:
                if e.code in OPTIONAL_ABORTS:
                    return None
                raise DeviceError(f"{where}: refused reading 0x{index:04X}:{k} (abort 0x{e.code:08X})") from None
            if data is None:
                raise DeviceError(f"{where}: no SDO answer reading 0x{index:04X}:{k}")
            return data

        scaling = read(OUTPUT_SCALING)
        if scaling is None:
            return
        unit, offset = read(OUTPUT_SI_UNIT), read(OUTPUT_OFFSET)
        if unit is None:
            raise DeviceError(f"{where}: states a scaling (0x{OUTPUT_SCALING:04X}:{k}) but no SI unit "
                                  f"(0x{OUTPUT_SI_UNIT:04X}:{k})")
        scaling_i, offset_i = i32(scaling), i32(offset) if offset is not None else 0
        stated = output_range_v(scaling_i, offset_i, u32(unit))
        if stated is None:
            raise DeviceError(f"{where}: SI unit 0x{u32(unit):08X} (0x{OUTPUT_SI_UNIT:04X}:{k}) is not a "
                                  "voltage; the machine file's D/A puts out volts")
        full_scale_v, offset_v = stated
        half_unit_v = 0.5 * volts_per_unit(u32(unit))
        if abs(offset_v) > half_unit_v:
            raise DeviceError(f"{where}: offset 0x{OUTPUT_OFFSET:04X}:{k} = {offset_v:g} V; the machine "
                                  "file's D/A is symmetric about 0 V")
        if abs(full_scale_v - spec.dac.range_v) > half_unit_v:
            raise DeviceError(f"{where}: the module's range is +-{full_scale_v:g} V "
                                  f"(0x{OUTPUT_SCALING:04X}:{k} = {scaling_i}), the machine file's "
                                  f"axes.{spec.name}.dac.range_v is {spec.dac.range_v:g} V")

    def _device_type(self, node: _Node, deadline_s: float) -> int:
        while True:
            data = node.sdo_upload(0, 0x1000, 0, 0.2)
            if data is not None:
                return u32(data)
            if self.clock() >= deadline_s:
                raise DeviceError(f"node {node.node_ids[0]}: no SDO answer (device type 0x1000)")
