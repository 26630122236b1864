"""The motion of the emulated CiA 402 drive in the modes beyond CSV: profile position (1), profile
velocity (3), homing (6), interpolated position (7) and cyclic synchronous position (8).

One ``step`` per SYNC turns the mode's set-points into the velocity demand for the servo pack's
velocity loop, in increments per second:

* position modes (1, 6, 7, 8): a trajectory (``ramps.step_position``, the homing searches, the
  linear interpolation of IP, the targets of CSP) gives the position demand p_d and its velocity
  v_d; the drive's position loop closes around the plant as a real drive's does, a P controller
  with velocity feedforward: velocity demand = ff v_d + K_p (p_d - p_actual), K_p and ff the
  manufacturer objects 0x2110 / 0x2111 (the machine file's ``drive_position_gain_per_s``, by default
  case A's gain of the axis). In CSP v_d is the targets' difference per period plus 0x60B1.
* profile velocity (3): the ramped velocity demand, integrated into a position demand, through the
  same loop: the servo pack's velocity loop has a DC gain V(1) below 1 (0.86 on the paper's x
  axis), so without it the velocity would settle short of 0x60FF; with it the axis holds its
  position at zero speed, as a servo drive does. No following error monitoring in PV.

The loop uses the encoder count of the last SYNC (what TPDO1 carried), so with the plant's leading
z^-1 the drive's loop is the case A loop of eq. (1) with the drive's gain: the following error
0x60F4 is the one the machine gives, not zero. Internally positions are encoder counts (0x6063);
what the master reads and writes (0x6064, 0x6062, 0x607A, 0x607D, 0x60C1) is that plus the shift
homing sets so that the home position reads the home offset 0x607C.

Window and time objects (0x6065/6, 0x6067/8, 0x606D/E, 0x606F/70) count SYNC periods:
ceil(ms / period). Everything here is floats and ints; faults are flags the node turns into states.
"""

from __future__ import annotations

import math

from driver.protocol.cia402 import (
    CW_CHANGE_SET_IMMEDIATELY,
    CW_HALT,
    CW_NEW_SET_POINT,
    CW_RELATIVE,
    SW_FOLLOWING_ERROR,
    SW_HOMING_ATTAINED,
    SW_HOMING_ERROR,
    SW_INTERNAL_LIMIT,
    SW_IP_ACTIVE,
    SW_SET_POINT_ACKNOWLEDGE,
    SW_SPEED_ZERO,
    SW_TARGET_REACHED,
    Mode,
)

from driver.protocol import homing
from .axis_io import NEGATIVE_LIMIT, POSITIVE_LIMIT, AxisInputs
from driver.protocol.homing import HomingStatus
from .ramps import ramp_velocity, step_position

PP, PV, HM, IP, CSP = (int(Mode.PROFILE_POSITION), int(Mode.PROFILE_VELOCITY), int(Mode.HOMING),
                       int(Mode.INTERPOLATED_POSITION), int(Mode.CYCLIC_SYNCHRONOUS_POSITION))
POSITION_MODES = (PP, HM, IP, CSP)
WINDOW_OFF = 0xFFFFFFFF                  # 0x6065: following error monitoring off
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1


