"""``CardBackend`` over a python-can bus, speaking the protocol of driver/protocol/codec.py.

Every frame in and out goes through ``_send`` and ``dispatch``. Works with any python-can bus:
``local``, ``socketcan`` (vcan0 or a real interface), ``virtual``, or another interface.
The backend does the process data (SYNC, RPDO1 out, TPDO1-3 in) itself; the rest of CANopen is in
parts of their own, as canopen splits them: ``nmt`` (driver/card/nmt_master.py: NMT commands, the
driver's heartbeat and the nodes'), ``emcy`` (driver/card/emcy_consumer.py) and ``sdo``
(driver/card/sdo_client.py), each sending through ``_send`` so that the recorder sees every frame.
"""

from __future__ import annotations

import time
from typing import Callable

import can

from driver.card.backend import CardBackend
from driver.card.emcy_consumer import EmcyConsumer, EmcyMeaning
from driver.card.nmt_master import DEFAULT_HEARTBEAT_TIMEOUT_S, NmtMaster
from driver.card.sdo_client import SdoClient
from driver.protocol import codec as protocol
from driver.protocol import ids
from driver.protocol.codec import FrameKind
from driver.protocol.ids import NmtCommand
from machine.errors import DeviceError
from machine.model import Profile

DEFAULT_LOST_AFTER_CYCLES = 3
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
        scheduling hiccup before they call a node lost), or when its heartbeat stops.

        Parameters
        ----------
        bus : can.BusABC
            Any python-can bus (``local``, ``socketcan``, ``virtual``, ...), opened by the caller.
        node_ids : list of int
            The node of each axis, in the machine's axis order.
        clock : callable
            The backend's clock, in seconds.
        exact_positions : bool
            Also take the emulator's exact positions (TPDO2), and wait for them each cycle.
        lost_after_cycles : int
            Silent cycles after which a node is lost.
        lost_after_s : float
            Silence, in s, that must also have passed (see above).
        heartbeat_timeout_s : float
            Silence of a node's heartbeat, in s, after which it is lost.
        """
        super().__init__(node_ids, clock)
        self.bus = bus
        self.exact_positions = exact_positions
        # a node that has sent an exact-position frame (TPDO2) sends one every cycle: wait for it too
        self._expect_exact = [exact_positions] * len(node_ids)
        self.lost_after_cycles = lost_after_cycles
        self.lost_after_s = lost_after_s
        self._last_heard = [float("-inf")] * len(node_ids)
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
        self._tx: dict[int, can.Message] = {}
        self.nmt_master = NmtMaster(self._send, clock, self.emit, self.nodes, heartbeat_timeout_s)
        self.emcy = EmcyConsumer(self.emit)
        self.sdo = SdoClient(self._send, clock, self._service)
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

    @property
    def heartbeat_timeout_s(self) -> float:
        """Silence, in seconds, after which a node that has sent a heartbeat is lost."""
        return self.nmt_master.heartbeat_timeout_s

    @property
    def master_node_id(self) -> int:
        """The driver's own node id for its heartbeat (0: it sends none)."""
        return self.nmt_master.node_id

    def produce_heartbeat(self, node_id: int, period_s: float) -> None:
        """Send the driver's own heartbeat (0x700 + ``node_id``, state OPERATIONAL) every ``period_s``,
        checked once per cycle and while servicing: what a drive's heartbeat consumer (0x1016)
        watches to notice a dead master."""
        self.nmt_master.produce_heartbeat(node_id, period_s)

    def nmt(self, command: NmtCommand, node_id: int = ids.NMT_ALL_NODES) -> None:
        """Send NMT ``command`` to ``node_id`` (0: every node)."""
        self.nmt_master.command(command, node_id)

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
        """Every received frame ``msg`` passes here: route by identifier, decode (a wrong length is counted),
        handle. Public so that a frame from elsewhere (a fuzzer, a capture) takes the same path."""
        self.frames_in += 1
        if self.tap is not None:
            self.tap(msg, False)
        route = self.routes.get(msg.arbitration_id)
        if route is None or msg.is_extended_id or msg.is_remote_frame:
            self.sdo.offer(msg)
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
        # a stop input is an input: the backend of the profile reports it (``_on_stop_emcy``)
        if self.emcy.receive(self.nodes[i], v) is EmcyMeaning.STOP_INPUT:
            self._on_stop_emcy(i, v)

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
        if not self.nmt_master.on_heartbeat(self.nodes[i], s):
            self.malformed_in += 1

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
        self.nmt_master.tick(clock())
        return fresh

    def _collected(self) -> None:
        """The cycle's frames are in (or its deadline passed): a profile that holds frames back hands them over."""

    # -- before the run --------------------------------------------------------------------------
    def prepare(self, deadline_s: float, deadline_ms: int, defaults: list | None = None) -> None:
        """Before the run (``deadline_s``, ``deadline_ms``: the cycle's feedback deadline, which the
        card layout does not use). Check, by SDO, that no node is something other than a card node (a CiA 402 drive needs
        ``Cia402Backend``: the machine file's ``profile``), and put back the card layout of
        ``defaults`` (each node's object dictionary) where another master remapped a PDO; the
        rewritten PDOs are in ``restored``. A node without an SDO server passes as it is."""
        self.restored = [[] for _ in self.node_ids]
        self.prepare_card_nodes(range(len(self.node_ids)), defaults)

    def prepare_card_nodes(self, axes, defaults: list | None) -> None:
        """``prepare`` for the card nodes of ``axes`` (a mixed machine's card axes, or every axis), their
        layouts restored from ``defaults`` (per axis, the node's object dictionary; None: not restored)."""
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
        return write_optional(self, axis, 0x1016, 1, "<I",
                              (self.master_node_id << 16) | self.nmt_master.consumer_time_ms())

    # -- SDO (identification, configuration; never in the cycle) ----------------------------------
    def sdo_upload(self, axis: int, index: int, subindex: int, timeout_s: float = 0.5) -> bytes | None:
        """Read object ``index``:``subindex`` of ``axis``'s node by SDO (expedited or segmented), serving
        the bus while it waits. None when the node does not answer within ``timeout_s`` per frame
        (no SDO server); raises ``driver.protocol.sdo.SdoAbort`` when the node refuses."""
        return self.node_sdo_upload(self.node_ids[axis], index, subindex, timeout_s)

    def node_sdo_upload(self, node_id: int, index: int, subindex: int, timeout_s: float = 0.5) -> bytes | None:
        """``sdo_upload`` of object ``index``:``subindex`` of any node by its id ``node_id`` (a node that
        is no axis's: an I/O module), waiting ``timeout_s`` per frame."""
        return self.sdo.upload(node_id, index, subindex, timeout_s)

    def sdo_download(self, axis: int, index: int, subindex: int, data: bytes, timeout_s: float = 0.5) -> bool:
        """Write ``data`` (1-4 bytes) to ``index``:``subindex`` of ``axis``'s node by SDO (expedited), serving the bus
        while it waits. False when the node does not answer within ``timeout_s``; raises
        ``driver.protocol.sdo.SdoAbort`` when it refuses."""
        return self.sdo.download(self.node_ids[axis], index, subindex, data, timeout_s)

    def node_sdo_download(self, node_id: int, index: int, subindex: int, data: bytes, timeout_s: float = 0.5) -> bool:
        """``sdo_download`` of ``data`` to ``index``:``subindex`` of any node by its id ``node_id``,
        waiting ``timeout_s``."""
        return self.sdo.download(node_id, index, subindex, data, timeout_s)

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
        self.nmt_master.tick(self.clock())
