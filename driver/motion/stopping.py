"""A controlled stop along the path: the rest of a reference slowed down to rest, within the axes'
acceleration limits.

A CNC controller that stops (a feed hold, an abort, a limit switch, an E-stop with a controlled stop
category) does not let each axis brake on its own: that would leave the programmed path (a circle's
axes stopped independently run off along the tangent). It slows the path down: the reference
follows the same points, at a rate that falls from 1 to 0. Here that is a time scaling of the
precomputed reference: the stop's reference at tick j is the original at the fractional tick

    u_j = k_s + sum_{i < j} lambda_i,     lambda(t) = (1 + cos(pi t / t_s)) / 2,   0 <= t <= t_s,

linearly interpolated between ticks. The raised cosine makes the rate's derivative continuous, so
the feedforward sees no step in acceleration. Each axis's acceleration is lambda^2 a_ref + lambda' v_ref:
``controlled_stop`` starts from the t_s at which the braking term alone meets the axes' limits and
lengthens it until the whole acceleration of every axis, as the sampled reference has it (second
differences), is within its limit. Past the end of the reference the stop rests at its last point.
Pure numerics; the scheduler calls it once, when the stop begins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from machine.errors import MotionCardError

MIN_STOP_S = 0.005              # the shortest ramp (an axis already at rest stops in a few ticks)
LENGTHEN = 1.25                 # each try lengthens the ramp by this factor ...
MAX_TRIES = 40                  # ... this many times at most (1.25^40 ~ 7500x the first guess)


@dataclass(frozen=True)
class StopPlan:
    """The reference of a controlled stop that begins at tick ``start_tick`` of the original."""
    start_tick: int                  # k_s: the first tick whose reference the stop replaces
    ref_mm: np.ndarray               # (ticks, axes): the stop's reference, ending at rest (with the hold)
    source_ticks: list[int]          # per stop tick: the nearest tick of the original (its path frame)
    ramp_s: float                    # t_s
    peak_accel_mm_s2: np.ndarray     # (axes,) largest |acceleration| of each axis during the stop


def controlled_stop(ref_mm: np.ndarray, start_tick: int, dt_s: float, max_accel_mm_s2, hold_ticks: int = 0) -> StopPlan:
    """The stop of ``ref_mm`` (ticks, axes; mm, sampled every ``dt_s``) from tick ``start_tick`` on,
    every axis within ``max_accel_mm_s2`` (one limit per axis, mm/s^2; module docstring), then
    ``hold_ticks`` at rest. Raises ``MotionCardError`` for a start outside the reference or a limit
    that is not > 0."""
    ref = np.asarray(ref_mm, float)
    n, n_axes = ref.shape
    if not 0 <= start_tick < n:
        raise MotionCardError(f"stop at tick {start_tick}: must be in [0, {n - 1}]")
    limits = np.asarray(max_accel_mm_s2, float)
    if limits.shape != (n_axes,) or not np.all(limits > 0):
        raise MotionCardError(f"acceleration limits {limits.tolist()}: one per axis ({n_axes}), each > 0 mm/s^2")
    k = start_tick
    before = ref[k - 1] if k > 0 else ref[k]
    velocity = (ref[k] - before) / dt_s
    braking_s = float(np.max(math.pi * np.abs(velocity) / (2.0 * limits)))
    ramp_s = max(MIN_STOP_S, braking_s)
    ticks = np.arange(n, dtype=float)
    for _ in range(MAX_TRIES):
        m = int(math.ceil(ramp_s / dt_s))
        rate = 0.5 * (1.0 + np.cos(math.pi * np.arange(m + 1) / m))          # lambda at t = 0, T, ..., t_s
        u = np.minimum(k + np.concatenate(([0.0], np.cumsum(rate[:-1]))), n - 1)
        stop = np.column_stack([np.interp(u, ticks, ref[:, i]) for i in range(n_axes)])
        path = np.vstack([before, stop, stop[-1:], stop[-1:]])             # where the axes come from, the stop, rest
        accel = np.abs(np.diff(path, 2, axis=0)) / (dt_s * dt_s)
        peak = accel.max(axis=0)
        if np.all(peak <= limits):
            held = np.vstack([stop, np.repeat(stop[-1:], hold_ticks, axis=0)])
            sources = np.concatenate([np.rint(u), np.full(hold_ticks, np.rint(u[-1]))]).astype(int).tolist()
            return StopPlan(k, held, sources, m * dt_s, peak)
        ramp_s *= LENGTHEN
    raise MotionCardError(f"no controlled stop from tick {k} within {limits.tolist()} mm/s^2 "
                          f"(the reference's own acceleration there exceeds the limits: {peak.tolist()})")
