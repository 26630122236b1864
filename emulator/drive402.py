"""One emulated servo pack in the ``cia402`` profile: a CiA 402 servo drive over the same plant,
friction, watchdog and fault behaviour as the card, in the modes profile position (1), profile
velocity (3), homing (6), interpolated position (7), cyclic synchronous position (8) and cyclic
synchronous velocity (9); the motion of 1-8 is ``emulator/drive_motion.py``. Torque modes (4, 10)
are refused (SDO abort 0x06090030): the emulated servo pack is a velocity loop, there is no torque
loop to command.

* Power state machine (0x6040 -> 0x6041): shutdown, switch on, enable operation (from READY TO
  SWITCH ON it passes SWITCHED ON on the way), disable operation, disable voltage, quick stop (ramp
  to zero in ``watchdog_ramp_s``, then SWITCH ON DISABLED: quick stop option 2), fault reset (rising
  edge of bit 7 in FAULT). A fault (RPDO deadline missed, SYNC lost, master's heartbeat lost with
  0x6007 = 1) ramps to zero in FAULT REACTION ACTIVE, then FAULT; 0x603F holds its EMCY code.
* In OPERATION ENABLED and mode 9 the drive follows 0x60FF (increments per second, clipped to
  0x6080 with statusword bit 11), divided by ``counts_per_mm`` into the plant's mm/s; halt (bit 8)
  commands zero. In modes 1-8 the drive's trajectory and position loop give the velocity demand
  (clipped the same way). Elsewhere the amplifier is off.
* The machine around the drive (``emulator/axis_io.py``): 0x60FD has the limit and home switches.
  A limit switch reached in OPERATION ENABLED stops the axis as a quick stop does (0x605A), sends
  EMCY 0x8612 (reference limit) and sets bit 11; while it is active, commands further into it are
  held at zero (bit 11), commands out of it are followed. Homing on a limit switch (methods 1, 2,
  17, 18) searches it instead. A following error beyond 0x6065 for 0x6066 faults (EMCY 0x8611).
* Quick stop (controlword, limit switch) per 0x605A: 0 amplifier off at once, 1 / 5 the profile
  deceleration 0x6084, 2 / 6 the quick stop ramp (``watchdog_ramp_s``, the default), then SWITCH ON
  DISABLED (1, 2) or QUICK STOP ACTIVE at rest (5, 6; enable operation resumes, transition 16).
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
    EMCY_EXTERNAL,
    EMCY_FOLLOWING_ERROR,
    EMCY_REFERENCE_LIMIT,
    AbortConnectionOption,
    DriveState,
)
from driver.protocol.codec import INT32_MAX, INT32_MIN, wrap_int32
from driver.protocol.dictionary import drive_max_velocity_inc_s
from driver.protocol.ids import EmcyCode, ErrorRegister, NmtState
from machine.model import AxisSpec, EmulatorSettings, Profile

from driver.protocol import homing
from .axis_io import DRIVE_ESTOP, NEGATIVE_LIMIT, POSITIVE_LIMIT, AxisInputs
from .device import CanopenDevice, Send
from .drive_motion import HM, POSITION_MODES, DriveMotion
from .node import REST_VELOCITY_MM_S, WatchdogState
from .pdo import SYNC_TYPES_MAX, PdoChannel, PdoRuntime, PdoTable, dictionary_variable
from .plant import AxisPlant

CSV = int(cia402.Mode.CYCLIC_SYNCHRONOUS_VELOCITY)
MODES = (int(cia402.Mode.NO_MODE),) + tuple(int(m) for m in cia402.DRIVE_MODES)
MOTION_MODES = tuple(m for m in MODES if m not in (0, CSV))
ABORT_VALUE_RANGE = 0x06090030
ABORT_VALUE_TOO_HIGH = 0x06090031
ABORT_VALUE_TOO_LOW = 0x06090032
LIMITS = NEGATIVE_LIMIT | POSITIVE_LIMIT
QUICK_STOP_OPTIONS = tuple(int(o) for o in cia402.QuickStopOption)
STAY_OPTIONS = (int(cia402.QuickStopOption.SLOW_DOWN_RAMP_STAY), int(cia402.QuickStopOption.QUICK_STOP_RAMP_STAY))
SLOW_DOWN_OPTIONS = (int(cia402.QuickStopOption.SLOW_DOWN_RAMP), int(cia402.QuickStopOption.SLOW_DOWN_RAMP_STAY))

# the drive's parameters: (index, sub) -> the DriveMotion attribute, and whether the value is a time
# in ms (kept in SYNC periods there)
PARAMETERS = {
    (0x607A, 0): ("target_position", False), (0x6081, 0): ("profile_velocity", False),
    (0x607F, 0): ("max_profile_velocity", False), (0x6083, 0): ("profile_acceleration", False),
    (0x6084, 0): ("profile_deceleration", False), (0x607D, 1): ("software_min", False),
    (0x607D, 2): ("software_max", False), (0x6065, 0): ("following_window", False),
    (0x6066, 0): ("following_cycles", True), (0x6067, 0): ("position_window", False),
    (0x6068, 0): ("position_cycles", True), (0x606D, 0): ("velocity_window", False),
    (0x606E, 0): ("velocity_cycles", True), (0x606F, 0): ("velocity_threshold", False),
    (0x6070, 0): ("threshold_cycles", True), (0x6098, 0): ("homing_method", False),
    (0x6099, 1): ("homing_switch_speed", False), (0x6099, 2): ("homing_zero_speed", False),
    (0x609A, 0): ("homing_acceleration", False), (0x607C, 0): ("home_offset", False),
    (0x60B1, 0): ("velocity_offset", False), (0x60C1, 1): ("ip_record", False),
    (0x2110, 0): ("kp", False), (0x2111, 0): ("ff", False),
}
TARGET_POSITION, IP_RECORD = (0x607A, 0), (0x60C1, 1)
OTHER_PARAMETERS = ((0x605A, 0), (0x605D, 0), (0x6086, 0), (0x60C0, 0), (0x60C2, 1), (0x60C2, 2))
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

    profile = Profile.CIA402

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
        self.inputs = AxisInputs(spec.emulation.switches, spec.counts_per_mm)
        gain = spec.emulation.drive.position_gain_per_s
        if gain is None:                  # case A's rule for the axis's own loop (machine.model.DriveLoop)
            gain = position_gain_for(spec, period_s)
        self.motion = DriveMotion(period_s, self.inputs, gain, spec.emulation.drive.velocity_feedforward)
        self.defaults = {key: _default(dictionary, *key) for key in (*PARAMETERS, *OTHER_PARAMETERS)}
        self.defaults[(0x2110, 0)] = gain
        motion = self.motion
        self._getters = {0x603F: lambda: self.error_code, 0x6040: lambda: self.controlword,
                         0x6041: lambda: self.statusword, 0x6060: lambda: self.mode, 0x6061: lambda: self.mode,
                         0x6064: self._position_actual, 0x606C: lambda: self.velocity_actual_inc_s,
                         0x60FF: lambda: self.target_inc_s, 0x6062: self._position_demand,
                         0x6063: lambda: self.plant.count, 0x606B: lambda: int(round(self.velocity_demand_inc_s)),
                         0x60F4: lambda: motion.following_error(self.plant.count) if self.mode in POSITION_MODES else 0,
                         0x60FD: lambda: self.inputs.inputs | (DRIVE_ESTOP if self.inputs.estop else 0), 0x607A: lambda: motion.target_position,
                         0x6081: lambda: motion.profile_velocity, 0x6083: lambda: motion.profile_acceleration,
                         0x6084: lambda: motion.profile_deceleration, 0x60B1: lambda: motion.velocity_offset,
                         0x60C1: lambda: motion.ip_record, 0x2019: lambda: int(motion.homed)}
        self.pdo = PdoRuntime(dictionary, send, self._getters)
        self.boot()

    def _position_actual(self) -> int:
        v = self.plant.count + self.motion.home_shift
        return v if INT32_MIN <= v <= INT32_MAX else wrap_int32(v)

    def _position_demand(self) -> int:
        v = int(round(self.motion.p_demand)) + self.motion.home_shift if self.mode in POSITION_MODES else \
            self._position_actual()
        return v if INT32_MIN <= v <= INT32_MAX else wrap_int32(v)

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
        self.estop_seen = False            # the E-stop input as the last SYNC saw it
        self.ramp_from_mm_s = 0.0
        self.ramp_left = 0
        self.ramp_total = self.ramp_cycles
        self.velocity_demand_inc_s = 0.0
        self.params = dict(self.defaults)
        for key, value in self.params.items():
            self._set_parameter(key, value)
        self.motion.power_on()
        self.inputs.reset(self.plant.position_mm)

    def _set_parameter(self, key: tuple[int, int], value) -> None:
        self.params[key] = value
        spec = PARAMETERS.get(key)
        if spec is None:
            if key == (0x60C2, 1) or key == (0x60C2, 2):
                seconds = self.params[(0x60C2, 1)] * 10.0 ** self.params[(0x60C2, 2)]
                self.motion.ip_cycles = max(1, round(seconds / self.period_s))
            return
        attribute, is_time = spec
        setattr(self.motion, attribute, self.motion.cycles(value) if is_time else value)

    def _reset_drive_communication(self) -> None:
        self.pdo.reset()
        self.watchdog = WatchdogState.DISARMED
        self.consecutive_misses = 0
        self.held = False
        self.fresh = False
        self.on_routes_changed()

    @property
    def pdos(self) -> PdoTable:
        """The drive's PDO configuration (mapping and communication parameters)."""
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
        option = self.params[(0x605A, 0)]
        if new is DriveState.QUICK_STOP_ACTIVE and old is DriveState.OPERATION_ENABLED and option == 0:
            new = DriveState.SWITCH_ON_DISABLED                      # 0x605A = 0: amplifier off at once
        if new in RAMP_STATES and old is DriveState.OPERATION_ENABLED:
            self.ramp_from_mm_s, self.ramp_left = self.plant.command_mm_s, self.ramp_cycles
            if new is DriveState.QUICK_STOP_ACTIVE and option in SLOW_DOWN_OPTIONS:
                speed = abs(self.ramp_from_mm_s) * self.counts_per_mm
                self.ramp_left = max(1, math.ceil(speed / self.motion.profile_deceleration / self.period_s - 1e-9))
            self.ramp_total = self.ramp_left
        elif new in RAMP_STATES and old not in RAMP_STATES:
            new = DriveState.SWITCH_ON_DISABLED if new is DriveState.QUICK_STOP_ACTIVE else DriveState.FAULT
        if old is DriveState.FAULT and new is DriveState.SWITCH_ON_DISABLED:
            self.watchdog, self.consecutive_misses, self.error_code = WatchdogState.DISARMED, 0, 0
            self.motion.following_error_flag = False
            self.emergency(EmcyCode.NO_ERROR, ErrorRegister.NONE)
        if new is DriveState.OPERATION_ENABLED:
            self.motion.reset(self.plant.count, self.plant.velocity_mm_s * self.counts_per_mm)
        self.drive_state = new

    def _set_controlword(self, control: int) -> None:
        previous, self.controlword = self.controlword, control
        state = self.drive_state
        if self.inputs.estop and control & CW_SWITCH_ON and not control & CW_FAULT_RESET:
            control &= ~(CW_SWITCH_ON | CW_ENABLE_OPERATION)         # E-stop pressed: no switching on
        if (state is DriveState.QUICK_STOP_ACTIVE and self.ramp_left == 0 and self.params[(0x605A, 0)] in STAY_OPTIONS
                and control & 0x8F == cia402.CMD_ENABLE_OPERATION):
            self._set_state(DriveState.OPERATION_ENABLED)            # transition 16: resume from a stop at rest
            return
        self._set_state(next_state(state, control, previous))
        if self.drive_state is DriveState.OPERATION_ENABLED and self.mode in MOTION_MODES:
            self.motion.on_controlword(self.mode, control, previous if state is DriveState.OPERATION_ENABLED else 0,
                                       self.plant.count)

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
        """The statusword 0x6041 as the drive reports it now."""
        st = self.drive_state
        word = st.bits | cia402.SW_REMOTE
        if st in VOLTAGE_STATES:
            word |= cia402.SW_VOLTAGE_ENABLED
        mode = self.mode
        if st is DriveState.OPERATION_ENABLED and mode == CSV and not self.controlword & CW_HALT:
            word |= cia402.SW_FOLLOWS_TARGET
        elif mode == HM or st is DriveState.OPERATION_ENABLED and mode in MOTION_MODES:
            word |= self.motion.status_bits(mode, self.controlword)
        if self.motion.following_error_flag and mode in POSITION_MODES:
            word |= cia402.SW_FOLLOWING_ERROR                        # kept through the fault it caused
        if self.limited or self.inputs.inputs & LIMITS:
            word |= cia402.SW_INTERNAL_LIMIT
        if self.held:
            word |= cia402.SW_WARNING
        return word

    @property
    def velocity_actual_inc_s(self) -> int:
        """Velocity actual value 0x606C, inc/s."""
        return int(round(self.plant.velocity_mm_s * self.counts_per_mm))

    @property
    def error_register(self) -> int:
        """The error register 0x1001: set in a fault."""
        if self.drive_state in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            return FAULT_REGISTER
        return int(ErrorRegister.NONE)

    # -- PDOs -------------------------------------------------------------------------------------
    def on_rpdo(self, ch: PdoChannel, data: bytes, now_s: float) -> None:
        """Receive PDO ``data`` on channel ``ch`` at ``now_s`` (only in OPERATIONAL): controlword and
        targets as its mapping says.
        """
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
        control = None
        for index, value in zip(ch.objects, ch.layout.unpack(data)):
            if index == 0x6040:
                control = value                  # last: a set-point in the same PDO is taken with its bit 4
            elif index == 0x60FF:
                self.target_inc_s = self.motion.pv_target = value
            elif index == 0x6060:
                if value in MODES:
                    self._set_mode(value)
                else:
                    self.note_malformed(now_s, EmcyCode.PROTOCOL)
            elif index == 0x607A:                # the cyclic targets: full INTEGER32 range, nothing to check
                self.motion.target_position = self.params[TARGET_POSITION] = value
            elif index == 0x60C1:
                self.motion.ip_record = self.params[IP_RECORD] = value
            elif index:
                key = (index, 1 if index == 0x60C1 else 0)
                if self._check_range(key, value) is None:
                    self._set_parameter(key, value)
                else:
                    self.note_malformed(now_s, EmcyCode.PROTOCOL)
        if control is not None:
            self._set_controlword(control)

    def _set_mode(self, mode: int) -> None:
        if mode != self.mode:
            self.mode = mode
            self.motion.reset(self.plant.count, self.plant.velocity_mm_s * self.counts_per_mm)

    def _send_events(self, now_s: float, timers: bool = False) -> None:
        if self.pdo.event_tx and self.state is NmtState.OPERATIONAL:
            self.pdo.send_events(now_s, timers)

    def poll(self, now_s: float) -> None:
        """Timers at ``now_s``: heartbeat, event-timer PDOs, the SYNC watchdog."""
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
        inputs = self.inputs
        if inputs.estop is not self.estop_seen:
            self._on_estop(inputs.estop)
        st = self.drive_state
        self.limited = False
        enabled = st is DriveState.OPERATION_ENABLED and self.state is NmtState.OPERATIONAL
        if enabled:
            mode = self.mode
            if mode == CSV:
                v = self.target_inc_s if not self.controlword & CW_HALT else 0
            elif mode in MOTION_MODES:
                motion = self.motion
                v = motion.step(mode, self.controlword, plant.count, plant.velocity_mm_s * self.counts_per_mm)
                self.limited = motion.limited
            else:
                v = 0
            top = self.max_velocity_inc_s
            if v > top or v < -top:
                v = top if v > 0 else -top
                self.limited = True
            switches = inputs.inputs & LIMITS
            if switches and not (mode == HM and switches & homing.searched_limits(self.motion.homing_method)):
                if v < 0 and switches & NEGATIVE_LIMIT or v > 0 and switches & POSITIVE_LIMIT:
                    v = 0                                      # no further into an active limit switch
                    self.limited = True
                    if mode in POSITION_MODES:
                        self.motion.hold(plant.count)
            self.velocity_demand_inc_s = v
            plant.step_velocity_command(v / self.counts_per_mm)
        elif st in RAMP_STATES:
            if self.ramp_left > 0:
                self.ramp_left -= 1
                plant.step_velocity_command(self.ramp_from_mm_s * self.ramp_left / self.ramp_total)
            elif st is DriveState.QUICK_STOP_ACTIVE and self.params[(0x605A, 0)] in STAY_OPTIONS:
                plant.step_velocity_command(0.0)               # at rest, amplifier on: resumable
            else:
                plant.step_velocity_command(0.0, enabled=False)
            if self.ramp_left == 0 and not (st is DriveState.QUICK_STOP_ACTIVE
                                            and self.params[(0x605A, 0)] in STAY_OPTIONS):
                self.drive_state = (DriveState.FAULT if st is DriveState.FAULT_REACTION_ACTIVE
                                    else DriveState.SWITCH_ON_DISABLED)
        else:
            plant.step_velocity_command(0.0, enabled=False)
        before = inputs.inputs
        after = inputs.update(plant.position_mm)
        if enabled and (after != before or self.motion.following_fault):
            self._watch_machine(before, after)
        self.last_sync = counter

    def _on_estop(self, pressed: bool) -> None:
        """The machine's E-stop input changed: pressed, a moving drive stops itself as a quick stop does
        (0x605A) and every drive reports EMCY 0x9000 (external error); released, EMCY 0x0000. While it
        is pressed the drive does not switch on (it stays READY TO SWITCH ON or below)."""
        self.estop_seen = pressed
        if pressed:
            self.emergency(EMCY_EXTERNAL, int(ErrorRegister.GENERIC), detail=1)
            if self.drive_state is DriveState.OPERATION_ENABLED:
                self._set_state(DriveState.QUICK_STOP_ACTIVE)
            elif self.drive_state in (DriveState.SWITCHED_ON, DriveState.READY_TO_SWITCH_ON):
                self._set_state(DriveState.SWITCH_ON_DISABLED)
        else:
            self.emergency(EmcyCode.NO_ERROR, ErrorRegister.NONE)

    def _watch_machine(self, before: int, after: int) -> None:
        """A limit switch newly reached stops the axis (quick stop, EMCY); a following error faults."""
        reached = after & ~before & LIMITS
        if reached and self.mode != HM:                  # homing meets switches itself (a search or an error)
            self.emergency(EMCY_REFERENCE_LIMIT, int(ErrorRegister.GENERIC), detail=reached)
            self._set_state(DriveState.QUICK_STOP_ACTIVE)
        if self.motion.following_fault:
            self.motion.following_fault = False
            self.error_code = EMCY_FOLLOWING_ERROR
            self.trips += 1
            self.emergency(EMCY_FOLLOWING_ERROR, int(ErrorRegister.GENERIC), count=self.trips)
            self._set_state(DriveState.FAULT_REACTION_ACTIVE)

    # -- SDO ----------------------------------------------------------------------------------------
    def _drive_read(self, index: int, subindex: int):
        if self.pdos.handles(index):
            return self.pdos.read(index, subindex)
        if index == 0x6007:
            return self.abort_option
        key = (index, subindex)
        if key in self.params:
            value = self.params[key]
            return float(self.motion.kp if key == (0x2110, 0) else value) if index in (0x2110, 0x2111) else value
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
            self.target_inc_s = self.motion.pv_target = value
        elif index == 0x6060:
            if value not in MODES:
                return ABORT_VALUE_RANGE                 # torque modes (4, 10), vl (2) and the unknown ones
            self._set_mode(value)
        elif (index, subindex) in self.params:
            abort = self._check_range((index, subindex), value)
            if abort is not None:
                return abort
            self._set_parameter((index, subindex), value)
        elif index == 0x6007:
            if value not in tuple(AbortConnectionOption):
                return ABORT_VALUE_RANGE
            self.abort_option = value
        else:
            return None
        self._send_events(self.now_s)
        return None

    def _check_range(self, key: tuple[int, int], value) -> int | None:
        """The abort code for writing ``value`` to ``key``: the dictionary's range (too low / too
        high), values the drive does not implement (0x06090030), or None."""
        index, sub = key
        var = dictionary_variable(self.dictionary, index, sub)
        if var is not None and var.min is not None and value < var.min:
            return ABORT_VALUE_TOO_LOW
        if var is not None and var.max is not None and value > var.max:
            return ABORT_VALUE_TOO_HIGH
        if index == 0x605A and value not in QUICK_STOP_OPTIONS:
            return ABORT_VALUE_RANGE
        if index == 0x6098 and value not in homing.METHODS:
            return ABORT_VALUE_RANGE                     # a homing method this drive does not implement
        if index == 0x2110 and not 0.0 < value <= 1000.0 or index == 0x2111 and not 0.0 <= value <= 2.0:
            return ABORT_VALUE_RANGE
        if index == 0x60C2:
            value_, exponent = (value, self.params[(0x60C2, 2)]) if sub == 1 else (self.params[(0x60C2, 1)], value)
            periods = value_ * 10.0 ** exponent / self.period_s
            if periods < 1.0 - 1e-9 or abs(periods - round(periods)) > 1e-6 * periods:
                return ABORT_VALUE_RANGE                 # not a whole number of SYNC periods
        return None


def position_gain_for(spec: AxisSpec, period_s: float, damping: float = 0.707) -> float:
    """The drive's default K_p (1/s): the gain that gives the axis's own loop ``damping`` (case A's rule)."""
    from design.position import gain_for_damping          # only for a machine file without the gain
    from design.tf import DiscreteTF
    return gain_for_damping(DiscreteTF(spec.velocity_num, spec.velocity_den, period_s), damping)


def _default(dictionary: od.ObjectDictionary, index: int, subindex: int):
    var = dictionary_variable(dictionary, index, subindex)
    if var is None:
        raise KeyError(f"the drive's dictionary has no 0x{index:04X}:{subindex}")
    return var.default
