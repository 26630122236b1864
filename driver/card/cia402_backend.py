"""``CardBackend`` for CiA 402 servo drives in cyclic synchronous velocity mode (CSV), over a
python-can bus: the driver as a configuring CANopen master.

Where the card has a D/A code and an encoder count, a CSV drive has a target velocity (0x60FF) and a
position actual value (0x6064); ``AxisSpec.command`` makes the controller's code a target velocity
in increments per second, so everything above the seam is unchanged.

* ``prepare()`` (before the run, nodes in PRE-OPERATIONAL): reads each node's device type (0x1000)
  and identity (0x1018) by SDO and refuses a node that is not a CiA 402 drive, or one whose 0x6502
  lacks CSV; then maps RPDO1 = 0x6040 + 0x60FF and TPDO1 = 0x6041 + 0x6064 (transmission type 1:
  on every SYNC), sets the RPDO1 deadline (0x1400:05) to the card's watchdog, invalidates TPDO2-4,
  writes the cycle period (0x1006) and interpolation period (0x60C2) where the drive has them
  (optional on real drives: absent or read-only is not an error), selects mode 9 (0x6060) and reads
  0x1019: the SYNC carries a counter only when the drive asks for one (``driver.card.configuration``).
* Per cycle: the card's control word becomes the controlword that walks the power state machine
  one step per cycle toward OPERATION ENABLED while ENABLE is set (shutdown, switch on, enable
  operation); without ENABLE a driving drive gets a quick stop (it ramps down to SWITCH ON
  DISABLED rather than coasting), an idle one shutdown (READY TO SWITCH ON); in FAULT disable
  voltage, and a fault reset (rising edge) for FAULT_RESET. The statusword maps onto the card's status bits (ENABLED in
  OPERATION ENABLED, FAULT in FAULT and FAULT REACTION ACTIVE, SATURATED for bit 11, COMMAND_HELD
  for the warning bit); ``drive_states`` keeps the decoded state, ``statuswords`` the raw word.
  A CSV TPDO has no SYNC echo: a TPDO1 received after SYNC k counts as cycle k's.
* ``stop()`` is the safe stop: quick stop (controlword 0x0002) SYNC by SYNC until no drive is in
  OPERATION ENABLED or ramping (at most ``STOP_TIMEOUT_S``), then disable voltage, then NMT
  PRE-OPERATIONAL.

A machine may mix the two profiles (a retrofit that replaced some servo packs by CiA 402 drives and
kept the others behind card nodes): ``drives[axis]`` False makes that axis a card node, run exactly
as ``CanBackend`` runs it (its command frame, its feedback with the SYNC echo, its exact position,
the card layout restored by ``prepare``), on the same SYNC. The card nodes need the SYNC counter, so
a mix with a drive that takes SYNC without one (0x1019 absent or 0) is refused by ``prepare``.
"""

from __future__ import annotations

import struct
import time
from typing import Callable

import can

from driver.card.can_backend import CanBackend
from driver.card.configuration import configure_cia402_drive, u32
from driver.protocol import cia402, ids, sdo
from driver.protocol import codec as protocol
from driver.protocol.cia402 import (
    CMD_DISABLE_VOLTAGE,
    CMD_ENABLE_OPERATION,
    CMD_FAULT_RESET,
    CMD_QUICK_STOP,
    CMD_SHUTDOWN,
    CMD_SWITCH_ON,
    SW_INTERNAL_LIMIT,
    SW_WARNING,
    DriveState,
)
from driver.protocol.codec import FrameKind
from driver.protocol.ids import CW_ENABLE, CW_FAULT_RESET, NmtCommand
from machine.errors import DeviceError

DRIVE_COMMAND = struct.Struct("<Hi")      # RPDO1: controlword, target velocity (inc/s)
DRIVE_FEEDBACK = struct.Struct("<Hi")     # TPDO1: statusword, position actual (inc)
STOP_TIMEOUT_S = 2.0
DIGITAL_INPUTS = ((cia402.DI_NEGATIVE_LIMIT, "negative_limit"), (cia402.DI_POSITIVE_LIMIT, "positive_limit"),
                  (cia402.DI_ESTOP, "estop"))                   # 0x60FD bits that stop a run
MOVING = (DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE, DriveState.FAULT_REACTION_ACTIVE)
FAULTS = (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE)
ENABLE_STEP = {DriveState.SWITCH_ON_DISABLED: CMD_SHUTDOWN, DriveState.READY_TO_SWITCH_ON: CMD_SWITCH_ON,
               DriveState.SWITCHED_ON: CMD_ENABLE_OPERATION, DriveState.OPERATION_ENABLED: CMD_ENABLE_OPERATION}


def decode_drive_feedback(data: bytes) -> tuple[int, int] | None:
    """A CiA 402 drive's TPDO1: (statusword, position actual value in increments), or None for a wrong
    length.
    """
    return DRIVE_FEEDBACK.unpack(data) if len(data) == DRIVE_FEEDBACK.size else None


