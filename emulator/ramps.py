"""The drive's trajectory generator: the linear ramps of CiA 402's motion profile type 0.

Pure per-sample functions of floats, in drive units (increments, inc/s, inc/s^2) and the sample
time ``dt`` (s). No S-curve: 0x6086 offers the linear ramp only (a jerk limit is not emulated).

* ``ramp_velocity`` (profile velocity, homing searches, halts): the demand moves toward the target
  velocity by at most ``acc dt`` per sample while its magnitude grows, ``dec dt`` while it shrinks
  (a sign change passes zero at the deceleration first).
* ``step_position`` (profile position): a trapezoidal velocity profile computed on line, so a new
  target, a new speed or a halt can take over at any sample (change set immediately): the speed is
  the smallest of the profile velocity, the last speed plus ``acc dt`` and the braking curve
  sqrt(2 dec d) to the remaining distance d; moving away from the target it first brakes at ``dec``.
  The sample that would pass the target ends on it, at rest.

Both are kernels (``design.jit``): the drive's compiled motion law calls them, and so can Python.
"""

from __future__ import annotations

import math

from design.jit import kernel


@kernel
def ramp_velocity(v: float, target: float, acc: float, dec: float, dt: float) -> float:
    """The next velocity demand (module docstring)."""
    if v == target:
        return v
    if v > 0.0 and target < v:                       # slowing down, or on toward the other sign
        nxt = v - dec * dt
        if nxt <= target:
            return target
        return nxt if nxt > 0.0 else 0.0             # through zero: the next sample accelerates
    if v < 0.0 and target > v:
        nxt = v + dec * dt
        if nxt >= target:
            return target
        return nxt if nxt < 0.0 else 0.0
    if target > v:                                   # speeding up from rest or in the same sign
        nxt = v + acc * dt
        return target if nxt >= target else nxt
    nxt = v - acc * dt
    return target if nxt <= target else nxt


@kernel
def step_position(p: float, v: float, target: float, vmax: float, acc: float, dec: float,
                  dt: float) -> tuple[float, float, bool]:
    """One sample of the on-line trapezoid: (position demand, velocity demand, arrived)."""
    d = target - p
    if d == 0.0 and v == 0.0:
        return p, 0.0, True
    s = 1.0 if d > 0.0 else -1.0
    if v * s < 0.0:                                  # moving away from the target: brake first
        nv = v + s * dec * dt
        if nv * s > 0.0:
            nv = 0.0
        return p + 0.5 * (v + nv) * dt, nv, False
    dist = d * s
    speed = min(vmax, abs(v) + acc * dt, math.sqrt(2.0 * dec * dist))
    if abs(v) > vmax:                                # a lower profile velocity took over: brake to it
        speed = max(vmax, abs(v) - dec * dt)
    nv = s * speed
    np_ = p + 0.5 * (v + nv) * dt
    if (target - np_) * s <= 0.0:
        return target, 0.0, True
    return np_, nv, False
