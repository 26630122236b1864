"""``CardBackend`` over a python-can bus, speaking the protocol of driver/protocol/codec.py.

Every frame in and out goes through ``_send`` and ``dispatch``. Works with any python-can bus:
``local``, ``socketcan`` (vcan0 or a real interface), ``virtual``, or another interface.
"""

from __future__ import annotations

import time
from typing import Callable

import can

from driver.card.backend import CardBackend
from driver.protocol import cia402
from driver.protocol import codec as protocol
from driver.protocol import ids, sdo
from driver.protocol.codec import FrameKind
from driver.protocol.ids import NmtCommand, NmtState
from machine.errors import DeviceError
from machine.model import Profile

DEFAULT_LOST_AFTER_CYCLES = 3
DEFAULT_HEARTBEAT_TIMEOUT_S = 0.35
HEARTBEAT_OPERATIONAL = bytes([int(NmtState.OPERATIONAL)])
CONSUMER_TIME_FACTOR = 3                # a node watching the driver's heartbeat allows 3 periods
NOT_FAULTS = (ids.EmcyCode.NO_ERROR, ids.EmcyCode.PDO_LENGTH, ids.EmcyCode.PROTOCOL)
STOP_EMCY = (cia402.EMCY_REFERENCE_LIMIT, cia402.EMCY_EXTERNAL)
STOP_INPUT_BITS = ((ids.SW_NEGATIVE_LIMIT, "negative_limit"), (ids.SW_POSITIVE_LIMIT, "positive_limit"),
                   (ids.SW_ESTOP, "estop"))