def card_status(statusword: int, state: DriveState | None) -> int:
    """The card's status bits (``driver.protocol.ids.StatusWord``) for a CiA 402 statusword."""
    status = 0
    if state is DriveState.OPERATION_ENABLED:
        status |= ids.SW_ENABLED
    if state in FAULTS:
        status |= ids.SW_FAULT
    if statusword & SW_INTERNAL_LIMIT:
        status |= ids.SW_SATURATED
    if statusword & SW_WARNING:
        status |= ids.SW_COMMAND_HELD
    return status


def controlword_for(state: DriveState | None, control: int) -> int:
    """The controlword that moves a drive in ``state`` one step toward what the card's ``control``
    asks (module docstring)."""
    if state in FAULTS:
        return CMD_FAULT_RESET if control & CW_FAULT_RESET else CMD_DISABLE_VOLTAGE
    if state in (DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE) and not control & CW_ENABLE:
        return CMD_QUICK_STOP                   # disabled while driving: ramp down, do not coast
    if state is DriveState.QUICK_STOP_ACTIVE:
        return CMD_QUICK_STOP                   # let the ramp finish (then SWITCH ON DISABLED)
    if not control & CW_ENABLE:
        return CMD_SHUTDOWN
    return ENABLE_STEP.get(state, CMD_DISABLE_VOLTAGE) if state is not None else CMD_SHUTDOWN


