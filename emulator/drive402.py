"""One emulated servo pack in the ``cia402`` profile: a CiA 402 servo drive in cyclic synchronous
velocity mode (CSV, 9) over the same plant, friction, watchdog and fault behaviour as the card.

* Power state machine (0x6040 -> 0x6041): shutdown, switch on, enable operation (from READY TO
  SWITCH ON it passes SWITCHED ON on the way), disable operation, disable voltage, quick stop (ramp
  to zero in ``watchdog_ramp_s``, then SWITCH ON DISABLED: quick stop option 2), fault reset (rising
  edge of bit 7 in FAULT). A fault (RPDO deadline missed, SYNC lost, master's heartbeat lost with
  0x6007 = 1) ramps to zero in FAULT REACTION ACTIVE, then FAULT; 0x603F holds its EMCY code.
* In OPERATION ENABLED and mode 9 the drive follows 0x60FF (increments per second, clipped to
  0x6080 with statusword bit 11), divided by ``counts_per_mm`` into the plant's mm/s; halt (bit 8)
  or another mode commands zero. Elsewhere the amplifier is off.
* PDOs (``emulator/pdo.py``): a synchronous RPDO (type 0-240) is applied at the next SYNC, an
  event one (254/255) at once; TPDOs of type n go out every n-th SYNC, type 0 at the SYNC after a
  change, 254/255 on change and on their event timer. PDOs act only in OPERATIONAL. An RPDO of the
  wrong length is malformed (EMCY 0x8210), not applied.
* Watchdog: the RPDO deadline (0x1400+n:05, ms; 0 = none) counted in SYNC periods, from the
  PDO's first reception in OPERATIONAL: ``ceil(deadline / period)`` SYNCs in a row without it
  trip the drive (EMCY 0x8250), like the card's ``watchdog_misses``. No SYNC for longer than the
  SYNC timeout trips it too, and the drive then ramps down on its own time.
"""

from __future__ import annotations

import math
from typing import Callable

from canopen import objectdictionary as od

from driver.protocol import cia402
from driver.protocol import codec as protocol
from driver.protocol.cia402 import (
    CW_ENABLE_OPERATION,
    CW_ENABLE_VOLTAGE,
    CW_FAULT_RESET,
    CW_HALT,
    CW_QUICK_STOP,
    CW_SWITCH_ON,
    AbortConnectionOption,
    DriveState,
)
from driver.protocol.dictionary import drive_max_velocity_inc_s
from driver.protocol.ids import EmcyCode, ErrorRegister, NmtState
from machine.model import AxisSpec, EmulatorSettings

from .device import CanopenDevice, Send
from .node import REST_VELOCITY_MM_S, WatchdogState
from .pdo import SYNC_TYPES_MAX, PdoChannel, PdoRuntime, PdoTable
from .plant import AxisPlant

CSV = int(cia402.Mode.CYCLIC_SYNCHRONOUS_VELOCITY)
MODES = (int(cia402.Mode.NO_MODE), CSV)
ABORT_VALUE_RANGE = 0x06090030
VOLTAGE_STATES = (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON, DriveState.OPERATION_ENABLED,
                  DriveState.QUICK_STOP_ACTIVE, DriveState.FAULT_REACTION_ACTIVE)
RAMP_STATES = (DriveState.QUICK_STOP_ACTIVE, DriveState.FAULT_REACTION_ACTIVE)
FAULT_REGISTER = int(ErrorRegister.GENERIC | ErrorRegister.COMMUNICATION)


def next_state(state: DriveState, control: int, previous: int) -> DriveState:
    """The power state machine (CiA 402 transitions 2-12 and 15) for a new controlword."""
    if state is DriveState.FAULT:
        rising_reset = control & CW_FAULT_RESET and not previous & CW_FAULT_RESET
        return DriveState.SWITCH_ON_DISABLED if rising_reset else state
    if state in (DriveState.NOT_READY_TO_SWITCH_ON, DriveState.FAULT_REACTION_ACTIVE):
        return state
    if control & CW_FAULT_RESET:
        return state                                     # bit 7 set: no other command (CiA 402)
    if not control & CW_ENABLE_VOLTAGE:
        return DriveState.SWITCH_ON_DISABLED             # disable voltage: 7, 9, 10, 12
    quick_stop = not control & CW_QUICK_STOP
    if state is DriveState.QUICK_STOP_ACTIVE:
        return state
    if quick_stop:                                       # quick stop: 7, 10, 11
        return DriveState.QUICK_STOP_ACTIVE if state is DriveState.OPERATION_ENABLED else DriveState.SWITCH_ON_DISABLED
    if not control & CW_SWITCH_ON:                       # shutdown: 2, 6, 8
        return DriveState.READY_TO_SWITCH_ON
    if state is DriveState.SWITCH_ON_DISABLED:
        return state                                     # switch on needs READY first
    if control & CW_ENABLE_OPERATION:                    # enable operation: 3+4, 4
        return DriveState.OPERATION_ENABLED
    return DriveState.SWITCHED_ON                        # switch on / disable operation: 3, 5


