"""Jog moves: one axis by a distance, to a position, or at a velocity for a time, the others at rest.

A jog is a ``Trajectory`` like any other (the scheduler, the soft limits and the logs treat it so):
a rest-to-rest move of one axis with the raised-cosine ramps of ``ramp_profile`` (continuous
acceleration, peak at the axis's ``max_acceleration_mm_s2``), at the jog feed (default a tenth of
the axis's velocity limit), then 0.3 s at rest. ``--to`` is a position in machine coordinates: the
trajectory is planned from the positions the axes report (``start_mm``) and marked ``absolute``, so
the scheduler refuses it if the axes stand elsewhere when it starts (it never shifts it). Pure.
"""

from __future__ import annotations

import math

import numpy as np

from driver.motion.paths import Line
from driver.motion.trajectory import Trajectory, ramp_profile
from machine.errors import MotionCardError
from machine.model import Machine

JOG_FEED_FRACTION = 0.1          # default jog feed: this fraction of the axis's velocity limit
SETTLE_S = 0.3


def jog_trajectory(machine: Machine, axis: str, start_mm, *, by_mm: float | None = None, to_mm: float | None = None,
                   velocity_mm_min: float | None = None, seconds: float | None = None,
                   feed_mm_min: float | None = None) -> Trajectory:
    """The jog of ``axis`` from ``start_mm`` (every axis, mm): exactly one of ``by_mm`` (relative),
    ``to_mm`` (absolute, machine coordinates) or ``velocity_mm_min`` with ``seconds`` (that long at
    that velocity, sign = direction, plus the ramps). ``feed_mm_min`` is the jog speed of ``by`` and
    ``to`` (default ``JOG_FEED_FRACTION`` of the limit). Errors name the bad value and its range."""
    names = machine.axis_names
    if axis not in names:
        raise MotionCardError(f"axis {axis!r}: the machine has {', '.join(names)}")
    i = names.index(axis)
    spec = machine.axes[i]
    start = np.asarray(start_mm, float)
    if start.shape != (len(names),):
        raise MotionCardError(f"start position {start.tolist()}: one value per axis ({len(names)})")
    vmax, amax = spec.limits.max_velocity_mm_s, spec.limits.max_acceleration_mm_s2
    given = [k for k, v in (("--by", by_mm), ("--to", to_mm), ("--velocity", velocity_mm_min)) if v is not None]
    if len(given) != 1:
        raise MotionCardError(f"a jog needs exactly one of --by, --to, --velocity (given: {', '.join(given) or 'none'})")
    if velocity_mm_min is not None:
        v = abs(velocity_mm_min) / 60.0
        if not 0 < v <= vmax:
            raise MotionCardError(f"--velocity {velocity_mm_min:g} mm/min: |velocity| must be in (0, {vmax * 60:g}] "
                                  f"mm/min (axis {axis}'s limit)")
        if seconds is None or not 0 < seconds <= 3600:
            raise MotionCardError(f"--seconds {seconds}: a velocity jog needs a duration in (0, 3600] s")
        if feed_mm_min is not None:
            raise MotionCardError("--feed is the speed of --by and --to; a velocity jog has --velocity")
        distance = math.copysign(v * (seconds + math.pi * v / (2 * amax)), velocity_mm_min)
        what = f"at {velocity_mm_min:g} mm/min for {seconds:g} s"
    else:
        if seconds is not None:
            raise MotionCardError("--seconds goes with --velocity")
        feed = feed_mm_min if feed_mm_min is not None else JOG_FEED_FRACTION * vmax * 60.0
        if not 0 < feed / 60.0 <= vmax:
            raise MotionCardError(f"--feed {feed:g} mm/min: must be in (0, {vmax * 60:g}] mm/min (axis {axis}'s limit)")
        v = feed / 60.0
        distance = by_mm if by_mm is not None else to_mm - start[i]
        if not math.isfinite(distance):
            raise MotionCardError(f"jog distance {distance!r}: must be finite")
        what = (f"by {by_mm:+g} mm" if by_mm is not None else f"to {to_mm:g} mm") + f" at {feed:g} mm/min"
    end = start.copy()
    end[i] += distance
    return linear_move(machine, start, end, v * 60.0, f"jog {axis} {what}", absolute=to_mm is not None,
                       params={"kind": "jog", "axis": axis, "distance_mm": float(distance)})


def linear_move(machine: Machine, start_mm, end_mm, feed_mm_min: float, description: str, *, absolute: bool = True,
                params: dict | None = None) -> Trajectory:
    """A straight rest-to-rest move of every axis from ``start_mm`` to ``end_mm`` (mm) at path speed
    ``feed_mm_min`` (capped so that no axis exceeds its velocity limit), its ramps at the smallest
    acceleration limit of the axes that move, then ``SETTLE_S`` at rest. ``absolute``: planned in
    machine coordinates (the scheduler refuses it if the axes stand elsewhere)."""
    start, end = np.asarray(start_mm, float), np.asarray(end_mm, float)
    delta = end - start
    length = float(np.linalg.norm(delta))
    moving = [k for k in range(len(delta)) if delta[k] != 0.0]
    v = feed_mm_min / 60.0
    amax = min((machine.axes[k].limits.max_acceleration_mm_s2 for k in moving), default=1.0)
    for k in moving:                                  # the path speed at which axis k is at its limit
        v = min(v, machine.axes[k].limits.max_velocity_mm_s * length / abs(delta[k]))
        amax = min(amax, machine.axes[k].limits.max_acceleration_mm_s2 * length / abs(delta[k]))
    s, _ = ramp_profile(length, v, amax, machine.period_s, hold_s=SETTLE_S)
    ref = start + np.outer(s / length if length > 0 else np.zeros_like(s), delta)
    xy = tuple(float(c) for c in start[:2])
    to = tuple(float(c) for c in end[:2])
    return Trajectory(machine.period_s, ref, np.ones(s.size, bool), (Line(xy, to),), np.zeros(s.size, dtype=int),
                      None, description, {"kind": "move", **(params or {}), "absolute": absolute,
                                          "start_mm": start.tolist(), "end_mm": end.tolist()})
