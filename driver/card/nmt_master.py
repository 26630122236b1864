"""The driver's network management (CiA 301): NMT commands, its own heartbeat, and the nodes' heartbeats.

* NMT commands (0x000) start, stop and reset the nodes.
* The driver's heartbeat (0x700 + its node id, state OPERATIONAL) is what a node's heartbeat
  consumer (0x1016) watches to notice a dead master.
* The nodes' heartbeats (0x700 + id) give their NMT state and boot-ups; one that stops for longer
  than ``heartbeat_timeout_s`` marks the node lost.

What happens is queued as events through ``emit`` (the backend's), never logged synchronously.
"""

from __future__ import annotations

from typing import Callable, Sequence

from driver.card.backend import NodeInfo
from driver.protocol import codec as protocol
from driver.protocol import ids
from driver.protocol.ids import NmtCommand, NmtState

DEFAULT_HEARTBEAT_TIMEOUT_S = 0.35
HEARTBEAT_OPERATIONAL = bytes([int(NmtState.OPERATIONAL)])
CONSUMER_TIME_FACTOR = 3                # a node watching the driver's heartbeat allows 3 periods


class NmtMaster:
    """NMT commands, heartbeat producer and heartbeat consumer of one backend.

    Parameters
    ----------
    send : callable
        ``send(can_id, data)``: put one frame on the bus.
    clock : callable
        The backend's clock, in seconds.
    emit : callable
        ``emit(node_id, kind, detail)``: queue an event (the backend's ``emit``).
    nodes : sequence of NodeInfo
        The nodes whose heartbeats are consumed (updated in place).
    heartbeat_timeout_s : float
        Silence, in seconds, after which a node that has sent a heartbeat is lost.
    """

    def __init__(self, send: Callable[[int, bytes], None], clock: Callable[[], float],
                 emit: Callable[[int, str, str], None], nodes: Sequence[NodeInfo],
                 heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S):
        self._send = send
        self._clock = clock
        self._emit = emit
        self._nodes = nodes
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.node_id = 0                 # the driver's own node id (0: it sends no heartbeat)
        self.period_s = 0.0
        self._next_beat_s = float("inf")

    # -- commands --------------------------------------------------------------------------------
    def command(self, command: NmtCommand, node_id: int = ids.NMT_ALL_NODES) -> None:
        """Send NMT ``command`` to ``node_id`` (0: every node)."""
        self._send(ids.NMT_ID, protocol.encode_nmt(command, node_id))

    # -- the driver's own heartbeat --------------------------------------------------------------
    def produce_heartbeat(self, node_id: int, period_s: float) -> None:
        """From now on send heartbeat 0x700 + ``node_id`` every ``period_s`` seconds (at ``tick``)."""
        self.node_id = node_id
        self.period_s = period_s
        self._next_beat_s = self._clock()

    def consumer_time_ms(self) -> int:
        """What a node's 0x1016 should allow between the driver's heartbeats, in ms (≤ 0xFFFF)."""
        return min(int(round(CONSUMER_TIME_FACTOR * self.period_s * 1e3)), 0xFFFF)

    # -- the nodes' heartbeats -------------------------------------------------------------------
    def on_heartbeat(self, node: NodeInfo, state_byte: int) -> bool:
        """A heartbeat of ``node`` with state ``state_byte``; False when that is no NMT state."""
        node.last_heartbeat_s = self._clock()
        try:
            state = NmtState(state_byte)
        except ValueError:
            return False
        if state is NmtState.BOOT_UP:
            node.boot_count += 1
            if node.expect_boot:
                node.expect_boot = False
            else:
                node.rebooted = True
            self._emit(node.node_id, "boot_up", f"boot-up message #{node.boot_count}")
            state = NmtState.PRE_OPERATIONAL
        if state is not node.state:
            if node.state is not None:
                self._emit(node.node_id, "state", f"{node.state.name} -> {state.name}")
            node.state = state
        if node.lost:
            node.lost = False
            self._emit(node.node_id, "found", "heartbeat again")
        return True

    def tick(self, now: float) -> None:
        """Once per cycle and while serving the bus: mark nodes whose heartbeat stopped lost, and
        send the driver's own heartbeat when it is due."""
        timeout = self.heartbeat_timeout_s
        for node in self._nodes:
            hb = node.last_heartbeat_s
            if not node.lost and hb == hb and now - hb > timeout:    # hb == hb: a heartbeat was seen
                node.lost = True
                self._emit(node.node_id, "lost", f"no heartbeat for {now - hb:.3f} s")
        if now >= self._next_beat_s:
            self._send(ids.HEARTBEAT_BASE + self.node_id, HEARTBEAT_OPERATIONAL)
            self._next_beat_s += self.period_s
            if self._next_beat_s <= now:
                self._next_beat_s = now + self.period_s
