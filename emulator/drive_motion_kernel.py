"""The per-SYNC motion law of the emulated CiA 402 drive, written once and compiled (``design.jit``).

``step`` is one SYNC of ``emulator.drive_motion``'s law (its module docstring says what each mode
does): the mode's trajectory (the ramps of ``emulator.ramps``, the homing searches, IP's linear
interpolation, CSP's targets), the drive's position loop (velocity demand = ff v_d + K_p (p_d -
p_actual)) and the windows that set the statusword's bits. What happens only when a controlword or
an SDO write arrives (PP's new set-point, homing's start, a reset) stays in ``DriveMotion``, which
writes the same arrays.

Lane ``j``'s parameters (what the master writes: 0x607A, 0x6081, ...; drive units, integers held
as exact floats) are row j of ``par`` (Q_*), its state row j of ``st`` (S_*): booleans as 0.0 / 1.0,
the homing status as its code (``HOMING_CODES``), the homing method's search phases as four numbers
each (direction, speed sub-index of 0x6099, the event's 0x60FD bit or 0 for the index pulse, the
level it ends at) from ``S_PHASES``. The kernels allocate nothing and raise nothing: a fault is a
flag (``S_FOLLOWING_FAULT``) the node turns into its state.
"""

from __future__ import annotations

from design.jit import kernel
from driver.protocol.cia402 import (
    CW_HALT,
    CW_NEW_SET_POINT,
    DI_NEGATIVE_LIMIT,
    DI_POSITIVE_LIMIT,
    Mode,
)
from driver.protocol.homing import SWITCH, HomingStatus
from .ramps import ramp_velocity, step_position

PP, PV, HM, IP, CSP = (int(Mode.PROFILE_POSITION), int(Mode.PROFILE_VELOCITY), int(Mode.HOMING),
                       int(Mode.INTERPOLATED_POSITION), int(Mode.CYCLIC_SYNCHRONOUS_POSITION))
WINDOW_OFF = 4294967295.0                # 0x6065 = 0xFFFFFFFF: following error monitoring off
LIMITS = DI_NEGATIVE_LIMIT | DI_POSITIVE_LIMIT

# -- par: what the master writes (drive units) and the loop's constants ----------------------------------
(Q_DT, Q_KP, Q_FF, Q_TARGET_POSITION, Q_PROFILE_VELOCITY, Q_MAX_PROFILE_VELOCITY, Q_PROFILE_ACCELERATION,
 Q_PROFILE_DECELERATION, Q_SOFTWARE_MIN, Q_SOFTWARE_MAX, Q_FOLLOWING_WINDOW, Q_FOLLOWING_CYCLES,
 Q_POSITION_WINDOW, Q_POSITION_CYCLES, Q_VELOCITY_WINDOW, Q_VELOCITY_CYCLES, Q_VELOCITY_THRESHOLD,
 Q_THRESHOLD_CYCLES, Q_HOMING_METHOD, Q_HOMING_SWITCH_SPEED, Q_HOMING_ZERO_SPEED, Q_HOMING_ACCELERATION,
 Q_HOME_OFFSET, Q_VELOCITY_OFFSET, Q_IP_RECORD, Q_IP_CYCLES, Q_PV_TARGET, Q_SEARCHED_LIMITS) = range(28)
N_PAR = 28

# -- st: the drive's motion state ---------------------------------------------------------------------------
(S_P_DEMAND, S_V_DEMAND, S_COMMAND, S_PV_GOAL, S_CLIPPED, S_ACTIVE, S_TARGET_RAW, S_LAST_TARGET_USER,
 S_PENDING, S_HAS_PENDING, S_ACKNOWLEDGE, S_LIMITED, S_IN_WINDOW, S_ZERO_SAMPLES, S_FOLLOWING_SAMPLES,
 S_FOLLOWING_ERROR_FLAG, S_FOLLOWING_FAULT, S_IP_START, S_IP_END, S_IP_STEP, S_IP_ON, S_CSP_LAST,
 S_HOMING_STATUS, S_HOMING_LATCH, S_HOMED, S_HOME_SHIFT, S_N_PHASES, S_PHASE_AT) = range(28)
S_PHASES = 28                            # phase k: direction, speed, bit, level at S_PHASES + 4 k
MAX_PHASES = 4                           # the longest method: three edge phases and the index
N_ST = S_PHASES + 4 * MAX_PHASES

