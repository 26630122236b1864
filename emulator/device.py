"""What every emulated node does as a CiA 301 device, whatever its profile: NMT states and boot-up,
the heartbeat it produces (0x1017, writable) and the ones it consumes (0x1016), EMCY with the
error history (0x1003) and the malformed-frame policy.

A profile (``node.ServoNode`` for ``card``, ``drive402.Cia402Node`` for ``cia402``) adds its PDOs
and its drive behaviour through the hooks ``_reset_drive``, ``_on_start``, ``_on_leave_operational``
and ``_master_lost``. Time comes in as arguments; frames go out through the injected ``send``.

Heartbeat consumer (CiA 301 7.2.8.3.2): an entry ``(producer id << 16) | time_ms`` of 0x1016 is
watched from the first heartbeat of that producer on; when none follows within the time, the node
sends EMCY 0x8130 (heartbeat error), records it, and the profile reacts (``_master_lost``: the card
trips its watchdog, a CiA 402 drive does what 0x6007 says). Checked at the emulator's timer poll
(at most ``MAX_RECV_WAIT_S``, 50 ms, late).
"""

from __future__ import annotations

from typing import Callable

from driver.protocol import codec as protocol
from driver.protocol import ids
from driver.protocol.dictionary import CONSUMER_HEARTBEAT_SLOTS, ERROR_HISTORY_LENGTH
from driver.protocol.ids import EmcyCode, ErrorRegister, NmtCommand, NmtState

Send = Callable[[int, bytes], None]

EMCY_HEARTBEAT = 0x8130                 # CiA 301: life guard or heartbeat error
ABORT_VALUE_RANGE = 0x06090030


class HeartbeatConsumer:
    """One watched producer: its node id, the time allowed between heartbeats, when one last came."""
    __slots__ = ("producer", "time_s", "last_s", "lost")

    def __init__(self, producer: int, time_s: float):
        self.producer, self.time_s, self.last_s, self.lost = producer, time_s, None, False