class DriveMotion:
    """Set-points, trajectory generator, position loop and windows of one drive (module docstring)."""

    def __init__(self, period_s: float, inputs: AxisInputs, gain_per_s: float, feedforward: float):
        self.dt = period_s
        self.inputs = inputs
        self.kp = gain_per_s
        self.ff = feedforward
        # parameters in drive units (the node writes them; the defaults are the dictionary's)
        self.target_position = 0            # 0x607A
        self.profile_velocity = 0           # 0x6081
        self.max_profile_velocity = 0       # 0x607F
        self.profile_acceleration = 1       # 0x6083
        self.profile_deceleration = 1       # 0x6084
        self.software_min = INT32_MIN       # 0x607D:1
        self.software_max = INT32_MAX       # 0x607D:2
        self.following_window = WINDOW_OFF  # 0x6065
        self.following_cycles = 1           # 0x6066
        self.position_window = 0            # 0x6067
        self.position_cycles = 1            # 0x6068
        self.velocity_window = 0            # 0x606D
        self.velocity_cycles = 1            # 0x606E
        self.velocity_threshold = 0         # 0x606F
        self.threshold_cycles = 1           # 0x6070
        self.homing_method = 0              # 0x6098
        self.homing_switch_speed = 1        # 0x6099:1
        self.homing_zero_speed = 1          # 0x6099:2
        self.homing_acceleration = 1        # 0x609A
        self.home_offset = 0                # 0x607C
        self.velocity_offset = 0            # 0x60B1
        self.ip_record = 0                  # 0x60C1:1
        self.ip_cycles = 1                  # 0x60C2 in SYNC periods
        self.pv_target = 0                  # 0x60FF (PV shares it with CSV)
        self.power_on()

    def power_on(self) -> None:
        """Boot or NMT reset: not homed, positions are encoder counts again."""
        self.homed = False
        self.home_shift = 0                 # user position = encoder count + home_shift
        self.reset(0, 0.0)

    def cycles(self, ms: int) -> int:
        """A time object (ms) in SYNC periods, at least 1."""
        return max(1, math.ceil(ms * 1e-3 / self.dt - 1e-9))

    # -- state ------------------------------------------------------------------------------------
    def reset(self, count: int, velocity_inc_s: float) -> None:
        """The demand takes over where the axis is (enable, mode change, quick stop left)."""
        self.p_demand = float(count)
        self.v_demand = velocity_inc_s
        self.command = 0.0                  # the velocity demand to the velocity loop (0x606B)
        self.pv_goal = 0.0                  # PV: the ramp's goal (the target, clipped; 0 when halted)
        self.clipped = False                # a set-point was clipped when it arrived (bit 11 at the next SYNC)
        self.active = False                 # PP: a set-point is being moved to
        self.target_raw = float(count)      # PP: its target (counts)
        self.last_target_user = count + self.home_shift
        self.pending: float | None = None   # PP: a buffered set-point (single set-point mode)
        self.acknowledge = False
        self.limited = False
        self.reached = False
        self.in_window = 0                  # samples inside the window of the mode's "reached"
        self.zero_samples = 0
        self.following_samples = 0
        self.following_error_flag = False
        self.following_fault = False        # raised once: the node faults (EMCY 0x8611)
        self.ip_start = self.ip_end = float(count)
        self.ip_step = 0
        self.ip_on = False
        self.csp_last = float(count)
        self.homing_phases: list = []
        self.homing_status = HomingStatus.COMPLETED if self.homed else HomingStatus.INTERRUPTED
        self.homing_latch = 0

    def hold(self, count: int) -> None:
        """Stopped against a limit switch: the demand stays where the axis is (the set-points stay)."""
        self.p_demand, self.v_demand = float(count), 0.0
        self.csp_last = self.ip_start = self.ip_end = float(count)
        self.active = False

    def following_error(self, count: int) -> int:
        return int(round(self.p_demand - count))

    # -- helpers ------------------------------------------------------------------------------------
    def _clip_user(self, user: int) -> int:
        if user < self.software_min:
            self.limited = True
            return self.software_min
        if user > self.software_max:
            self.limited = True
            return self.software_max
        return user

    def _speed(self) -> float:
        top = self.max_profile_velocity
        if self.profile_velocity > top:
            self.limited = True
            return float(top)
        return float(self.profile_velocity)

    def _loop(self, count: int, v_ff: float) -> float:
        return v_ff + self.kp * (self.p_demand - count)

    # -- one SYNC -------------------------------------------------------------------------------------
    def on_controlword(self, mode: int, control: int, previous: int, count: int) -> None:
        """A new controlword in OPERATION ENABLED: bit 4's edges act when they arrive (PP takes the
        set-point and acknowledges it, homing starts or is interrupted); the motion follows at SYNC."""
        rising = control & CW_NEW_SET_POINT and not previous & CW_NEW_SET_POINT
        falling = previous & CW_NEW_SET_POINT and not control & CW_NEW_SET_POINT
        if mode == PP:
            if rising:
                self._new_set_point(control)
            elif not control & CW_NEW_SET_POINT and self.pending is None:
                self.acknowledge = False
        elif mode == HM:
            if rising and not control & CW_HALT:
                self._start_homing(count)
            elif (falling or control & CW_HALT) and self.homing_status is HomingStatus.IN_PROGRESS:
                self.homing_status = HomingStatus.INTERRUPTED

    def step(self, mode: int, control: int, count: int, velocity_inc_s: float) -> float:
        """The velocity demand (inc/s) for this SYNC in ``mode`` with ``control`` (0x6040), the
        encoder ``count`` of the last SYNC and the actual velocity."""
        self.limited = self.clipped
        self.clipped = False
        halt = control & CW_HALT
        if mode == CSP:
            cmd = self._csp(count, halt)
        elif mode == PP:
            cmd = self._pp(control, halt, count)
        elif mode == PV:
            cmd = self._pv(halt, count)
        elif mode == HM:
            cmd = self._homing(halt, count)
        elif mode == IP:
            cmd = self._ip(control, halt, count)
        else:
            self.p_demand, self.v_demand, cmd = float(count), 0.0, 0.0
        if mode in POSITION_MODES:
            self._monitor_following(count)
            if mode == PP:
                self._monitor_position(count)
        else:
            self._monitor_velocity(velocity_inc_s)
        self.command = cmd
        return cmd

    def _csp(self, count: int, halt: int) -> float:
        if halt:
            self.v_demand = 0.0
            return self._loop(count, 0.0)
        target = float(self._clip_user(self.target_position) - self.home_shift)
        v = (target - self.csp_last) / self.dt
        self.csp_last = self.p_demand = target
        self.v_demand = v + self.velocity_offset
        return self._loop(count, self.ff * v + self.velocity_offset)

    def _new_set_point(self, control: int) -> None:
        """PP: take 0x607A (relative to the last target with bit 6), clipped to 0x607D; with bit 5, or
        when no move is in progress, at once, else after the move in progress (one is buffered)."""
        user = self.target_position + (self.last_target_user if control & CW_RELATIVE else 0)
        if user < INT32_MIN or user > INT32_MAX:
            user = INT32_MIN if user < 0 else INT32_MAX
        self.limited = False
        user = self._clip_user(user)
        self.clipped = self.limited
        self.last_target_user = user
        raw = float(user - self.home_shift)
        if not self.active or control & CW_CHANGE_SET_IMMEDIATELY:
            self.target_raw, self.active, self.pending = raw, True, None
        else:
            self.pending = raw
        self.acknowledge = True
        self.in_window = 0

    def _pp(self, control: int, halt: int, count: int) -> float:
        dt = self.dt
        if halt:
            v = self.v_demand
            nv = ramp_velocity(v, 0.0, self.profile_acceleration, self.profile_deceleration, dt)
            self.p_demand += 0.5 * (v + nv) * dt
            self.v_demand = nv
        elif self.active:
            v = self.v_demand
            self.p_demand, self.v_demand, arrived = step_position(
                self.p_demand, v, self.target_raw, self._speed(), self.profile_acceleration,
                self.profile_deceleration, dt)
            if arrived:
                self.active = False
                if self.pending is not None:
                    self.target_raw, self.active, self.pending = self.pending, True, None
                    if not control & CW_NEW_SET_POINT:
                        self.acknowledge = False             # the buffer is free again
        else:
            self.v_demand = 0.0
        return self._loop(count, self.ff * self.v_demand)

    def _pv(self, halt: int, count: int) -> float:
        target = 0.0 if halt else float(self.pv_target)
        top = self.max_profile_velocity
        if target > top or target < -top:
            target = float(top) if target > 0 else float(-top)
            self.limited = True
        v = self.v_demand
        nv = ramp_velocity(v, target, self.profile_acceleration, self.profile_deceleration, self.dt)
        self.p_demand += 0.5 * (v + nv) * self.dt
        self.v_demand = nv
        self.pv_goal = target
        return self._loop(count, self.ff * nv)

    def _ip(self, control: int, halt: int, count: int) -> float:
        enabled = bool(control & CW_NEW_SET_POINT) and not halt
        if enabled and not self.ip_on:
            self.ip_start = self.ip_end = self.p_demand
            self.ip_step = 0
        self.ip_on = enabled
        if not enabled:                                  # bit 4 off: hold the demand; halt: brake to rest
            v = self.v_demand
            nv = 0.0
            if halt:
                nv = ramp_velocity(v, 0.0, self.profile_acceleration, self.profile_deceleration, self.dt)
                self.p_demand += 0.5 * (v + nv) * self.dt
            self.v_demand = nv
            return self._loop(count, self.ff * nv)
        n = self.ip_cycles
        if self.ip_step == 0:
            self.ip_start = self.ip_end
            self.ip_end = float(self._clip_user(self.ip_record) - self.home_shift)
        self.ip_step += 1
        self.p_demand = self.ip_start + (self.ip_end - self.ip_start) * self.ip_step / n
        self.v_demand = (self.ip_end - self.ip_start) / (n * self.dt)
        if self.ip_step >= n:
            self.ip_step = 0
        return self._loop(count, self.ff * self.v_demand)

    # -- homing -------------------------------------------------------------------------------------
    def _homing(self, halt: int, count: int) -> float:
        if halt and self.homing_status is HomingStatus.IN_PROGRESS:
            self.homing_status = HomingStatus.INTERRUPTED
        status = self.homing_status
        inputs = self.inputs
        goal = 0.0
        if status is HomingStatus.IN_PROGRESS:
            direction, speed, event = self.homing_phases[0]
            goal = direction * float(self.homing_switch_speed if speed == homing.SWITCH else self.homing_zero_speed)
            bits = inputs.inputs
            unexpected = bits & (NEGATIVE_LIMIT | POSITIVE_LIMIT) & ~homing.searched_limits(self.homing_method)
            if unexpected and event not in (homing.Event.NEG_OFF, homing.Event.POS_OFF):
                self.homing_status = HomingStatus.ERROR_MOVING
                goal = 0.0
            elif self.v_demand * direction > 0.0 and event.happened(bits, inputs.index_seen):
                self.homing_phases.pop(0)
                if not self.homing_phases:
                    self._home_found(inputs.latched_count if event is homing.Event.INDEX else count)
                    goal = 0.0
        acc = float(self.homing_acceleration)
        v = self.v_demand
        nv = ramp_velocity(v, goal, acc, acc, self.dt)
        self.p_demand += 0.5 * (v + nv) * self.dt
        self.v_demand = nv
        if nv == 0.0:
            if self.homing_status is HomingStatus.ATTAINED:
                self.homing_status = HomingStatus.COMPLETED
            elif self.homing_status is HomingStatus.ERROR_MOVING:
                self.homing_status = HomingStatus.ERROR_AT_REST
        return self._loop(count, self.ff * nv)

    def _start_homing(self, count: int) -> None:
        method = self.homing_method
        self.homed = False
        if method not in homing.METHODS:
            self.homing_status = HomingStatus.ERROR_AT_REST if self.v_demand == 0.0 else HomingStatus.ERROR_MOVING
            return
        self.homing_phases = homing.phases(method, self.inputs.inputs)
        self.homing_status = HomingStatus.IN_PROGRESS
        if not self.homing_phases:
            self._home_found(count)

    def _home_found(self, home_count: int) -> None:
        """Home is ``home_count`` (encoder counts): from now on it reads as the home offset."""
        self.homing_latch = home_count
        self.home_shift = self.home_offset - home_count
        self.homed = True
        self.homing_status = HomingStatus.ATTAINED

    # -- monitoring -----------------------------------------------------------------------------------
    def _monitor_following(self, count: int) -> None:
        window = self.following_window
        if window == WINDOW_OFF:
            return
        if abs(self.p_demand - count) > window:
            self.following_samples += 1
            if self.following_samples > self.following_cycles and not self.following_error_flag:
                self.following_error_flag = self.following_fault = True
        else:
            self.following_samples = 0

    def _monitor_position(self, count: int) -> None:
        """PP's target reached: the actual position within 0x6067 of the target."""
        if abs(self.target_raw - count) <= self.position_window:
            self.in_window += 1
        else:
            self.in_window = 0

    def _monitor_velocity(self, velocity_inc_s: float) -> None:
        if abs(self.pv_goal - velocity_inc_s) <= self.velocity_window:
            self.in_window += 1
        else:
            self.in_window = 0
        if abs(velocity_inc_s) <= self.velocity_threshold:
            self.zero_samples += 1
        else:
            self.zero_samples = 0

    # -- statusword bits 10-13 ------------------------------------------------------------------------
    def status_bits(self, mode: int, control: int) -> int:
        bits = SW_INTERNAL_LIMIT if self.limited else 0
        if mode == PP:
            if self.acknowledge:
                bits |= SW_SET_POINT_ACKNOWLEDGE
            if control & CW_HALT:
                if self.v_demand == 0.0:
                    bits |= SW_TARGET_REACHED
            elif not self.active and self.in_window >= self.position_cycles:
                bits |= SW_TARGET_REACHED
        elif mode == PV:
            if (self.v_demand == 0.0 if control & CW_HALT else self.in_window >= self.velocity_cycles):
                bits |= SW_TARGET_REACHED
            if self.zero_samples >= self.threshold_cycles:
                bits |= SW_SPEED_ZERO
        elif mode == HM:
            error, attained, reached = self.homing_status.value
            bits |= (SW_HOMING_ERROR if error else 0) | (SW_HOMING_ATTAINED if attained else 0) | (
                SW_TARGET_REACHED if reached else 0)
            return bits
        elif mode == IP:
            if self.ip_on:
                bits |= SW_IP_ACTIVE
            elif self.v_demand == 0.0:
                bits |= SW_TARGET_REACHED
        elif mode == CSP and not control & CW_HALT:
            bits |= SW_SET_POINT_ACKNOWLEDGE       # bit 12: target position followed
        if self.following_error_flag:
            bits |= SW_FOLLOWING_ERROR
        return bits