# the homing status as the kernels hold it
HOMING_STATUSES = tuple(HomingStatus)
HOMING_CODES = {s: float(k) for k, s in enumerate(HOMING_STATUSES)}
H_IN_PROGRESS, H_INTERRUPTED, H_ATTAINED, H_COMPLETED, H_ERROR_MOVING, H_ERROR_AT_REST = (
    HOMING_CODES[s] for s in (HomingStatus.IN_PROGRESS, HomingStatus.INTERRUPTED, HomingStatus.ATTAINED,
                              HomingStatus.COMPLETED, HomingStatus.ERROR_MOVING, HomingStatus.ERROR_AT_REST))


def set_phases(st_row, phases) -> None:
    """Put a homing method's search ``phases`` into a drive's state row ``st_row`` and start at the
    first: each phase is (direction +1/-1, speed code, the 0x60FD bit that ends it or 0 for the
    index pulse, the level it ends at). Not a kernel: it runs when homing starts, not per SYNC."""
    if len(phases) > MAX_PHASES:
        raise ValueError(f"{len(phases)} homing phases: the state row holds at most {MAX_PHASES}")
    for k, phase in enumerate(phases):
        st_row[S_PHASES + 4 * k:S_PHASES + 4 * k + 4] = phase
    st_row[S_N_PHASES] = len(phases)
    st_row[S_PHASE_AT] = 0


@kernel
def clip_user(par, st, j, user):
    """A user position (0x607A, 0x60C1) within the software limits 0x607D; clipping sets 'limited'."""
    if user < par[j, Q_SOFTWARE_MIN]:
        st[j, S_LIMITED] = 1.0
        return par[j, Q_SOFTWARE_MIN]
    if user > par[j, Q_SOFTWARE_MAX]:
        st[j, S_LIMITED] = 1.0
        return par[j, Q_SOFTWARE_MAX]
    return user


@kernel
def home_found(par, st, j, home_count):
    """Home is ``home_count`` (encoder counts): from now on it reads as the home offset 0x607C."""
    st[j, S_HOMING_LATCH] = home_count
    st[j, S_HOME_SHIFT] = par[j, Q_HOME_OFFSET] - home_count
    st[j, S_HOMED] = 1.0
    st[j, S_HOMING_STATUS] = H_ATTAINED


@kernel
def _loop(par, st, j, count, v_ff):
    """The drive's position loop: velocity demand (inc/s) = v_ff + K_p (p_demand - count)."""
    return v_ff + par[j, Q_KP] * (st[j, S_P_DEMAND] - count)


@kernel
def _brake_or_ramp(par, st, j, goal, acc, dec):
    """Ramp the velocity demand toward ``goal`` and integrate it (trapezoidally) into the position
    demand: the new velocity demand."""
    v = st[j, S_V_DEMAND]
    nv = ramp_velocity(v, goal, acc, dec, par[j, Q_DT])
    st[j, S_P_DEMAND] += 0.5 * (v + nv) * par[j, Q_DT]
    st[j, S_V_DEMAND] = nv
    return nv


@kernel
def _csp(par, st, j, count, halt):
    if halt:
        st[j, S_V_DEMAND] = 0.0
        return _loop(par, st, j, count, 0.0)
    target = clip_user(par, st, j, par[j, Q_TARGET_POSITION]) - st[j, S_HOME_SHIFT]
    v = (target - st[j, S_CSP_LAST]) / par[j, Q_DT]
    st[j, S_CSP_LAST] = target
    st[j, S_P_DEMAND] = target
    st[j, S_V_DEMAND] = v + par[j, Q_VELOCITY_OFFSET]
    return _loop(par, st, j, count, par[j, Q_FF] * v + par[j, Q_VELOCITY_OFFSET])


@kernel
def _speed(par, st, j):
    """PP's speed: the profile velocity 0x6081, at most 0x607F (clipping sets 'limited')."""
    top = par[j, Q_MAX_PROFILE_VELOCITY]
    if par[j, Q_PROFILE_VELOCITY] > top:
        st[j, S_LIMITED] = 1.0
        return top
    return par[j, Q_PROFILE_VELOCITY]


