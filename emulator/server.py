"""The emulator: one ServoNode per axis on one bus, with the heartbeat producer and clean shutdown.

``Emulator`` routes every received frame through one seam (``handle``) to the nodes and sends what
they produce through one seam (``_send``); bus and clock are injected, so tests drive it on the
``virtual`` bus with a simulated clock, and ``motioncard emulate`` runs it as a separate process.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import can

from driver.protocol import ids
from driver.protocol.dictionary import dictionary
from driver.protocol.io_dictionary import encoder_dictionary, module_dictionary
from machine.model import Machine, Profile

from .drive402 import Cia402Node
from .io_nodes import IoEncoder, IoModule, switch_inputs
from .node import ServoNode, WatchdogState
from .plant import AxisPlant, axis_seed
from .sdo import SdoResponder

MAX_RECV_WAIT_S = 0.05
HEARTBEAT_FIRST = ids.HEARTBEAT_BASE + ids.MIN_NODE_ID
HEARTBEAT_LAST = ids.HEARTBEAT_BASE + ids.MAX_NODE_ID


class SyncPredictor:
    """When the next SYNC is due, from the arrivals so far, locked to the earliest arrivals.

    An arrival observed while sleeping is late by the wake-up latency, so the grid phase only ever
    moves earlier with observations; it jumps to an arrival that is off by more than half a period
    (a controller that restarted, lockstep pacing, or long silence).
    """

    def __init__(self, period_s: float):
        self.period = period_s
        self.due: float | None = None          # expected time of the next SYNC

    def observe(self, t: float) -> None:
        """A SYNC arrived at ``t``: the next is due a period later (a SYNC far off the prediction restarts
        it).
        """
        p = self.period
        if self.due is None or abs(t - self.due) > 0.5 * p:
            self.due = t + p
        elif t < self.due:
            self.due = t + p                   # earlier than expected: the true phase
        else:
            self.due += p                      # late by wake-up: keep the grid

    def skip(self, now: float) -> None:
        """Roll the prediction forward past ``now`` when SYNCs did not come."""
        if self.due is not None and now > self.due + 0.5 * self.period:
            self.due += self.period * (1 + int((now - self.due) / self.period))


class Emulator:
    """The emulated servo packs of a machine on one bus: one ``ServoNode`` per axis (node id = axis
    index + 1), the heartbeat producer and the SYNC watchdog. ``handle`` takes every received frame,
    ``poll_timers`` runs heartbeats and timeouts; bus and clock are injected."""

    def __init__(self, bus: can.BusABC, machine: Machine, clock: Callable[[], float] = time.monotonic):
        """Parameters
        ----------
        bus : can.BusABC
            The bus the nodes answer on, opened by the caller.
        machine : Machine
            The machine whose servo packs are emulated: axes, profiles, the emulator's settings.
        clock : callable
            The emulator's clock, in seconds.
        """
        self.bus = bus
        self.machine = machine
        self.clock = clock
        self.frames_in = 0
        self.frames_out = 0
        self.tx_errors = 0
        self.foreign = 0                      # frames of other nodes or unknown ids (ignored)
        self.routes: dict[int, Callable[[bytes, float], None]] = {}
        self.nodes: list = []                  # ServoNode | Cia402Node | IoModule | IoEncoder
        self.sdo: list[SdoResponder] = []
        self._building = True
        wiring = []                            # cia406 axes: (plant, module output, servo-on bit)
        switches = []                          # ... and their switches on the module's inputs
        for spec in machine.axes:
            seed = axis_seed(machine.emulator.seed, spec.index)
            if spec.profile is Profile.CIA406:       # a CiA 406 encoder; its servo pack is driven by the module
                plant = AxisPlant(spec, machine.emulator, machine.period_s, seed)
                wiring.append((plant, spec.io.output, spec.io.servo_on_bit))
                switches.append(switch_inputs(spec, spec.io))
                od = encoder_dictionary(machine, spec, spec.node_id)
                node = IoEncoder(spec, machine.emulator, self._send, plant, od)
                self.nodes.append(node)
                self.sdo.append(SdoResponder(node, od, self._send))
                continue
            od = dictionary(machine, spec.name, node_id=spec.node_id)
            if spec.profile is Profile.CIA402:
                node = Cia402Node(spec, machine.emulator, machine.period_s, self._send, seed, od,
                                  on_routes_changed=self._route)
            else:
                node = ServoNode(spec, machine.emulator, machine.period_s, self._send, seed=seed, dictionary=od,
                                 on_routes_changed=self._route)
            self.nodes.append(node)
            self.sdo.append(SdoResponder(node, od, self._send))
        if wiring:                             # the module first: at SYNC it steps the plants the encoders latch
            od = module_dictionary(machine, machine.io_module_node_id)
            module = IoModule(machine.io_module_node_id, machine.emulator, machine.period_s, self._send, wiring, od,
                              switches, machine.io_estop_input)
            self.nodes.insert(0, module)
            self.sdo.insert(0, SdoResponder(module, od, self._send))
        self._building = False
        self._route()
        now = self.clock()
        self.poll_timers(now)                       # the heartbeat grid starts now
        self.last_sync_s = now                      # when the last SYNC (or free-running cycle) happened
        self.sync_timeouts = 0
        self._last_sync_stamp = 0.0                 # the bus's timestamp of the last SYNC (0: none)
        self._sync_frame_gap_s: float | None = None

    def set_estop(self, pressed: bool) -> None:
        """Press (``pressed`` True) or release the machine's E-stop input: every node sees it at its next SYNC
        (``emulator/axis_io.py``: the card reports it, a CiA 402 drive also stops itself, a CiA 401
        module has it on its ``[io] estop_input``)."""
        for node in self.nodes:
            if isinstance(node, IoModule):
                node.estop = bool(pressed)
            elif hasattr(node, "inputs"):           # card nodes and drives
                node.inputs.estop = bool(pressed)

    def _route(self) -> None:
        """Which handler takes which identifier: NMT, SYNC, each node's PDOs and SDO requests (a CiA 402
        node's RPDOs follow its configuration: it calls this after every change)."""
        if self._building:
            return                                  # still constructing
        routes: dict[int, Callable[[bytes, float], None]] = {ids.NMT_ID: self._on_nmt, ids.SYNC_ID: self._on_sync}
        for node, sdo in zip(self.nodes, self.sdo):
            routes.update(node.receive_routes())
            routes[sdo.request_id] = sdo.on_request
        self.routes = routes

    def _next_heartbeat(self) -> float:
        """When the next heartbeat of any node is due (inf when none produces one); kept in
        ``next_heartbeat_s`` by every timer poll, so the receive loop reads an attribute."""
        due = math.inf
        for n in self.nodes:
            t = n.next_heartbeat_s
            if t is not None and n.heartbeat_period_s > 0 and t < due:
                due = t
        return due

    # -- the two seams ----------------------------------------------------------------------------
    def _send(self, can_id: int, data: bytes) -> None:
        try:
            self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
            self.frames_out += 1
        except (can.CanError, OSError):
            self.tx_errors += 1               # a full or failing bus is counted, never fatal

    def handle(self, msg: can.Message, now_s: float | None = None) -> None:
        """Route one received frame ``msg`` to the nodes (NMT, SYNC, their commands), at ``now_s`` on the
        emulator's clock (None: now); other identifiers are counted as foreign and ignored, malformed
        ones reported by EMCY."""
        now = self.clock() if now_s is None else now_s
        self.frames_in += 1
        can_id = msg.arbitration_id
        route = self.routes.get(can_id)
        if route is None or msg.is_extended_id:
            if HEARTBEAT_FIRST <= can_id <= HEARTBEAT_LAST and not msg.is_extended_id and not msg.is_remote_frame:
                for node in self.nodes:               # another node's heartbeat: the consumers (0x1016)
                    node.on_heartbeat(can_id - ids.HEARTBEAT_BASE, bytes(msg.data), now)
            self.foreign += 1
            return
        if msg.is_remote_frame or msg.is_error_frame or msg.is_fd:
            for node in self.nodes:           # our identifiers, but not a frame we can act on
                node.note_malformed(now)
            return
        if can_id == ids.SYNC_ID:
            stamp = msg.timestamp
            # the bus's own stamps (SocketCAN on arrival, the local bus at sending, virtual at sending)
            # say when SYNCs came even when this process was held up before reading them
            self._sync_frame_gap_s = stamp - self._last_sync_stamp if stamp and self._last_sync_stamp else None
            self._last_sync_stamp = stamp
        route(bytes(msg.data), now)

    def _on_nmt(self, data: bytes, now_s: float) -> None:
        for node in self.nodes:
            node.on_nmt(data, now_s)

    def _on_sync(self, data: bytes, now_s: float) -> None:
        gap = self._sync_frame_gap_s
        timeout = self.machine.emulator.sync_timeout_s
        if gap is None or gap > timeout:
            self.check_sync_timeout(now_s)        # the watchdog ran out before this SYNC came: it trips first
        # else: the SYNCs came on time by their stamps; only this process was late reading them
        self.last_sync_s = now_s
        for node in self.nodes:
            node.on_sync(data, now_s)

    def check_sync_timeout(self, now_s: float) -> None:
        """Nothing arrived and SYNCs have stopped for longer than the SYNC timeout: free-run the nodes
        that hold a command (watchdog trip, EMCY, ramp to zero), one cycle per period that passed
        until ``now_s`` (the emulator's clock)."""
        timeout = self.machine.emulator.sync_timeout_s
        if timeout <= 0.0 or now_s - self.last_sync_s <= timeout:
            return
        period = self.machine.period_s
        due = [n for n in self.nodes if n.needs_free_running]
        if not due:
            self.last_sync_s = now_s
            return
        if any(n.watchdog is WatchdogState.ARMED for n in due):
            self.sync_timeouts += 1
        cycles = min(int((now_s - self.last_sync_s) / period), 10_000)
        for _ in range(cycles):
            for n in due:
                if n.needs_free_running:
                    n.on_sync_timeout()
        self.last_sync_s += cycles * period

    # -- time ---------------------------------------------------------------------------------------
    def poll_timers(self, now_s: float | None = None) -> None:
        """Send the heartbeats (and event-timer TPDOs) due at ``now_s`` (default: the clock) and check
        the consumed heartbeats."""
        now = self.clock() if now_s is None else now_s
        for node in self.nodes:
            node.poll(now)
        self.next_heartbeat_s = self._next_heartbeat()

    def run(self, should_stop: Callable[[], bool], anticipate_s: float = 0.0, command_window_s: float = 0.0,
            idle_poll_s: float = 0.0) -> None:
        """Serve until ``should_stop()`` is true; then shut the nodes down cleanly.

        Waiting policy, for low latency without a busy core (a sleeping receiver costs its sender a
        wake-up of tens of microseconds on a VM, see driver.bus.local):

        * ``command_window_s`` > 0: after a SYNC, poll (do not sleep) until every node has its command
          for the cycle, or the window has passed;
        * ``anticipate_s`` > 0: sleep until that long before the next SYNC is due, then poll until it
          comes. Frames arriving while asleep still wake it at once;
        * ``idle_poll_s`` > 0: after any frame, poll that long before sleeping (lockstep pacing, where
          the next SYNC follows the commands at once).
        """
        bus = self.bus
        clock = self.clock
        nodes = self.nodes
        predictor = SyncPredictor(self.machine.period_s)
        commands_until = 0.0
        linger_until = 0.0
        try:
            while not should_stop():
                now = clock()
                wait = min(MAX_RECV_WAIT_S, max(0.0, self.next_heartbeat_s - now),
                           max(0.0, self.last_sync_s + self.machine.emulator.sync_timeout_s - now)
                           if self.machine.emulator.sync_timeout_s > 0 and any(n.needs_free_running for n in nodes)
                           else MAX_RECV_WAIT_S)
                if now < linger_until:
                    wait = 0.0                         # more frames follow at once (lockstep)
                elif now < commands_until and not all(n.fresh for n in nodes):
                    wait = 0.0                         # the cycle's commands are due any moment
                elif anticipate_s > 0.0 and predictor.due is not None:
                    predictor.skip(now)
                    until_poll = predictor.due - anticipate_s - now
                    if until_poll <= 0.0:
                        wait = 0.0                     # the SYNC is due any moment
                    elif until_poll < wait:
                        wait = until_poll
                msg = bus.recv(timeout=wait)
                if msg is None:
                    self.check_sync_timeout(clock())
                else:
                    if idle_poll_s:
                        linger_until = clock() + idle_poll_s
                    if msg.arbitration_id == ids.SYNC_ID:
                        t = clock()
                        predictor.observe(t)
                        commands_until = t + command_window_s
                    self.handle(msg)
                self.poll_timers()
        finally:
            self.shutdown()

    def shutdown(self) -> None:
        """Every node stops driving its axis (outputs to zero)."""
        for node in self.nodes:
            node.shutdown()

    def counters(self) -> dict[str, int]:
        """Frame counters of the emulator and of each node (frames, malformed, misses, watchdog trips)."""
        return {"frames_in": self.frames_in, "frames_out": self.frames_out, "tx_errors": self.tx_errors,
                "foreign": self.foreign,
                "malformed": sum(n.malformed for n in self.nodes),
                "missed": sum(n.missed_total for n in self.nodes),
                "trips": sum(n.trips for n in self.nodes)}