class Cia402Node(CanopenDevice):
    """A CiA 402 drive over an ``AxisPlant`` (module docstring); the emulator routes its frames."""

    profile = "cia402"

    def __init__(self, spec: AxisSpec, settings: EmulatorSettings, period_s: float, send: Send, seed: int,
                 dictionary: od.ObjectDictionary, on_routes_changed: Callable[[], None] | None = None):
        super().__init__(spec.node_id, settings.heartbeat_period_s, settings.heartbeat_period_s, send)
        self.spec = spec
        self.settings = settings
        self.period_s = period_s
        self.dictionary = dictionary
        self.plant = AxisPlant(spec, settings, period_s, seed)
        self.counts_per_mm = spec.counts_per_mm
        self.max_velocity_inc_s = drive_max_velocity_inc_s(spec)
        self.ramp_cycles = max(1, round(settings.watchdog_ramp_s / period_s))
        self.on_routes_changed = on_routes_changed or (lambda: None)
        self.now_s = 0.0                  # the time of the last frame or poll (SDO writes carry none)
        self._getters = {0x603F: lambda: self.error_code, 0x6040: lambda: self.controlword,
                         0x6041: lambda: self.statusword, 0x6060: lambda: self.mode, 0x6061: lambda: self.mode,
                         0x6064: lambda: self.plant.count, 0x606C: lambda: self.velocity_actual_inc_s,
                         0x60FF: lambda: self.target_inc_s}
        self.pdo = PdoRuntime(dictionary, send, self._getters)
        self.boot()

    # -- life cycle -------------------------------------------------------------------------------
    def _reset_drive(self) -> None:
        self.plant.reset()
        self.error_code = 0
        self.drive_state = DriveState.SWITCH_ON_DISABLED     # NOT READY passes at once (transition 1)
        self.controlword = 0
        self.mode = 0
        self.target_inc_s = 0
        self.abort_option = int(AbortConnectionOption.FAULT)
        self.limited = False
        self.ramp_from_mm_s = 0.0
        self.ramp_left = 0

    def _reset_drive_communication(self) -> None:
        self.pdo.reset()
        self.watchdog = WatchdogState.DISARMED
        self.consecutive_misses = 0
        self.held = False
        self.fresh = False
        self.on_routes_changed()

    @property
    def pdos(self) -> PdoTable:
        return self.pdo.table

    def receive_routes(self) -> dict[int, Callable[[bytes, float], None]]:
        """The valid RPDOs' identifiers with their handlers (they change with the configuration)."""
        return {ch.cob_id: (lambda data, now_s, ch=ch: self.on_rpdo(ch, data, now_s))
                for ch in self.pdos.receive if ch.valid}

    def shutdown(self) -> None:
        """Clean stop: amplifier off, heartbeat says STOPPED."""
        if self.drive_state in (DriveState.OPERATION_ENABLED, *RAMP_STATES):
            self.drive_state = DriveState.SWITCH_ON_DISABLED
        self.ramp_left = 0
        self.state = NmtState.STOPPED
        self._send(self.heartbeat_id, protocol.encode_heartbeat(NmtState.STOPPED))

    def _on_start(self) -> None:
        if self.watchdog is not WatchdogState.TRIPPED:
            self.watchdog = WatchdogState.DISARMED
            self.consecutive_misses = 0
        for ch in self.pdos.receive:
            ch.seen, ch.pending, ch.missed = False, None, 0

    def _on_leave_operational(self) -> None:
        """NMT STOP or PRE-OPERATIONAL: the PDOs stop, so a moving drive is switched off."""
        if self.drive_state in (DriveState.OPERATION_ENABLED, *RAMP_STATES):
            self.drive_state, self.ramp_left = DriveState.SWITCH_ON_DISABLED, 0

    def _master_lost(self) -> None:
        option = self.abort_option
        if option == AbortConnectionOption.FAULT:
            self._fault(0x8130, emcy=False)              # the device sent the heartbeat EMCY
        elif option == AbortConnectionOption.DISABLE_VOLTAGE:
            self._set_state(DriveState.SWITCH_ON_DISABLED)
        elif option == AbortConnectionOption.QUICK_STOP:
            self._set_state(DriveState.QUICK_STOP_ACTIVE if self.drive_state is DriveState.OPERATION_ENABLED
                            else DriveState.SWITCH_ON_DISABLED)

    # -- the state machine ------------------------------------------------------------------------
    def _set_state(self, new: DriveState) -> None:
        old = self.drive_state
        if new is old:
            return
        if new in RAMP_STATES and old is DriveState.OPERATION_ENABLED:
            self.ramp_from_mm_s, self.ramp_left = self.plant.command_mm_s, self.ramp_cycles
        elif new in RAMP_STATES and old not in RAMP_STATES:
            new = DriveState.SWITCH_ON_DISABLED if new is DriveState.QUICK_STOP_ACTIVE else DriveState.FAULT
        if old is DriveState.FAULT and new is DriveState.SWITCH_ON_DISABLED:
            self.watchdog, self.consecutive_misses, self.error_code = WatchdogState.DISARMED, 0, 0
            self.emergency(EmcyCode.NO_ERROR, ErrorRegister.NONE)
        self.drive_state = new

    def _set_controlword(self, control: int) -> None:
        previous, self.controlword = self.controlword, control
        self._set_state(next_state(self.drive_state, control, previous))

    def _fault(self, code: int, emcy: bool = True) -> None:
        self.trips += 1
        self.error_code = code
        if emcy:
            self.emergency(code, FAULT_REGISTER, detail=self.consecutive_misses, count=self.trips)
        if self.drive_state is not DriveState.FAULT:
            self._set_state(DriveState.FAULT_REACTION_ACTIVE)

    def _trip(self) -> None:
        self.watchdog = WatchdogState.TRIPPED
        self._fault(int(EmcyCode.RPDO_TIMEOUT))

    @property
    def statusword(self) -> int:
        st = self.drive_state
        word = st.bits | cia402.SW_REMOTE
        if st in VOLTAGE_STATES:
            word |= cia402.SW_VOLTAGE_ENABLED
        if st is DriveState.OPERATION_ENABLED and self.mode == CSV and not self.controlword & CW_HALT:
            word |= cia402.SW_FOLLOWS_TARGET
        if self.limited:
            word |= cia402.SW_INTERNAL_LIMIT
        if self.held:
            word |= cia402.SW_WARNING
        return word

    @property
    def velocity_actual_inc_s(self) -> int:
        return int(round(self.plant.velocity_mm_s * self.counts_per_mm))

    @property
    def error_register(self) -> int:
        if self.drive_state in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            return FAULT_REGISTER
        return int(ErrorRegister.NONE)

    # -- PDOs -------------------------------------------------------------------------------------
    def on_rpdo(self, ch: PdoChannel, data: bytes, now_s: float) -> None:
        self.now_s = now_s
        if self.state is not NmtState.OPERATIONAL:
            return
        if len(data) != ch.layout.size:
            self.note_malformed(now_s)
            return
        ch.seen, ch.fresh = True, True
        self.fresh = True
        if ch.event_timer_ms and self.watchdog is WatchdogState.DISARMED:
            self.watchdog = WatchdogState.ARMED
        if ch.transmission <= SYNC_TYPES_MAX:
            ch.pending = data
        else:
            self._apply(ch, data, now_s)
            self._send_events(now_s)

    def _apply(self, ch: PdoChannel, data: bytes, now_s: float) -> None:
        self.commands += 1
        for index, value in zip(ch.objects, ch.layout.unpack(data)):
            if index == 0x6040:
                self._set_controlword(value)
            elif index == 0x60FF:
                self.target_inc_s = value
            elif index == 0x6060:
                if value in MODES:
                    self.mode = value
                else:
                    self.note_malformed(now_s, EmcyCode.PROTOCOL)

    def _send_events(self, now_s: float, timers: bool = False) -> None:
        if self.pdo.event_tx and self.state is NmtState.OPERATIONAL:
            self.pdo.send_events(now_s, timers)

    def poll(self, now_s: float) -> None:
        self.now_s = now_s
        super().poll(now_s)
        self._send_events(now_s, timers=True)

    # -- SYNC -------------------------------------------------------------------------------------
    def on_sync(self, data: bytes, now_s: float) -> None:
        """SYNC k: apply the synchronous RPDOs of cycle k-1, step the plant, send the TPDOs of k."""
        self.now_s = now_s
        counter = protocol.decode_sync(data)
        if counter is None:
            self.note_malformed(now_s)
            return
        self.syncs += 1
        operational = self.state is NmtState.OPERATIONAL
        if operational:
            self._check_deadlines()
            for ch in self.pdo.receive:
                if ch.pending is not None:
                    self._apply(ch, ch.pending, now_s)
                    ch.pending = None
        self._cycle(counter)
        if operational:
            self.pdo.send_sync()
            self._send_events(now_s)

    def _check_deadlines(self) -> None:
        self.held = False
        worst = 0
        for ch in self.pdo.receive:
            if ch.seen and ch.event_timer_ms:
                ch.missed = 0 if ch.fresh else ch.missed + 1
                limit = max(1, math.ceil(ch.event_timer_ms * 1e-3 / self.period_s - 1e-9))
                if ch.missed:
                    self.held = True
                    worst = max(worst, ch.missed)
                    if ch.missed >= limit and self.watchdog is WatchdogState.ARMED:
                        self.consecutive_misses = ch.missed
                        self._trip()
            ch.fresh = False
        if self.held:
            self.missed_total += 1
        self.consecutive_misses = worst
        self.fresh = False

    @property
    def needs_free_running(self) -> bool:
        """Operational with commands being monitored, or ramping down: it must not wait for SYNCs forever."""
        return self.state is NmtState.OPERATIONAL and (
            self.watchdog is WatchdogState.ARMED or self.drive_state in RAMP_STATES
            or (self.watchdog is WatchdogState.TRIPPED and abs(self.plant.velocity_mm_s) > REST_VELOCITY_MM_S))

    def on_sync_timeout(self) -> None:
        """No SYNC for longer than the SYNC timeout: trip (EMCY), then ramp down one period per call."""
        if self.watchdog is WatchdogState.ARMED:
            self.missed_total += 1
            self._trip()
        self._cycle(self.last_sync)

    def _cycle(self, counter: int) -> None:
        plant = self.plant
        st = self.drive_state
        self.limited = False
        if st is DriveState.OPERATION_ENABLED and self.state is NmtState.OPERATIONAL:
            v = self.target_inc_s if self.mode == CSV and not self.controlword & CW_HALT else 0
            top = self.max_velocity_inc_s
            if v > top or v < -top:
                v = top if v > 0 else -top
                self.limited = True
            plant.step_velocity_command(v / self.counts_per_mm)
        elif st in RAMP_STATES:
            if self.ramp_left > 0:
                self.ramp_left -= 1
                plant.step_velocity_command(self.ramp_from_mm_s * self.ramp_left / self.ramp_cycles)
            else:
                plant.step_velocity_command(0.0, enabled=False)
            if self.ramp_left == 0:
                self.drive_state = (DriveState.FAULT if st is DriveState.FAULT_REACTION_ACTIVE
                                    else DriveState.SWITCH_ON_DISABLED)
        else:
            plant.step_velocity_command(0.0, enabled=False)
        self.last_sync = counter

    # -- SDO ----------------------------------------------------------------------------------------
    def _drive_read(self, index: int, subindex: int):
        if self.pdos.handles(index):
            return self.pdos.read(index, subindex)
        if index == 0x6007:
            return self.abort_option
        getter = self._getters.get(index)
        return None if getter is None else getter()

    def _drive_write(self, index: int, subindex: int, value: int) -> int | None:
        if self.pdos.handles(index):
            abort = self.pdo.write(index, subindex, value, self.state is NmtState.PRE_OPERATIONAL)
            if abort is None:
                self.on_routes_changed()
            return abort
        if index == 0x6040:
            self._set_controlword(value)
        elif index == 0x60FF:
            self.target_inc_s = value
        elif index == 0x6060:
            if value not in MODES:
                return ABORT_VALUE_RANGE
            self.mode = value
        elif index == 0x6007:
            if value not in tuple(AbortConnectionOption):
                return ABORT_VALUE_RANGE
            self.abort_option = value
        else:
            return None
        self._send_events(self.now_s)
        return None