@kernel
def _pp(par, st, j, control, halt, count):
    if halt:
        _brake_or_ramp(par, st, j, 0.0, par[j, Q_PROFILE_ACCELERATION], par[j, Q_PROFILE_DECELERATION])
    elif st[j, S_ACTIVE] != 0.0:
        p, v, arrived = step_position(st[j, S_P_DEMAND], st[j, S_V_DEMAND], st[j, S_TARGET_RAW], _speed(par, st, j),
                                      par[j, Q_PROFILE_ACCELERATION], par[j, Q_PROFILE_DECELERATION], par[j, Q_DT])
        st[j, S_P_DEMAND] = p
        st[j, S_V_DEMAND] = v
        if arrived:
            st[j, S_ACTIVE] = 0.0
            if st[j, S_HAS_PENDING] != 0.0:              # the buffered set-point follows
                st[j, S_TARGET_RAW] = st[j, S_PENDING]
                st[j, S_ACTIVE] = 1.0
                st[j, S_HAS_PENDING] = 0.0
                if not control & CW_NEW_SET_POINT:
                    st[j, S_ACKNOWLEDGE] = 0.0           # the buffer is free again
    else:
        st[j, S_V_DEMAND] = 0.0
    return _loop(par, st, j, count, par[j, Q_FF] * st[j, S_V_DEMAND])


@kernel
def _pv(par, st, j, halt, count):
    target = 0.0 if halt else par[j, Q_PV_TARGET]
    top = par[j, Q_MAX_PROFILE_VELOCITY]
    if target > top or target < -top:
        target = top if target > 0 else -top
        st[j, S_LIMITED] = 1.0
    nv = _brake_or_ramp(par, st, j, target, par[j, Q_PROFILE_ACCELERATION], par[j, Q_PROFILE_DECELERATION])
    st[j, S_PV_GOAL] = target
    return _loop(par, st, j, count, par[j, Q_FF] * nv)


@kernel
def _ip(par, st, j, control, halt, count):
    enabled = (control & CW_NEW_SET_POINT) != 0 and not halt
    if enabled and st[j, S_IP_ON] == 0.0:
        st[j, S_IP_START] = st[j, S_P_DEMAND]
        st[j, S_IP_END] = st[j, S_P_DEMAND]
        st[j, S_IP_STEP] = 0.0
    st[j, S_IP_ON] = 1.0 if enabled else 0.0
    if not enabled:                                   # bit 4 off: hold the demand; halt: brake to rest
        nv = 0.0
        if halt:
            nv = _brake_or_ramp(par, st, j, 0.0, par[j, Q_PROFILE_ACCELERATION], par[j, Q_PROFILE_DECELERATION])
        st[j, S_V_DEMAND] = nv
        return _loop(par, st, j, count, par[j, Q_FF] * nv)
    n = par[j, Q_IP_CYCLES]
    if st[j, S_IP_STEP] == 0.0:
        st[j, S_IP_START] = st[j, S_IP_END]
        st[j, S_IP_END] = clip_user(par, st, j, par[j, Q_IP_RECORD]) - st[j, S_HOME_SHIFT]
    st[j, S_IP_STEP] += 1.0
    start, end, k = st[j, S_IP_START], st[j, S_IP_END], st[j, S_IP_STEP]
    st[j, S_P_DEMAND] = start + (end - start) * k / n
    st[j, S_V_DEMAND] = (end - start) / (n * par[j, Q_DT])
    if k >= n:
        st[j, S_IP_STEP] = 0.0
    return _loop(par, st, j, count, par[j, Q_FF] * st[j, S_V_DEMAND])


@kernel
def _event_happened(bit, level, inputs, index_seen):
    """A phase's end: the 0x60FD ``bit`` at ``level``, or (bit 0) an index pulse passed."""
    if bit == 0:
        return index_seen
    return ((inputs & bit) != 0) == (level != 0)