class Cia402Backend(CanBackend):
    """``CanBackend`` whose nodes are CiA 402 drives in CSV, and card nodes where ``drives`` says so
    (module docstring)."""

    def __init__(self, bus: can.BusABC, node_ids: list[int], clock: Callable[[], float] = time.monotonic, *,
                 period_s: float, drives: list[bool] | None = None, exact_positions: bool = False, **kw):
        """Parameters
        ----------
        bus : can.BusABC
            Any python-can bus, opened by the caller.
        node_ids : list of int
            The node of each axis, in the machine's axis order.
        clock : callable
            The backend's clock, in seconds.
        period_s : float
            The control period: the drives' interpolation period (0x60C2) and the SYNC period.
        drives : list of bool, optional
            Per axis, whether its node is a CiA 402 drive (else a card node); None: every axis.
        exact_positions : bool
            As for ``CanBackend``.
        **kw
            The rest of ``CanBackend``'s keywords (``lost_after_cycles``, ``heartbeat_timeout_s``, ...).
        """
        super().__init__(bus, node_ids, clock, exact_positions=exact_positions, **kw)
        self.period_s = period_s
        self.drives = [True] * len(node_ids) if drives is None else [bool(d) for d in drives]
        if len(self.drives) != len(node_ids):
            raise ValueError(f"{len(self.drives)} drive flags for {len(node_ids)} nodes")
        self.cards = [not d for d in self.drives]     # the card nodes (a subclass may take some axes itself)
        for i, n in enumerate(node_ids):
            if not self.drives[i]:
                continue
            self.routes.pop(ids.cob_id(ids.TPDO2_BASE, n), None)     # a drive has no exact-position or counters TPDO
            self.routes.pop(ids.cob_id(ids.TPDO3_BASE, n), None)
            self.routes[ids.cob_id(ids.TPDO1_BASE, n)] = (FrameKind.DRIVE_FEEDBACK, i)
            self._expect_exact[i] = False
        self._handlers[FrameKind.DRIVE_FEEDBACK] = (decode_drive_feedback, self._on_drive_feedback)
        self.drive_states: list[DriveState | None] = [None] * len(node_ids)
        self.statuswords = [0] * len(node_ids)
        self.controlwords = [0] * len(node_ids)
        self.identities: list[dict] = []
        self.sync_counter = True
        self.homing_start = [False] * len(node_ids)   # homing mode (6): bit 4 set in OPERATION ENABLED starts it

    # -- before the run --------------------------------------------------------------------------
    def prepare(self, deadline_s: float, deadline_ms: int, defaults: list | None = None) -> None:
        """Identify and configure every drive by SDO (module docstring; ``deadline_s`` and
        ``deadline_ms``, the cycle's feedback deadline, set the drives' timing), and check the card nodes and
        restore their layout from ``defaults`` (per axis, a card node's object dictionary; only the
        card axes' entries are used); raises ``MotionCardError`` naming the node, the object and the
        reason when one cannot be used."""
        self.nmt(NmtCommand.ENTER_PRE_OPERATIONAL)
        drive_axes = [a for a in range(len(self.node_ids)) if self.drives[a]]
        self.identities = [configure_cia402_drive(self, axis, self.period_s, deadline_ms, deadline_s)
                           for axis in drive_axes]
        for axis in drive_axes:
            self.read_inputs(axis)                     # a switch or E-stop already active refuses the start
        self.sync_counter = all(i["sync_counter_overflow"] for i in self.identities)
        card_axes = [a for a in range(len(self.node_ids)) if self.cards[a]]
        if card_axes:
            if not self.sync_counter:
                without = [i["node_id"] for i in self.identities if not i["sync_counter_overflow"]]
                raise DeviceError(
                    f"node(s) {', '.join(map(str, without))}: CiA 402 drive(s) that take SYNC without a counter "
                    f"(0x1019 absent or 0), and card node(s) {', '.join(str(self.node_ids[a]) for a in card_axes)} "
                    "echo the counter: one bus cannot serve both; put these axes on one profile")
            self.prepare_card_nodes(card_axes, defaults)

    def read_inputs(self, axis: int) -> set[str] | None:
        """The stop inputs active now on ``axis``'s drive, from 0x60FD by SDO (None: the drive has no
        0x60FD); recorded as the axis's active inputs."""
        try:
            data = self.sdo_upload(axis, 0x60FD, 0, timeout_s=0.2)
        except sdo.SdoAbort:
            return None
        if data is None:
            return None
        bits = u32(data)
        active = {name for bit, name in DIGITAL_INPUTS if bits & bit}
        self.input_changed(axis, active)
        return active

    def _on_stop_emcy(self, i: int, v: tuple[int, int, int, int, int]) -> None:
        """EMCY 0x8612 (a limit switch reached; its detail byte has the 0x60FD bits of the switch) or
        0x9000 (the E-stop): the drive has stopped itself; the run stops the other axes."""
        code, detail = v[0], v[2]
        if code == cia402.EMCY_EXTERNAL:
            names = {"estop"}
        else:                                          # which switch: the detail byte, if the drive gives it
            names = {name for bit, name in DIGITAL_INPUTS[:2] if detail & bit} or {"limit"}
        # the drive sends it on the rising edge only, so each EMCY is a new trip, whatever was seen before
        # (without 0x60FD in a PDO the driver does not see a switch released)
        self.input_changed(i, self.active_inputs[i] - names)
        self.input_changed(i, self.active_inputs[i] | names)

    def _on_emcy(self, i: int, v: tuple[int, int, int, int, int]) -> None:
        super()._on_emcy(i, v)
        if v[0] == ids.EmcyCode.NO_ERROR and "estop" in self.active_inputs[i]:
            self.input_changed(i, self.active_inputs[i] - {"estop"})       # released (or a fault reset)

    # -- the cycle -------------------------------------------------------------------------------
    def _sync_payload(self, cycle: int) -> bytes:
        return super()._sync_payload(cycle) if self.sync_counter else b""   # 0x1019 = 0 or absent: no counter

    def _output(self, axis: int, code: int, control: int, cycle: int) -> None:
        if not self.drives[axis]:
            super()._output(axis, code, control, cycle)
            return
        word = controlword_for(self.drive_states[axis], control)
        if self.homing_start[axis] and self.drive_states[axis] is DriveState.OPERATION_ENABLED and control & CW_ENABLE:
            word |= cia402.CW_NEW_SET_POINT           # the rising edge starts the drive's homing
        self.controlwords[axis] = word
        self._send(self.command_ids[axis], DRIVE_COMMAND.pack(word, code))

    def _on_drive_feedback(self, i: int, v: tuple[int, int]) -> None:
        statusword, position = v
        state = DriveState.from_statusword(statusword)
        self.statuswords[i] = statusword
        if state is not self.drive_states[i]:
            if self.drive_states[i] is not None:
                self.emit(self.node_ids[i], "drive_state", f"{self.drive_states[i].name} -> "
                          f"{state.name if state else f'unknown 0x{statusword:04X}'}")
            self.drive_states[i] = state
        self._on_feedback(i, (position, card_status(statusword, state), self._cycle, 0))

    # -- the safe stop ---------------------------------------------------------------------------
    def _stop(self) -> None:
        if any(self.drives):                          # without drives: pre-operational at once, as CanBackend
            self.safe_stop()
        self.nmt(NmtCommand.ENTER_PRE_OPERATIONAL)
        self.unwatch_master()

    def safe_stop(self, timeout_s: float = STOP_TIMEOUT_S) -> bool:
        """Quick stop every moving drive, SYNC by SYNC, until none is moving; then disable voltage.
        True when every drive stopped within ``timeout_s``."""
        clock = self.clock
        deadline = clock() + timeout_s
        cycle = self._cycle
        stopped = False
        while True:
            moving = [s in MOVING for s in self.drive_states]
            stopped = not any(moving)
            for i, m in enumerate(moving):
                if self.drives[i]:
                    self._send(self.command_ids[i], DRIVE_COMMAND.pack(CMD_QUICK_STOP if m else CMD_DISABLE_VOLTAGE, 0))
                elif self.cards[i]:                    # a card node: zero output, disabled
                    self._send(self.command_ids[i], protocol.encode_command(0, 0, cycle))
            cycle = ids.next_sync_counter(cycle)
            t = self.latch(cycle)
            self.collect(cycle, t + max(0.1, self.period_s))
            if stopped or clock() >= deadline:
                break
            self._service(t + self.period_s)          # one SYNC per period, as the drives expect
        self._cycle = cycle
        return stopped
