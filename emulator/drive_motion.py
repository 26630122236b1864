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
ceil(ms / period). Faults are flags the node turns into states.

The per-SYNC law (``step``: the trajectories, the loop, the windows) is written once, as compiled
kernels over this drive's parameter and state rows (``emulator.drive_motion_kernel``); this class
is the drive's view of those rows (its attributes read and write them) and does what happens only
when a controlword or a parameter arrives: PP's new set-point, homing's start, a reset.
"""

from __future__ import annotations

import math

import numpy as np

from design import jit
from driver.protocol import homing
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
)
from driver.protocol.homing import HomingStatus
from . import drive_motion_kernel as K
from .axis_io import AxisInputs
from .rows import row_property
from .drive_motion_kernel import CSP, HM, IP, PP, PV

POSITION_MODES = (PP, HM, IP, CSP)
WINDOW_OFF = 0xFFFFFFFF                  # 0x6065: following error monitoring off
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1


class DriveMotion:
    """Set-points, trajectory generator, position loop and windows of one drive (module docstring)."""

    def __init__(self, period_s: float, inputs: AxisInputs, gain_per_s: float, feedforward: float):
        self.inputs = inputs
        self._par2 = np.zeros((1, K.N_PAR))              # the kernels' one-row lane
        self._st2 = np.zeros((1, K.N_ST))
        self.par, self.st = self._par2[0], self._st2[0]
        self.dt = period_s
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
        self.pending = None
        self.power_on()
        # the kernel's first call compiles it or loads it from numba's cache: here, on scratch state,
        # not on the drive's first SYNC (the types are those ``step`` passes)
        jit.first_call("emulator drive motion", lambda: K.step(self._par2, self._st2.copy(), 0, PP, 0, 0, 0.0, 0,
                                                               False, 0))

    # -- the rows, as attributes ----------------------------------------------------------------------
    P, S = "par", "st"
    dt = row_property(P, K.Q_DT, "the SYNC period (s)", float)
    kp = row_property(P, K.Q_KP, "the position loop's gain K_p (1/s, 0x2110)", float)
    ff = row_property(P, K.Q_FF, "the position loop's velocity feedforward (0x2111)", float)
    target_position = row_property(P, K.Q_TARGET_POSITION, "0x607A", int)
    profile_velocity = row_property(P, K.Q_PROFILE_VELOCITY, "0x6081 (inc/s)", int)
    max_profile_velocity = row_property(P, K.Q_MAX_PROFILE_VELOCITY, "0x607F (inc/s)", int)
    profile_acceleration = row_property(P, K.Q_PROFILE_ACCELERATION, "0x6083 (inc/s^2)", int)
    profile_deceleration = row_property(P, K.Q_PROFILE_DECELERATION, "0x6084 (inc/s^2)", int)
    software_min = row_property(P, K.Q_SOFTWARE_MIN, "0x607D:1", int)
    software_max = row_property(P, K.Q_SOFTWARE_MAX, "0x607D:2", int)
    following_window = row_property(P, K.Q_FOLLOWING_WINDOW, "0x6065 (inc)", int)
    following_cycles = row_property(P, K.Q_FOLLOWING_CYCLES, "0x6066 in SYNC periods", int)
    position_window = row_property(P, K.Q_POSITION_WINDOW, "0x6067 (inc)", int)
    position_cycles = row_property(P, K.Q_POSITION_CYCLES, "0x6068 in SYNC periods", int)
    velocity_window = row_property(P, K.Q_VELOCITY_WINDOW, "0x606D (inc/s)", int)
    velocity_cycles = row_property(P, K.Q_VELOCITY_CYCLES, "0x606E in SYNC periods", int)
    velocity_threshold = row_property(P, K.Q_VELOCITY_THRESHOLD, "0x606F (inc/s)", int)
    threshold_cycles = row_property(P, K.Q_THRESHOLD_CYCLES, "0x6070 in SYNC periods", int)
    homing_switch_speed = row_property(P, K.Q_HOMING_SWITCH_SPEED, "0x6099:1 (inc/s)", int)
    homing_zero_speed = row_property(P, K.Q_HOMING_ZERO_SPEED, "0x6099:2 (inc/s)", int)
    homing_acceleration = row_property(P, K.Q_HOMING_ACCELERATION, "0x609A (inc/s^2)", int)
    home_offset = row_property(P, K.Q_HOME_OFFSET, "0x607C (inc)", int)
    velocity_offset = row_property(P, K.Q_VELOCITY_OFFSET, "0x60B1 (inc/s)", int)
    ip_record = row_property(P, K.Q_IP_RECORD, "0x60C1:1 (inc)", int)
    ip_cycles = row_property(P, K.Q_IP_CYCLES, "0x60C2 in SYNC periods", int)
    pv_target = row_property(P, K.Q_PV_TARGET, "0x60FF (inc/s)", int)
    p_demand = row_property(S, K.S_P_DEMAND, "the position demand (counts)", float)
    v_demand = row_property(S, K.S_V_DEMAND, "its velocity (inc/s)", float)
    command = row_property(S, K.S_COMMAND, "the velocity demand to the velocity loop (inc/s, 0x606B)", float)
    pv_goal = row_property(S, K.S_PV_GOAL, "PV: the ramp's goal (the target, clipped; 0 when halted)", float)
    clipped = row_property(S, K.S_CLIPPED, "a set-point was clipped when it arrived (bit 11 at the next SYNC)", bool)
    active = row_property(S, K.S_ACTIVE, "PP: a set-point is being moved to", bool)
    target_raw = row_property(S, K.S_TARGET_RAW, "PP: its target (counts)", float)
    last_target_user = row_property(S, K.S_LAST_TARGET_USER, "PP: the last target, in user units", int)
    acknowledge = row_property(S, K.S_ACKNOWLEDGE, "PP: statusword bit 12", bool)
    limited = row_property(S, K.S_LIMITED, "a set-point clipped this SYNC (statusword bit 11)", bool)
    in_window = row_property(S, K.S_IN_WINDOW, "samples in a row inside the window of the mode's 'reached'", int)
    zero_samples = row_property(S, K.S_ZERO_SAMPLES, "PV: samples in a row within 0x606F", int)
    following_samples = row_property(S, K.S_FOLLOWING_SAMPLES, "samples in a row beyond 0x6065", int)
    following_error_flag = row_property(S, K.S_FOLLOWING_ERROR_FLAG, "statusword bit 13", bool)
    following_fault = row_property(S, K.S_FOLLOWING_FAULT, "raised once: the node faults (EMCY 0x8611)", bool)
    ip_start = row_property(S, K.S_IP_START, "IP: the segment's start (counts)", float)
    ip_end = row_property(S, K.S_IP_END, "IP: the segment's end (counts)", float)
    ip_step = row_property(S, K.S_IP_STEP, "IP: SYNCs into the segment", int)
    ip_on = row_property(S, K.S_IP_ON, "IP: interpolation enabled (bit 4)", bool)
    csp_last = row_property(S, K.S_CSP_LAST, "CSP: the last target (counts)", float)
    homing_latch = row_property(S, K.S_HOMING_LATCH, "the home found (encoder counts)", int)
    homed = row_property(S, K.S_HOMED, "home found since power-on", bool)
    home_shift = row_property(S, K.S_HOME_SHIFT, "user position = encoder count + home_shift", int)
    del P, S

    @property
    def homing_method(self) -> int:
        """0x6098."""
        return int(self.par[K.Q_HOMING_METHOD])

    @homing_method.setter
    def homing_method(self, method: int) -> None:
        self.par[K.Q_HOMING_METHOD] = method
        self.par[K.Q_SEARCHED_LIMITS] = homing.searched_limits(method)

    @property
    def homing_status(self) -> HomingStatus:
        """Statusword bits 13, 12, 10 in homing mode."""
        return K.HOMING_STATUSES[int(self.st[K.S_HOMING_STATUS])]

    @homing_status.setter
    def homing_status(self, status: HomingStatus) -> None:
        self.st[K.S_HOMING_STATUS] = K.HOMING_CODES[status]

    @property
    def pending(self) -> float | None:
        """PP: a buffered set-point (single set-point mode), in counts, or None."""
        return float(self.st[K.S_PENDING]) if self.st[K.S_HAS_PENDING] else None

    @pending.setter
    def pending(self, raw: float | None) -> None:
        self.st[K.S_HAS_PENDING] = raw is not None
        self.st[K.S_PENDING] = 0.0 if raw is None else raw

    def power_on(self) -> None:
        """Boot or NMT reset: not homed, positions are encoder counts again."""
        self.homed = False
        self.home_shift = 0
        self.reset(0, 0.0)

    def cycles(self, ms: int) -> int:
        """A time object (ms) in SYNC periods, at least 1."""
        return max(1, math.ceil(ms * 1e-3 / self.dt - 1e-9))

    # -- state ------------------------------------------------------------------------------------
    def reset(self, count: int, velocity_inc_s: float) -> None:
        """The demand takes over where the axis is (enable, mode change, quick stop left)."""
        homed, shift = self.st[K.S_HOMED], self.st[K.S_HOME_SHIFT]
        self.st[:] = 0.0                    # no set-point, no window counted, no fault, no homing phase
        self.st[K.S_HOMED], self.st[K.S_HOME_SHIFT] = homed, shift
        self.p_demand = self.target_raw = self.ip_start = self.ip_end = self.csp_last = float(count)
        self.v_demand = velocity_inc_s
        self.last_target_user = count + self.home_shift
        self.homing_status = HomingStatus.COMPLETED if self.homed else HomingStatus.INTERRUPTED

    def hold(self, count: int) -> None:
        """Stopped against a limit switch: the demand stays where the axis is (the set-points stay)."""
        self.p_demand, self.v_demand = float(count), 0.0
        self.csp_last = self.ip_start = self.ip_end = float(count)
        self.active = False

    def following_error(self, count: int) -> int:
        """Following error actual value 0x60F4: demand minus the encoder ``count``, in inc."""
        return int(round(self.p_demand - count))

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
        encoder ``count`` of the last SYNC and the actual velocity (``drive_motion_kernel.step``).
        The types are those given (ints, a float): they are not converted here, and others would make
        numba compile the kernel again, on this SYNC."""
        inputs = self.inputs
        return float(K.step(self._par2, self._st2, 0, mode, control, count, velocity_inc_s,
                            inputs.inputs, inputs.index_seen, inputs.latched_count))

    def _new_set_point(self, control: int) -> None:
        """PP: take 0x607A (relative to the last target with bit 6), clipped to 0x607D; with bit 5, or
        when no move is in progress, at once, else after the move in progress (one is buffered)."""
        user = self.target_position + (self.last_target_user if control & CW_RELATIVE else 0)
        if user < INT32_MIN or user > INT32_MAX:
            user = INT32_MIN if user < 0 else INT32_MAX
        self.limited = False
        user = int(K.clip_user(self._par2, self._st2, 0, float(user)))
        self.clipped = self.limited
        self.last_target_user = user
        raw = float(user - self.home_shift)
        if not self.active or control & CW_CHANGE_SET_IMMEDIATELY:
            self.target_raw, self.active, self.pending = raw, True, None
        else:
            self.pending = raw
        self.acknowledge = True
        self.in_window = 0

    def _start_homing(self, count: int) -> None:
        method = self.homing_method
        self.homed = False
        if method not in homing.METHODS:
            self.homing_status = HomingStatus.ERROR_AT_REST if self.v_demand == 0.0 else HomingStatus.ERROR_MOVING
            return
        phases = homing.phases(method, self.inputs.inputs)
        K.set_phases(self.st, [(direction, speed, *event.value) for direction, speed, event in phases])
        self.homing_status = HomingStatus.IN_PROGRESS
        if not phases:
            K.home_found(self._par2, self._st2, 0, float(count))

    # -- statusword bits 10-13 ------------------------------------------------------------------------
    def status_bits(self, mode: int, control: int) -> int:
        """The statusword's mode-specific bits (10-13) for ``mode`` and ``control``word."""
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