@kernel
def _homing(par, st, j, halt, count, inputs, index_seen, latched_count):
    if halt and st[j, S_HOMING_STATUS] == H_IN_PROGRESS:
        st[j, S_HOMING_STATUS] = H_INTERRUPTED
    goal = 0.0
    if st[j, S_HOMING_STATUS] == H_IN_PROGRESS:
        o = S_PHASES + 4 * int(st[j, S_PHASE_AT])
        direction, speed, bit, level = st[j, o], st[j, o + 1], int(st[j, o + 2]), st[j, o + 3]
        goal = direction * (par[j, Q_HOMING_SWITCH_SPEED] if speed == SWITCH else par[j, Q_HOMING_ZERO_SPEED])
        unexpected = inputs & LIMITS & ~int(par[j, Q_SEARCHED_LIMITS])
        leaving_limit = level == 0.0 and (bit & LIMITS) != 0
        if unexpected and not leaving_limit:
            st[j, S_HOMING_STATUS] = H_ERROR_MOVING
            goal = 0.0
        elif st[j, S_V_DEMAND] * direction > 0.0 and _event_happened(bit, level, inputs, index_seen):
            st[j, S_PHASE_AT] += 1.0
            if st[j, S_PHASE_AT] >= st[j, S_N_PHASES]:
                home_found(par, st, j, float(latched_count) if bit == 0 else count)
                goal = 0.0
    acc = par[j, Q_HOMING_ACCELERATION]
    nv = _brake_or_ramp(par, st, j, goal, acc, acc)
    if nv == 0.0:
        if st[j, S_HOMING_STATUS] == H_ATTAINED:
            st[j, S_HOMING_STATUS] = H_COMPLETED
        elif st[j, S_HOMING_STATUS] == H_ERROR_MOVING:
            st[j, S_HOMING_STATUS] = H_ERROR_AT_REST
    return _loop(par, st, j, count, par[j, Q_FF] * nv)


@kernel
def _monitor_following(par, st, j, count):
    window = par[j, Q_FOLLOWING_WINDOW]
    if window == WINDOW_OFF:
        return
    if abs(st[j, S_P_DEMAND] - count) > window:
        st[j, S_FOLLOWING_SAMPLES] += 1.0
        if st[j, S_FOLLOWING_SAMPLES] > par[j, Q_FOLLOWING_CYCLES] and st[j, S_FOLLOWING_ERROR_FLAG] == 0.0:
            st[j, S_FOLLOWING_ERROR_FLAG] = 1.0
            st[j, S_FOLLOWING_FAULT] = 1.0
    else:
        st[j, S_FOLLOWING_SAMPLES] = 0.0


@kernel
def _count_in(st, j, at, inside):
    """Samples in a row that a condition held (0 when it does not)."""
    st[j, at] = st[j, at] + 1.0 if inside else 0.0


@kernel
def step(par, st, j, mode, control, count, velocity_inc_s, inputs, index_seen, latched_count):
    """One SYNC of lane ``j`` in ``mode`` with ``control`` (0x6040), the encoder ``count`` of the last
    SYNC, the actual velocity (inc/s), the switches ``inputs`` (0x60FD bits), whether an index pulse
    passed and the count it latched: the velocity demand (inc/s) to the velocity loop."""
    count = float(count)
    st[j, S_LIMITED] = st[j, S_CLIPPED]
    st[j, S_CLIPPED] = 0.0
    halt = (control & CW_HALT) != 0
    if mode == CSP:
        cmd = _csp(par, st, j, count, halt)
    elif mode == PP:
        cmd = _pp(par, st, j, control, halt, count)
    elif mode == PV:
        cmd = _pv(par, st, j, halt, count)
    elif mode == HM:
        cmd = _homing(par, st, j, halt, count, inputs, index_seen, latched_count)
    elif mode == IP:
        cmd = _ip(par, st, j, control, halt, count)
    else:
        st[j, S_P_DEMAND] = count
        st[j, S_V_DEMAND] = 0.0
        cmd = 0.0
    if mode == PP or mode == HM or mode == IP or mode == CSP:
        _monitor_following(par, st, j, count)
        if mode == PP:                                # target reached: within 0x6067 of the target
            _count_in(st, j, S_IN_WINDOW, abs(st[j, S_TARGET_RAW] - count) <= par[j, Q_POSITION_WINDOW])
    else:
        _count_in(st, j, S_IN_WINDOW, abs(st[j, S_PV_GOAL] - velocity_inc_s) <= par[j, Q_VELOCITY_WINDOW])
        _count_in(st, j, S_ZERO_SAMPLES, abs(velocity_inc_s) <= par[j, Q_VELOCITY_THRESHOLD])
    st[j, S_COMMAND] = cmd
    return cmd
