"""One emulated servo pack as a CANopen-style node: NMT state machine, PDOs, watchdog, heartbeat.

The node turns received frames into plant steps and frames to send, through an injected
``send(can_id, data)``; it never sees a bus or a clock (time comes in as arguments), so it runs on
simulated time in tests. Every expected fault (malformed frame, missed command, stale command) is
a counter and a status bit, never an exception.

Per SYNC (docs/architecture.md, the timing contract): step the plant with the command received during the previous cycle, latch
the encoder, send the feedback frame with the SYNC counter. The machine around the axis (limit and home
switches, the encoder's index pulse: ``emulator/axis_io.py``) is read at the same time: 0x2015-0x2017,
in TPDO4 (every SYNC) once a master enables it by SDO; the card's default PDOs are unchanged. A command is fresh for SYNC k when it
arrived after SYNC k-1 and names cycle k-1; otherwise the last command is held and a miss counted.
N consecutive misses trip the watchdog: the output ramps to zero, an EMCY (0x8250) is sent, and
the fault stays latched - commands are refused - until a control word with FAULT_RESET.
"""

from __future__ import annotations

from enum import Enum
from typing import Callable

from driver.protocol import codec as protocol
from driver.protocol import ids
from driver.protocol.ids import (
    CW_ENABLE,
    CW_FAULT_RESET,
    INPUT_STATUS_SHIFT,
    SW_COMMAND_HELD,
    SW_ENABLED,
    SW_FAULT,
    SW_INDEX_TOGGLE,
    SW_MALFORMED_SEEN,
    SW_RAMPING,
    SW_SATURATED,
    EmcyCode,
    ErrorRegister,
    NmtState,
)
from driver.protocol.codec import INT32_MAX, INT32_MIN, wrap_int32
from machine.model import AxisSpec, EmulatorSettings

from .axis_io import CARD_ESTOP, AxisInputs
from .device import ABORT_VALUE_RANGE, CanopenDevice, Send
from .pdo import PdoRuntime
from .plant import AxisPlant

ABORT_LOCAL_CONTROL = 0x08000021         # SDO write refused: the object is written by the RPDO only
ABORT_READ_ONLY = 0x06010002


REST_VELOCITY_MM_S = 1e-4      # a tripped axis free-runs until it is this slow: it coasts to rest in real time


class WatchdogState(Enum):
    """A node's command watchdog."""
    DISARMED = "disarmed"        # no command received since the node became operational
    ARMED = "armed"
    TRIPPED = "tripped"          # fault latched