class CanBackend(CardBackend):
    """A ``CardBackend`` speaking motioncard's CANopen-style protocol over a python-can bus: SYNC to
    latch, RPDO1 commands, TPDO1/TPDO2 feedback, heartbeats, EMCY and counters. ``tap``, when set, sees
    every frame in and out (the recorder's); ``dispatch`` is the one way in for received frames."""

    def __init__(self, bus: can.BusABC, node_ids: list[int], clock: Callable[[], float] = time.monotonic, *,
                 exact_positions: bool = False, lost_after_cycles: int = DEFAULT_LOST_AFTER_CYCLES,
                 lost_after_s: float = 0.0, heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S):
        """A node is lost when nothing came from it for ``lost_after_cycles`` cycles and, in addition,
        for at least ``lost_after_s`` seconds (0 in lockstep; real-time runs allow a few ms of
        scheduling hiccup before they call a node lost), or when its heartbeat stops."""
        super().__init__(node_ids, clock)
        self.bus = bus
        self.exact_positions = exact_positions
        # a node that has sent an exact-position frame (TPDO2) sends one every cycle: wait for it too
        self._expect_exact = [exact_positions] * len(node_ids)
        self.lost_after_cycles = lost_after_cycles
        self.lost_after_s = lost_after_s
        self._last_heard = [float("-inf")] * len(node_ids)
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.tx_errors = 0
        self.tap: Callable[[can.Message, bool], None] | None = None   # sees every frame (recorder)
        self.frames_in = 0
        self.frames_out = 0
        self.malformed_in = 0
        self.routes: dict[int, tuple[FrameKind, int]] = {}
        for i, n in enumerate(node_ids):
            for base, kind in ((ids.TPDO1_BASE, FrameKind.FEEDBACK), (ids.TPDO2_BASE, FrameKind.POSITION),
                               (ids.TPDO3_BASE, FrameKind.COUNTERS), (ids.EMCY_BASE, FrameKind.EMCY),
                               (ids.HEARTBEAT_BASE, FrameKind.HEARTBEAT)):
                self.routes[ids.cob_id(base, n)] = (kind, i)
        self.command_ids = [ids.cob_id(ids.RPDO1_BASE, n) for n in node_ids]
        # SDO answers (0x580 + id) of the node ``sdo_upload`` is reading, only while it waits: another
        # master's SDO traffic during a run is not collected (no allocation, no growth in the cycle)
        self._sdo_answer_id = -1
        self._sdo_answers: list[bytes] = []
        self._tx: dict[int, can.Message] = {}
        self._handlers = {
            FrameKind.FEEDBACK: (protocol.decode_feedback, self._on_feedback),
            FrameKind.POSITION: (protocol.decode_position, self._on_position),
            FrameKind.HEARTBEAT: (protocol.decode_heartbeat, self._on_heartbeat),
            FrameKind.EMCY: (protocol.decode_emcy, self._on_emcy),
            FrameKind.COUNTERS: (protocol.decode_counters, self._on_counters),
        }
        self.restored: list[list[str]] = [[] for _ in node_ids]   # per node, the PDOs ``prepare`` rewrote
        self._pending = 0
        self._stop_inputs = [0] * len(node_ids)   # the status word's stop-input bits, as last seen
        self._complete = [False] * len(node_ids)
        self._cycle = 0
        self.master_node_id = 0               # produce_heartbeat(): the driver's own heartbeat
        self._heartbeat_period_s = 0.0
        self._next_heartbeat_s = float("inf")

    # -- frames out ------------------------------------------------------------------------------
    def _send(self, can_id: int, data: bytes) -> None:
        msg = self._tx.get(can_id)
        if msg is None:
            msg = self._tx[can_id] = can.Message(arbitration_id=can_id, is_extended_id=False)
        msg.data = data                               # reused: one Message per identifier, no per-frame objects
        msg.dlc = len(data)
        try:
            self.bus.send(msg)
            self.frames_out += 1
        except (can.CanError, OSError):
            self.tx_errors += 1
            return
        if self.tap is not None:
            self.tap(msg, True)

    def produce_heartbeat(self, node_id: int, period_s: float) -> None:
        """Send the driver's own heartbeat (0x700 + ``node_id``, state OPERATIONAL) every ``period_s``,
        checked once per cycle and while servicing: what a drive's heartbeat consumer (0x1016)
        watches to notice a dead master."""
        self.master_node_id = node_id
        self._heartbeat_period_s = period_s
        self._next_heartbeat_s = self.clock()

    def _beat(self, now: float) -> None:
        if now >= self._next_heartbeat_s:
            self._send(ids.HEARTBEAT_BASE + self.master_node_id, HEARTBEAT_OPERATIONAL)
            self._next_heartbeat_s += self._heartbeat_period_s
            if self._next_heartbeat_s <= now:
                self._next_heartbeat_s = now + self._heartbeat_period_s

    def nmt(self, command: NmtCommand, node_id: int = ids.NMT_ALL_NODES) -> None:
        """Send an NMT command to ``node_id`` (0: every node)."""
        self._send(ids.NMT_ID, protocol.encode_nmt(command, node_id))

    def _start(self) -> None:
        self.nmt(NmtCommand.START)

    def _stop(self) -> None:
        self.nmt(NmtCommand.ENTER_PRE_OPERATIONAL)   # at once: the nodes' SYNC timeout runs from the last SYNC
        self.unwatch_master()

    def unwatch_master(self) -> None:
        """At a clean stop (nodes in PRE-OPERATIONAL), the nodes stop watching the driver's heartbeat
        (0x1016:1 = 0): only a driver that dies, not one that ends its run, leaves them without it."""
        if not self.master_node_id:
            return
        from driver.card.configuration import write_optional
        for axis in range(len(self.node_ids)):
            write_optional(self, axis, 0x1016, 1, "<I", 0, timeout_s=0.2)

    def _reset(self) -> None:
        for node in self.nodes:
            node.expect_boot = True
        self.nmt(NmtCommand.RESET_NODE)

    def _latch(self, cycle: int) -> float:
        self._cycle = cycle
        complete = self._complete
        for i in range(len(complete)):
            complete[i] = False
        self._pending = len(complete)
        t = self.clock()
        self._send(ids.SYNC_ID, self._sync_payload(cycle))
        return t

    def _sync_payload(self, cycle: int) -> bytes:
        """The SYNC's data: the counter (card nodes echo it)."""
        return protocol.encode_sync(cycle)

    def _output(self, axis: int, code: int, control: int, cycle: int) -> None:
        self._send(self.command_ids[axis], protocol.encode_command(code, control, cycle))

    # -- frames in -------------------------------------------------------------------------------
    def dispatch(self, msg: can.Message) -> None:
        """Every received frame passes here: route by identifier, decode (a wrong length is counted),
        handle. Public so that a frame from elsewhere (a fuzzer, a capture) takes the same path."""
        self.frames_in += 1
        if self.tap is not None:
            self.tap(msg, False)
        route = self.routes.get(msg.arbitration_id)
        if route is None or msg.is_extended_id or msg.is_remote_frame:
            if msg.arbitration_id == self._sdo_answer_id and not msg.is_extended_id:
                self._sdo_answers.append(bytes(msg.data))
            return                                   # SYNC/commands echoed, other nodes: not ours
        kind, i = route
        self.nodes[i].heard = True
        decode, handle = self._handlers[kind]
        v = decode(bytes(msg.data))
        if v is None:
            self.malformed_in += 1
            return
        handle(i, v)

    def _on_feedback(self, i: int, v: tuple[int, int, int, int]) -> None:
        fb = self.feedback[i]
        fb.count, fb.status, fb.echo, fb.misses = v
        fb.stamp_s = self.clock()
        stop_inputs = fb.status & ids.SW_STOP_INPUTS
        if stop_inputs != self._stop_inputs[i]:       # a limit switch or the E-stop changed
            self._stop_inputs[i] = stop_inputs
            self.input_changed(i, {name for bit, name in STOP_INPUT_BITS if stop_inputs & bit})
        if fb.status & ids.SW_FAULT and not self.nodes[i].faulted:
            self.nodes[i].faulted = True              # its EMCY may have been lost: the status says it too
            self.emit(self.nodes[i].node_id, "fault", f"status word 0x{fb.status:04X}: drive fault")
        fb.fresh = fb.echo == self._cycle
        if fb.fresh and not self._expect_exact[i]:
            self._mark_complete(i)

    def _on_position(self, i: int, p: float) -> None:
        fb = self.feedback[i]
        fb.position_mm_exact = p
        fb.has_exact = True
        self._expect_exact[i] = True
        if fb.fresh:                                  # same sender: follows its feedback frame
            self._mark_complete(i)

    def _on_emcy(self, i: int, v: tuple[int, int, int, int, int]) -> None:
        node = self.nodes[i]
        node.last_emcy = v
        node.emcy_count += 1
        # bad frames are reported (0x8210, 0x8200) but the drive runs on, and a stop input is an input
        # (the backend of the profile reports it: ``_on_stop_emcy``); anything else is a drive fault
        if v[0] in NOT_FAULTS:
            node.faulted = False
        elif v[0] in STOP_EMCY:
            self._on_stop_emcy(i, v)
        else:
            node.faulted = True
        kind_name = "emcy_reset" if v[0] == ids.EmcyCode.NO_ERROR else "emcy"
        self.emit(node.node_id, kind_name, f"code 0x{v[0]:04X} register 0x{v[1]:02X} detail {v[2]} count {v[3]}")

    def _on_stop_emcy(self, i: int, v: tuple[int, int, int, int, int]) -> None:
        """A CiA 402 drive's EMCY for a stop input (limit switch, E-stop): not a fault; the Cia402Backend
        turns it into the input."""

    def _on_counters(self, i: int, v: tuple[int, int, int, int, int]) -> None:
        self.nodes[i].counters = v

    def _mark_complete(self, i: int) -> None:
        if not self._complete[i]:
            self._complete[i] = True
            self._pending -= 1

    def _on_heartbeat(self, i: int, s: int) -> None:
        node = self.nodes[i]
        node.last_heartbeat_s = self.clock()
        try:
            state = NmtState(s)
        except ValueError:
            self.malformed_in += 1
            return
        if state is NmtState.BOOT_UP:
            node.boot_count += 1
            if node.expect_boot:
                node.expect_boot = False
            else:
                node.rebooted = True
            self.emit(node.node_id, "boot_up", f"boot-up message #{node.boot_count}")
            state = NmtState.PRE_OPERATIONAL
        if state is not node.state:
            if node.state is not None:
                self.emit(node.node_id, "state", f"{node.state.name} -> {state.name}")
            node.state = state
        if node.lost:
            node.lost = False
            self.emit(node.node_id, "found", "heartbeat again")

    def _check_heartbeats(self, now: float) -> None:
        for node in self.nodes:
            hb = node.last_heartbeat_s
            if not node.lost and hb == hb and now - hb > self.heartbeat_timeout_s:
                node.lost = True
                self.emit(node.node_id, "lost", f"no heartbeat for {now - hb:.3f} s")

    def _collect(self, cycle: int, deadline_s: float) -> int:
        bus = self.bus
        clock = self.clock
        while self._pending > 0:
            left = deadline_s - clock()
            msg = bus.recv(timeout=left if left > 0.0 else 0.0)   # past the deadline: only what is queued
            if msg is None:
                break
            self.dispatch(msg)
        self._collected()
        fresh = 0
        complete = self._complete
        for i, node in enumerate(self.nodes):        # beyond the axes: nodes that carry no position (an I/O module)
            if i < len(complete) and complete[i]:
                fresh += 1
            if node.heard:                            # fresh, late or any other frame: alive
                node.missing_cycles = 0
                node.heard = False
                self._last_heard[i] = clock()
            else:
                node.missing_cycles += 1
                if (node.missing_cycles >= self.lost_after_cycles and not node.lost
                        and clock() - self._last_heard[i] >= self.lost_after_s):
                    node.lost = True
                    self.emit(node.node_id, "lost", f"nothing received for {node.missing_cycles} cycles")
        now = clock()
        self._check_heartbeats(now)
        self._beat(now)
        return fresh

    def _collected(self) -> None:
        """The cycle's frames are in (or its deadline passed): a profile that holds frames back hands them over."""

    # -- before the run --------------------------------------------------------------------------
    def prepare(self, deadline_s: float, deadline_ms: int, defaults: list | None = None) -> None:
        """Check, by SDO, that no node is something other than a card node (a CiA 402 drive needs
        ``Cia402Backend``: the machine file's ``profile``), and put back the card layout of
        ``defaults`` (each node's object dictionary) where another master remapped a PDO; the
        rewritten PDOs are in ``restored``. A node without an SDO server passes as it is."""
        self.restored = [[] for _ in self.node_ids]
        self.prepare_card_nodes(range(len(self.node_ids)), defaults)

    def prepare_card_nodes(self, axes, defaults: list | None) -> None:
        """``prepare`` for the card nodes of ``axes`` (a mixed machine's card axes, or every axis)."""
        from driver.card.configuration import profile_of, restore_card_layout, u32
        for axis in axes:
            node_id = self.node_ids[axis]
            data = self.sdo_upload(axis, 0x1000, 0, timeout_s=0.2)
            if data is None:
                continue
            device_type = u32(data)
            if profile_of(device_type, None) is Profile.CIA402:
                raise DeviceError(f"node {node_id} is a CiA 402 drive (device type 0x{device_type:08X}), the "
                                      f"machine file says profile \"card\": set profile = \"cia402\" for its axis")
            if defaults is not None:
                self.restored[axis] = restore_card_layout(self, axis, defaults[axis])
            self.watch_master(axis)

    def watch_master(self, axis: int) -> str | None:
        """With a heartbeat of its own (``produce_heartbeat``), make ``axis``'s node watch it: 0x1016:1
        = (driver's node id << 16) | 3 periods in ms. A node without 0x1016 is noted (returned), not
        an error."""
        from driver.card.configuration import write_optional
        if not self.master_node_id:
            return None
        consumer_ms = int(round(CONSUMER_TIME_FACTOR * self._heartbeat_period_s * 1e3))
        return write_optional(self, axis, 0x1016, 1, "<I", (self.master_node_id << 16) | min(consumer_ms, 0xFFFF))

    # -- SDO (identification, configuration; never in the cycle) ----------------------------------
    def sdo_upload(self, axis: int, index: int, subindex: int, timeout_s: float = 0.5) -> bytes | None:
        """Read object ``index:subindex`` of ``axis``'s node by SDO (expedited or segmented), serving
        the bus while it waits. None when the node does not answer within ``timeout_s`` per frame
        (no SDO server); raises ``driver.protocol.sdo.SdoAbort`` when the node refuses."""
        return self.node_sdo_upload(self.node_ids[axis], index, subindex, timeout_s)

    def node_sdo_upload(self, node_id: int, index: int, subindex: int, timeout_s: float = 0.5) -> bytes | None:
        """``sdo_upload`` of any node by its id (a node that is no axis's: an I/O module)."""
        answers = self._sdo_answers
        request_id = ids.cob_id(ids.SDO_RX_BASE, node_id)
        self._sdo_answer_id = ids.cob_id(ids.SDO_TX_BASE, node_id)
        try:
            return self._sdo_upload(answers, request_id, index, subindex, timeout_s)
        finally:
            self._sdo_answer_id = -1
            answers.clear()

    def sdo_download(self, axis: int, index: int, subindex: int, data: bytes, timeout_s: float = 0.5) -> bool:
        """Write 1-4 bytes to ``index:subindex`` of ``axis``'s node by SDO (expedited), serving the bus
        while it waits. False when the node does not answer within ``timeout_s``; raises
        ``driver.protocol.sdo.SdoAbort`` when it refuses."""
        return self.node_sdo_download(self.node_ids[axis], index, subindex, data, timeout_s)

    def node_sdo_download(self, node_id: int, index: int, subindex: int, data: bytes, timeout_s: float = 0.5) -> bool:
        """``sdo_download`` to any node by its id."""
        self._sdo_answer_id = ids.cob_id(ids.SDO_TX_BASE, node_id)
        try:
            got = self._sdo_exchange(self._sdo_answers, ids.cob_id(ids.SDO_RX_BASE, node_id),
                                     sdo.download_request(index, subindex, data),
                                     lambda f: sdo.download_answer(f, index, subindex), timeout_s)
            return got is not None
        finally:
            self._sdo_answer_id = -1
            self._sdo_answers.clear()

    def _sdo_exchange(self, answers: list[bytes], request_id: int, frame: bytes, parse, timeout_s: float):
        """Send one SDO request and serve the bus until ``parse`` accepts an answer (or ``timeout_s``)."""
        answers.clear()
        self._send(request_id, frame)
        deadline = self.clock() + timeout_s
        while True:
            while answers:
                got = parse(answers.pop(0))
                if got is not None:
                    return got
            if self.clock() >= deadline:
                return None
            self._service(min(deadline, self.clock() + 0.01))

    def _sdo_upload(self, answers: list[bytes], request_id: int, index: int, subindex: int,
                    timeout_s: float) -> bytes | None:
        """The transfer itself: initiate, then segments while the server says more follow."""
        def exchange(frame: bytes, parse):
            return self._sdo_exchange(answers, request_id, frame, parse, timeout_s)

        first = exchange(sdo.upload_request(index, subindex), lambda f: sdo.initiate_answer(f, index, subindex))
        if first is None:
            return None
        if first.data is not None:
            return first.data
        data, toggle = b"", 0
        while True:
            seg = exchange(sdo.segment_request(toggle), lambda f, t=toggle: sdo.segment_answer(f, t, index, subindex))
            if seg is None:
                return None
            data += seg[0]
            toggle ^= 0x10
            if seg[1]:
                return data if first.size is None else data[:first.size]

    def _service(self, deadline_s: float) -> None:
        bus = self.bus
        while True:
            left = deadline_s - self.clock()
            msg = bus.recv(timeout=max(0.0, left))
            if msg is None:
                break
            self.dispatch(msg)
            if left <= 0:
                continue                              # drain what is already queued
        now = self.clock()
        self._check_heartbeats(now)
        self._beat(now)