class CanopenDevice:
    """The CiA 301 part of an emulated node (module docstring)."""

    def __init__(self, node_id: int, heartbeat_period_s: float, malformed_emcy_interval_s: float, send: Send):
        self.node_id = node_id
        self._send = send
        self.emcy_id = ids.cob_id(ids.EMCY_BASE, node_id)
        self.heartbeat_id = ids.cob_id(ids.HEARTBEAT_BASE, node_id)
        self.default_heartbeat_s = heartbeat_period_s
        self.malformed_emcy_interval_s = malformed_emcy_interval_s
        self.state = NmtState.BOOT_UP

    # -- life cycle ------------------------------------------------------------------------------
    def boot(self) -> None:
        """Power-on / reset node: initialise, send the boot-up message, enter PRE-OPERATIONAL."""
        self._reset_application()
        self._boot_up()

    def _reset_application(self) -> None:
        self.error_history: list[int] = []    # 0x1003: EMCY codes, newest first
        self.malformed = 0
        self.missed_total = 0                 # missed commands, watchdog trips, SYNCs and commands seen
        self.trips = 0
        self.syncs = 0
        self.commands = 0
        self._reset_drive()
        self._reset_communication()

    def _reset_communication(self) -> None:
        self.last_sync = 0                  # the SYNC counter of the last cycle (EMCY carries it)
        self.last_malformed_emcy_s = -1e9
        self.heartbeat_period_s = self.default_heartbeat_s
        self.next_heartbeat_s: float | None = None      # set by the first poll, one period on
        self.consumer_entries = [0] * CONSUMER_HEARTBEAT_SLOTS
        self.consumers: dict[int, HeartbeatConsumer] = {}
        self._reset_drive_communication()

    def _boot_up(self) -> None:
        self._send(self.heartbeat_id, protocol.encode_heartbeat(NmtState.BOOT_UP))
        self.state = NmtState.PRE_OPERATIONAL

    # hooks of a profile
    def _reset_drive(self) -> None: ...
    def _reset_drive_communication(self) -> None: ...
    def _on_start(self) -> None: ...
    def _on_leave_operational(self) -> None: ...
    def _master_lost(self) -> None: ...
    def _on_heartbeat_sent(self) -> None: ...

    # -- NMT -------------------------------------------------------------------------------------
    def on_nmt(self, data: bytes, now_s: float) -> None:
        """An NMT frame: start, stop, pre-operational, reset node or communication (this node or all)."""
        v = protocol.decode_nmt(data)
        if v is None:
            self.note_malformed(now_s, EmcyCode.PROTOCOL)
            return
        command, target = v
        if target not in (ids.NMT_ALL_NODES, self.node_id):
            return
        if command == NmtCommand.START:
            if self.state is not NmtState.OPERATIONAL:
                self._on_start()
            self.state = NmtState.OPERATIONAL
        elif command == NmtCommand.STOP:
            self.state = NmtState.STOPPED
            self._on_leave_operational()
        elif command == NmtCommand.ENTER_PRE_OPERATIONAL:
            self.state = NmtState.PRE_OPERATIONAL
            self._on_leave_operational()
        elif command == NmtCommand.RESET_NODE:
            self.boot()
        elif command == NmtCommand.RESET_COMMUNICATION:
            self._reset_communication()
            self._boot_up()
        else:
            self.note_malformed(now_s, EmcyCode.PROTOCOL)

    # -- EMCY ------------------------------------------------------------------------------------
    def note_malformed(self, now_s: float, code: EmcyCode = EmcyCode.PDO_LENGTH) -> None:
        """Count a malformed frame addressed to this node and report it by EMCY ``code`` (the drive runs on)."""
        self.malformed += 1
        self._on_malformed()
        if now_s - self.last_malformed_emcy_s >= self.malformed_emcy_interval_s:
            self.last_malformed_emcy_s = now_s          # at most one EMCY per heartbeat period
            self.emergency(code, ErrorRegister.COMMUNICATION, detail=1, count=self.malformed)

    def _on_malformed(self) -> None: ...

    def emergency(self, code: int, register: int, detail: int = 0, count: int = 0) -> None:
        """Send an EMCY and record its code in the error history (0x1003); code 0 (reset) is not recorded."""
        if code:
            self.error_history.insert(0, int(code))
            del self.error_history[ERROR_HISTORY_LENGTH:]
        self._send(self.emcy_id, protocol.encode_emcy(code, register, detail=detail, count=count,
                                                      sync_counter=self.last_sync))

    # -- heartbeat producer and consumer ---------------------------------------------------------
    def poll(self, now_s: float) -> None:
        """Send the heartbeat when due (0x1017 ms; 0: none) and check the consumed heartbeats."""
        period = self.heartbeat_period_s
        if period > 0.0:
            if self.next_heartbeat_s is None:
                self.next_heartbeat_s = now_s + period
            elif now_s >= self.next_heartbeat_s:
                self.heartbeat()
                self.next_heartbeat_s += period
                if self.next_heartbeat_s <= now_s:      # fell behind (suspended): do not burst
                    self.next_heartbeat_s = now_s + period
        for c in self.consumers.values():
            if c.last_s is not None and not c.lost and now_s - c.last_s > c.time_s:
                c.lost = True
                self.emergency(EMCY_HEARTBEAT, ErrorRegister.GENERIC | ErrorRegister.COMMUNICATION, detail=c.producer)
                self._master_lost()

    def heartbeat(self) -> None:
        """Send the heartbeat (NMT state)."""
        self._send(self.heartbeat_id, protocol.encode_heartbeat(self.state))
        self._on_heartbeat_sent()

    def on_heartbeat(self, producer: int, data: bytes, now_s: float) -> None:
        """Another node's heartbeat (or boot-up): a watched producer is alive."""
        c = self.consumers.get(producer)
        if c is not None and len(data) == 1:
            c.last_s, c.lost = now_s, False

    # -- SDO access to the CiA 301 objects a device keeps live -------------------------------------
    def sdo_read(self, index: int, subindex: int):
        """The live value of ``index:subindex``, or None for the dictionary's."""
        if index == 0x1001:
            return self.error_register
        if index == 0x1003:
            if subindex == 0:
                return len(self.error_history)
            return self.error_history[subindex - 1] if subindex <= len(self.error_history) else 0
        if index == 0x1016:
            return len(self.consumer_entries) if subindex == 0 else self.consumer_entries[subindex - 1]
        if index == 0x1017:
            return int(round(self.heartbeat_period_s * 1e3))
        return self._drive_read(index, subindex)

    def sdo_write(self, index: int, subindex: int, value: int) -> int | None:
        """Apply an SDO write of ``index:subindex`` (an int, already length-checked); return an abort
        code to refuse it, None when accepted or not a live object."""
        if index == 0x1003 and subindex == 0:
            if value != 0:
                return ABORT_VALUE_RANGE           # only 0 may be written: clear the history
            self.error_history.clear()
            return None
        if index == 0x1016 and subindex >= 1:
            producer, time_ms = (value >> 16) & 0xFF, value & 0xFFFF
            if value >> 24 or (value and not ids.MIN_NODE_ID <= producer <= ids.MAX_NODE_ID):
                return ABORT_VALUE_RANGE
            others = [e for k, e in enumerate(self.consumer_entries) if k != subindex - 1 and e & 0xFFFF]
            if time_ms and any((e >> 16) & 0xFF == producer for e in others):
                return 0x06040043                  # CiA 301: one entry per producer (parameter incompatibility)
            self.consumer_entries[subindex - 1] = value
            self.consumers = {(e >> 16) & 0xFF: HeartbeatConsumer((e >> 16) & 0xFF, (e & 0xFFFF) * 1e-3)
                              for e in self.consumer_entries if e & 0xFFFF}
            return None
        if index == 0x1017:
            self.heartbeat_period_s = value * 1e-3
            self.next_heartbeat_s = None
            return None
        return self._drive_write(index, subindex, value)

    def _drive_read(self, index: int, subindex: int):
        return None

    def _drive_write(self, index: int, subindex: int, value: int) -> int | None:
        return None

    @property
    def error_register(self) -> int:
        """The error register 0x1001 (none; a node with faults overrides it)."""
        return int(ErrorRegister.NONE)