class ServoNode(CanopenDevice):
    """One emulated servo pack in the ``card`` profile: the command RPDO, the feedback TPDOs on
    SYNC, the watchdog; NMT, heartbeat and EMCY are the device's (``device.CanopenDevice``). Frames
    come in through the ``on_*`` methods (the Emulator routes them) and go out through the injected
    ``send(can_id, data)``; it never sees a bus or a clock of its own."""

    profile = "card"

    def __init__(self, spec: AxisSpec, settings: EmulatorSettings, period_s: float, send: Send, seed: int,
                 dictionary=None, on_routes_changed: Callable[[], None] | None = None):
        """``dictionary``: the node's object dictionary (``driver.protocol.dictionary``); with it the
        PDOs are configurable by SDO (``emulator/pdo.py``), without it they are the fixed layout."""
        super().__init__(spec.node_id, settings.heartbeat_period_s, settings.heartbeat_period_s, send)
        self.spec = spec
        self.settings = settings
        self.period_s = period_s
        self.plant = AxisPlant(spec, settings, period_s, seed)
        self.feedback_id = ids.cob_id(ids.TPDO1_BASE, self.node_id)
        self.position_id = ids.cob_id(ids.TPDO2_BASE, self.node_id)
        self.counters_id = ids.cob_id(ids.TPDO3_BASE, self.node_id)
        self.command_id = ids.cob_id(ids.RPDO1_BASE, self.node_id)
        self.ramp_cycles = max(1, round(settings.watchdog_ramp_s / period_s))
        self.on_routes_changed = on_routes_changed or (lambda: None)
        plant = self.plant
        self.inputs = inputs = AxisInputs(spec.emulation.switches, spec.counts_per_mm)
        self.count_offset = 0              # 0x2018: subtracted from every count it reports (set by homing)
        self.homed = 0                     # 0x2019: the master homed the axis since this node booted
        getters = {0x2015: lambda: inputs.inputs | (CARD_ESTOP if inputs.estop else 0), 0x2016: self.latched_count,
                   0x2017: lambda: inputs.latches & 0xFF, 0x2000: lambda: self.code, 0x2001: lambda: self.control, 0x2002: lambda: self.last_sync,
                   0x2010: self.count, 0x2011: lambda: self.last_status, 0x2012: lambda: self.last_sync,
                   0x2013: lambda: self.consecutive_misses, 0x2014: self.measured_mm,
                   0x2020: lambda: self.malformed & 0xFFFF, 0x2021: lambda: self.missed_total & 0xFFFF,
                   0x2022: lambda: self.trips & 0xFFFF, 0x2023: lambda: int(self.state)}
        self.pdo = PdoRuntime(dictionary, send, getters) if dictionary is not None else None
        self.boot()

    @property
    def remapped(self) -> bool:
        """The PDOs differ from the card layout: frames go through the configured mapping."""
        return self.pdo is not None and not self.pdo.is_default

    def receive_routes(self) -> dict[int, Callable[[bytes, float], None]]:
        """The PDO identifiers this node receives, with their handlers: the command RPDO of the card
        layout, or every valid RPDO of a configured mapping."""
        if not self.remapped:
            return {self.command_id: self.on_command}
        return {ch.cob_id: (lambda data, now_s, ch=ch: self.on_mapped_command(ch, data, now_s))
                for ch in self.pdo.receive}

    # -- life cycle ----------------------------------------------------------------------------
    def _reset_drive(self) -> None:
        self.plant.reset()
        self.inputs.reset(self.plant.position_mm)
        self.count_offset = 0              # a reset forgets the home: the encoder counts from power-on again
        self.homed = 0

    # -- what the encoder interface reports: counts less the home offset 0x2018 ----------------------
    def count(self) -> int:
        """The encoder count the node reports (plant count minus the reset offset), int32."""
        c = self.plant.count - self.count_offset
        return c if INT32_MIN <= c <= INT32_MAX else wrap_int32(c)

    def latched_count(self) -> int:
        """The count latched at the last index pulse, int32."""
        c = self.inputs.latched_count - self.count_offset
        return c if INT32_MIN <= c <= INT32_MAX else wrap_int32(c)

    def measured_mm(self) -> float:
        """The measured position, mm, as the count says."""
        return self.plant.measured_mm - self.count_offset / self.spec.counts_per_mm

    def _reset_drive_communication(self) -> None:
        if self.pdo is not None:
            self.pdo.reset()               # CiA 301: communication parameters back to their defaults
            self.on_routes_changed()
        self.code = 0                      # held D/A code
        self.control = 0
        self.enabled = False
        self.watchdog = WatchdogState.DISARMED
        self.consecutive_misses = 0
        self.fresh = False                 # a command arrived for the cycle now ending
        self.ramp_from_mm_s = 0.0
        self.ramp_left = 0
        self.malformed_since_feedback = False
        self.last_status = 0               # the status word of the last cycle (what TPDO1 carried)

    def shutdown(self) -> None:
        """Clean stop: output to zero, heartbeat says STOPPED."""
        self.code = 0
        self.enabled = False
        self.ramp_left = 0
        self.state = NmtState.STOPPED
        self._send(self.heartbeat_id, protocol.encode_heartbeat(NmtState.STOPPED))

    # -- device hooks ---------------------------------------------------------------------------
    def _on_start(self) -> None:
        if self.watchdog is not WatchdogState.TRIPPED:
            self.watchdog = WatchdogState.DISARMED      # re-armed by the first command
            self.consecutive_misses = 0

    def _on_leave_operational(self) -> None:
        self.enabled = False

    def _on_malformed(self) -> None:
        self.malformed_since_feedback = True

    def _master_lost(self) -> None:
        """The master's heartbeat stopped (0x1016): trip as when its commands stop."""
        if self.watchdog is WatchdogState.ARMED:
            self._trip()

    def poll(self, now_s: float) -> None:
        """Timers at ``now_s``: heartbeat and, after a remap, event-timer PDOs."""
        super().poll(now_s)
        if self.remapped and self.state is NmtState.OPERATIONAL:
            self.pdo.send_events(now_s, timers=True)

    def _on_heartbeat_sent(self) -> None:
        if self.state is NmtState.OPERATIONAL and not self.remapped:
            self._send(self.counters_id, protocol.encode_counters(
                self.malformed, self.missed_total, self.trips, self.consecutive_misses, int(self.state)))

    def on_command(self, data: bytes, now_s: float) -> None:
        """The command RPDO: the D/A code and control word to apply at the next SYNC (refused while faulted)."""
        v = protocol.decode_command(data)
        if v is None:
            self.note_malformed(now_s)
            return
        self._command(*v, now_s)

    def on_mapped_command(self, ch, data: bytes, now_s: float) -> None:
        """A command RPDO of a configured mapping: the D/A code, control word and cycle it maps (what
        it leaves out stays as it was; without a cycle the command counts for the cycle now ending)."""
        if len(data) != ch.layout.size:
            self.note_malformed(now_s)
            return
        code, control, cycle = self.code, self.control, self.last_sync
        for index, value in zip(ch.objects, ch.layout.unpack(data)):
            if index == 0x2000:
                code = value
            elif index == 0x2001:
                control = value
            elif index == 0x2002:
                cycle = value
        self._command(code, control, cycle, now_s)

    def _command(self, code: int, control: int, cycle: int, now_s: float) -> None:
        if control & ~ids.CONTROL_WORD_KNOWN:
            self.note_malformed(now_s, EmcyCode.PROTOCOL)
            return
        if self.state is not NmtState.OPERATIONAL:
            return
        rising_reset = control & CW_FAULT_RESET and not self.control & CW_FAULT_RESET
        self.control = control
        if self.watchdog is WatchdogState.TRIPPED:
            if rising_reset:
                self.watchdog = WatchdogState.DISARMED
                self.consecutive_misses = 0
                self.ramp_left = 0
                self.code = 0
                self.enabled = False
                self.emergency(EmcyCode.NO_ERROR, ErrorRegister.NONE)
            return                                        # refused until reset; the reset frame itself moves nothing
        if cycle != self.last_sync:
            return                                        # late: meant for an earlier cycle, not applied
        self.commands += 1
        self.code = code
        self.enabled = bool(control & CW_ENABLE)
        self.fresh = True
        if self.watchdog is WatchdogState.DISARMED:
            self.watchdog = WatchdogState.ARMED

    def on_sync(self, data: bytes, now_s: float) -> None:
        """SYNC k: step the plant with the command of cycle k-1, latch the encoder, send the feedback of k."""
        counter = protocol.decode_sync(data)
        if counter is None:
            self.note_malformed(now_s)
            return
        self.syncs += 1
        self._cycle(counter, True)

    @property
    def needs_free_running(self) -> bool:
        """Operational with a command being held, or ramping down: it must not wait for SYNCs forever."""
        return self.state is NmtState.OPERATIONAL and (
            self.watchdog is WatchdogState.ARMED or (self.watchdog is WatchdogState.TRIPPED and (
                self.ramp_left > 0 or abs(self.plant.velocity_mm_s) > REST_VELOCITY_MM_S)))

    def on_sync_timeout(self) -> None:
        """No SYNC for longer than the SYNC timeout: the controller is gone. A real drive goes on at
        its last analog command; this one trips its watchdog at once (EMCY), then ramps to zero, one
        period per call, without sending feedback (there is no SYNC to answer)."""
        if self.watchdog is WatchdogState.ARMED:
            self.consecutive_misses = max(self.consecutive_misses, self.settings.watchdog_misses)
            self.missed_total += 1
            self._trip()
        self._cycle(self.last_sync, False)

    def _cycle(self, counter: int, send_feedback: bool) -> None:
        status = 0
        if self.watchdog is WatchdogState.ARMED and self.state is NmtState.OPERATIONAL:
            if self.fresh:
                self.consecutive_misses = 0
            else:
                self.consecutive_misses += 1
                self.missed_total += 1
                status |= SW_COMMAND_HELD
                if self.consecutive_misses >= self.settings.watchdog_misses:
                    self._trip()
        self.fresh = False
        plant = self.plant
        if self.watchdog is WatchdogState.TRIPPED:
            status |= SW_FAULT
            if self.ramp_left > 0:
                self.ramp_left -= 1
                status |= SW_RAMPING
                plant.step_velocity_command(self.ramp_from_mm_s * self.ramp_left / self.ramp_cycles)
            else:
                plant.step_velocity_command(0.0, enabled=False)     # ramp done: drive off
        else:
            active = self.enabled and self.state is NmtState.OPERATIONAL
            plant.step(self.code, active)
            if active:
                status |= SW_ENABLED
                if plant.saturated:
                    status |= SW_SATURATED
        inputs = self.inputs
        inputs.update(plant.position_mm)                  # the switches and the Z channel follow the carriage
        status |= (inputs.inputs | (CARD_ESTOP if inputs.estop else 0)) << INPUT_STATUS_SHIFT
        if inputs.latches & 1:
            status |= SW_INDEX_TOGGLE
        self.last_sync = counter
        if send_feedback and self.state is NmtState.OPERATIONAL:
            if self.malformed_since_feedback:
                status |= SW_MALFORMED_SEEN
                self.malformed_since_feedback = False
            self.last_status = status
            if self.remapped:
                self.pdo.send_sync()
                return
            self._send(self.feedback_id, protocol.encode_feedback(self.count() if self.count_offset else plant.count,
                                                                  status, counter, self.consecutive_misses))
            if not plant.quantize:
                self._send(self.position_id, protocol.encode_position(self.measured_mm()))

    def _trip(self) -> None:
        self.watchdog = WatchdogState.TRIPPED
        self.trips += 1
        self.ramp_from_mm_s = self.plant.command_mm_s
        self.ramp_left = self.ramp_cycles
        self.enabled = False
        self.emergency(EmcyCode.RPDO_TIMEOUT, ErrorRegister.GENERIC | ErrorRegister.COMMUNICATION,
                       detail=self.consecutive_misses, count=self.trips)

    @property
    def error_register(self) -> int:
        """CiA 301 0x1001: generic and communication error while the watchdog fault is latched."""
        if self.watchdog is WatchdogState.TRIPPED:
            return int(ErrorRegister.GENERIC | ErrorRegister.COMMUNICATION)
        return int(ErrorRegister.NONE)

    # -- SDO: the live values of the manufacturer objects ------------------------------------------
    def _drive_read(self, index: int, subindex: int):
        if self.pdo is not None and self.pdo.table.handles(index):
            return self.pdo.table.read(index, subindex)
        plant = self.plant
        if index == 0x2011:
            return self.last_status
        if index == 0x2018:
            return self.count_offset
        if index == 0x2019:
            return self.homed
        live = {0x2000: self.code, 0x2001: self.control, 0x2002: self.last_sync, 0x2010: self.count(),
                0x2012: self.last_sync, 0x2013: self.consecutive_misses, 0x2014: self.measured_mm(),
                0x2020: self.malformed & 0xFFFF, 0x2021: self.missed_total & 0xFFFF, 0x2022: self.trips & 0xFFFF,
                0x2023: int(self.state), 0x2015: self.inputs.inputs | (CARD_ESTOP if self.inputs.estop else 0), 0x2016: self.latched_count(),
                0x2017: self.inputs.latches & 0xFF}
        return live.get(index)

    def _drive_write(self, index: int, subindex: int, value: int) -> int | None:
        if 0x1400 <= index <= 0x1BFF:
            if self.pdo is None:
                return ABORT_READ_ONLY                # built without its dictionary: the fixed layout
            abort = self.pdo.write(index, subindex, value, self.state is NmtState.PRE_OPERATIONAL)
            if abort is None:
                self.on_routes_changed()
            return abort
        if 0x2000 <= index <= 0x2002:
            return ABORT_LOCAL_CONTROL            # the command objects are the RPDO's
        if index == 0x2018:
            self.count_offset = value if value < 2**31 else value - 2**32     # INTEGER32
            return None
        if index == 0x2019:
            if value not in (0, 1):
                return ABORT_VALUE_RANGE
            self.homed = value
            return None
        return None
