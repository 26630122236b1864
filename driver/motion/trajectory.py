"""Reference trajectories sampled at the control period: circular tests and planned segment paths.

A ``Trajectory`` is the reference position of every axis at every tick (``ref_mm``, shape
(ticks, axes)), the mask of ticks that count in the metrics, and the nominal path for the contour
error. The reference is precomputed, so the feedforward's preview is a lookup.

Feed profiles use raised-cosine velocity ramps: v(t) = V (1 - cos(pi t / t_a)) / 2, whose peak
acceleration pi V / (2 t_a) is held to the axes' acceleration limit and whose acceleration is
continuous, so the feedforward sees no acceleration steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Sequence

import numpy as np

from driver.motion.paths import Arc, Circle, Segment
from machine.errors import MotionCardError
from machine.model import Machine


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A run's reference, one sample per tick and axis, with the nominal path the errors are measured
    against.
    """
    dt_s: float
    ref_mm: np.ndarray                 # (ticks, axes)
    measured: np.ndarray               # (ticks,) bool: ticks that count in the metrics
    segments: tuple[Segment, ...]      # the nominal path (first two axes)
    segment_index: np.ndarray          # (ticks,) segment the reference is on
    circle: Circle | None = None       # set for circular tests
    description: str = ""
    params: dict = field(default_factory=dict)
    lines: list[int] = field(default_factory=list)   # per segment, the source line it comes from (G-code)
    # True: the nominal path is the reference itself (a planned part program: its blends inside the
    # program's tolerance are the path), in every axis up to three; segments then index its moves
    path_is_reference: bool = False

    @property
    def ticks(self) -> int:
        """How many ticks the reference has."""
        return self.ref_mm.shape[0]

    @property
    def duration_s(self) -> float:
        """Its duration, s."""
        return self.ticks * self.dt_s

    def contour_error_mm(self, positions_mm: np.ndarray, ticks: np.ndarray | None = None) -> np.ndarray:
        """Distance from each position to the nominal path (signed, outside > 0, for a circle). Row i
        is the position at tick ``ticks[i]`` (default: row i is tick i, from the first tick on)."""
        if self.path_is_reference:
            return self._reference_distance(np.asarray(positions_mm, float), ticks)
        p = np.asarray(positions_mm, float)[:, :2]
        if self.circle is not None:
            return self.circle.signed_error(p)
        out = np.full(p.shape[0], np.inf)
        n = len(self.segments)
        index = self.segment_index[:p.shape[0]] if ticks is None else self.segment_index[np.asarray(ticks)]
        for offset in (-1, 0, 1):                      # the reference's segment and its neighbours
            idx = np.clip(index + offset, 0, n - 1)
            for j in np.unique(idx):
                sel = idx == j
                out[sel] = np.minimum(out[sel], self.segments[j].distance(p[sel]))
        return out


    @cached_property
    def _reference_chords(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference's polyline: chord starts (ticks - 1, axes <= 3), directions, squared lengths."""
        ref = self.ref_mm[:, :min(3, self.ref_mm.shape[1])]
        if ref.shape[0] < 2:
            ref = np.concatenate([ref, ref])
        a = ref[:-1]
        d = np.diff(ref, axis=0)
        l2 = np.einsum("ij,ij->i", d, d)
        return a, d, np.where(l2 > 0, l2, 1.0)

    def _reference_distance(self, positions_mm: np.ndarray, ticks: np.ndarray | None) -> np.ndarray:
        """Distance (unsigned) of each position to the reference's polyline within
        REFERENCE_WINDOW_TICKS of its tick (the reference is sampled finely: at 200 mm/s its chords
        are 0.2 mm and sag by nanometres on the arcs a mill cuts)."""
        a, d, l2 = self._reference_chords
        axes = a.shape[1]
        p = positions_mm[:, :axes]
        n = a.shape[0]
        k = np.arange(p.shape[0]) if ticks is None else np.asarray(ticks)
        k = np.clip(k, 0, n - 1)
        w = REFERENCE_WINDOW_TICKS
        if p.shape[0] <= 4:                                  # the writer's one tick at a time: slices, no gathers
            out = np.empty(p.shape[0])
            for i in range(p.shape[0]):
                lo, hi = max(int(k[i]) - w, 0), min(int(k[i]) + w, n)
                rel = p[i] - a[lo:hi]
                t = np.clip(np.einsum("ij,ij->i", rel, d[lo:hi]) / l2[lo:hi],
                            0.0, 1.0)
                out[i] = np.sqrt(np.min(np.einsum("ij,ij->i", rel - t[:, None] * d[lo:hi], rel - t[:, None] * d[lo:hi])))
            return out
        offsets = np.arange(-w, w)
        out = np.empty(p.shape[0])
        for start in range(0, p.shape[0], REFERENCE_CHUNK):     # (chunk, window) at a time: bounded memory
            sl = slice(start, start + REFERENCE_CHUNK)
            j = np.clip(k[sl, None] + offsets, 0, n - 1)
            rel = p[sl, None, :] - a[j]
            dj = d[j]
            t = np.clip(np.einsum("ijk,ijk->ij", rel, dj) / l2[j], 0.0, 1.0)
            gap = rel - t[..., None] * dj
            out[sl] = np.sqrt(np.einsum("ijk,ijk->ij", gap, gap).min(axis=1))
        return out


REFERENCE_WINDOW_TICKS = 60           # how far (ticks) the measured position may lag or lead the reference (a P loop of K_p = 72/s lags 14)
REFERENCE_CHUNK = 512                 # positions per vectorized step of that search


def ramp_profile(length_mm: float, feed_mm_s: float, accel_mm_s2: float, dt_s: float,
                 hold_s: float = 0.0) -> tuple[np.ndarray, float]:
    """Arc length s(t) (mm) at every tick of a rest-to-rest move: ramp up, cruise, ramp down.

    Returns (s, peak speed). The peak speed drops below ``feed_mm_s`` when the move is too short to
    reach it. ``hold_s`` appends that long at the end position (settling).
    """
    if length_mm <= 0:
        return np.zeros(max(1, int(round(hold_s / dt_s)))), 0.0
    v = feed_mm_s
    ramp_len = v * v * math.pi / (4 * accel_mm_s2)          # distance of one raised-cosine ramp
    if 2 * ramp_len > length_mm:
        v = math.sqrt(4 * accel_mm_s2 * (length_mm / 2) / math.pi)
        ramp_len = length_mm / 2
    t_a = math.pi * v / (2 * accel_mm_s2)
    t_c = (length_mm - 2 * ramp_len) / v
    total = 2 * t_a + t_c
    t = np.arange(int(math.ceil(total / dt_s)) + 1) * dt_s
    s = np.empty_like(t)
    up = t < t_a
    s[up] = v / 2 * (t[up] - t_a / math.pi * np.sin(math.pi * t[up] / t_a))
    cruise = (t >= t_a) & (t < t_a + t_c)
    s[cruise] = ramp_len + v * (t[cruise] - t_a)
    down = t >= t_a + t_c
    td = np.minimum(t[down] - t_a - t_c, t_a)
    s[down] = length_mm - ramp_len + v / 2 * (td + t_a / math.pi * np.sin(math.pi * td / t_a))
    s = np.minimum(s, length_mm)
    if hold_s > 0:
        s = np.concatenate([s, np.full(int(round(hold_s / dt_s)), length_mm)])
    return s, v


def _path_accel(machine: Machine) -> tuple[float, float]:
    """Conservative path limits: the smallest axis velocity and acceleration limit."""
    return (min(a.limits.max_velocity_mm_s for a in machine.axes),
            min(a.limits.max_acceleration_mm_s2 for a in machine.axes))


def circle_test(machine: Machine, radius_mm: float, feed_mm_min: float, direction: str = "ccw",
                start_angle_deg: float = 0.0, turns: float = 1.0, settle_s: float = 0.3) -> Trajectory:
    """A circular test: lead-in arc (ramp to feed, then ``settle_s`` at feed), ``turns`` measured
    turns, lead-out arc (ramp to rest), all on the one circle.

    The circle passes through the machine's start position (the origin), where the lead-in begins.
    """
    if len(machine.axes) < 2:
        raise MotionCardError("a circular test needs two axes")
    if not radius_mm > 0:
        raise MotionCardError(f"radius {radius_mm!r} mm: must be > 0")
    if not turns > 0:
        raise MotionCardError(f"turns {turns!r}: must be > 0")
    if direction not in ("ccw", "cw"):
        raise MotionCardError(f"direction {direction!r}: must be 'ccw' or 'cw'")
    vmax, amax = _path_accel(machine)
    v = feed_mm_min / 60.0
    if not 0 < v <= vmax:
        raise MotionCardError(f"feed {feed_mm_min:g} mm/min: must be in (0, {vmax * 60:g}] mm/min (axis limits)")
    if v * v / radius_mm > amax:
        raise MotionCardError(f"feed {feed_mm_min:g} mm/min on radius {radius_mm:g} mm needs centripetal "
                              f"acceleration {v * v / radius_mm:.0f} mm/s^2 > limit {amax:g} mm/s^2")
    sign = 1.0 if direction == "ccw" else -1.0
    ramp_len = v * v * math.pi / (4 * amax)
    lead_in = ramp_len + v * settle_s
    measured_len = 2 * math.pi * radius_mm * turns
    total = lead_in + measured_len + ramp_len
    s, peak = ramp_profile(total, v, amax, machine.period_s, hold_s=settle_s)
    theta_measure = math.radians(start_angle_deg)
    theta0 = theta_measure - sign * lead_in / radius_mm           # where the lead-in starts
    center = (-radius_mm * math.cos(theta0), -radius_mm * math.sin(theta0))
    arc = Arc(center, radius_mm, theta0, sign * total / radius_mm)
    xy = arc.point(s)
    ref = np.zeros((s.size, len(machine.axes)))
    ref[:, :2] = xy - arc.point(0.0)              # exactly the origin at the first tick
    measured = (s >= lead_in) & (s <= lead_in + measured_len)
    circle = Circle(center, radius_mm)
    return Trajectory(machine.period_s, ref, measured, (arc,), np.zeros(s.size, dtype=int), circle,
                      f"circle R {radius_mm:g} mm, {feed_mm_min:g} mm/min, {direction.upper()}, {turns:g} turn(s)",
                      {"kind": "circle", "radius_mm": radius_mm, "feed_mm_min": feed_mm_min, "direction": direction,
                       "start_angle_deg": start_angle_deg, "turns": turns, "center_mm": list(center),
                       "settle_s": settle_s})


def path_trajectory(machine: Machine, moves: Sequence[tuple[Segment, float]], description: str,
                    settle_s: float = 0.3, holds_s: Sequence[float] | None = None) -> Trajectory:
    """Rest-to-rest moves along segments, each at its feed (mm/s, capped by the axis limits).

    ``holds_s`` (len(moves) + 1 values, s): how long to stand before the first move and after each
    (G4 dwells); None: no holds."""
    if len(machine.axes) < 2:
        raise MotionCardError("path moves need two axes")
    if not moves:
        raise MotionCardError(f"{description}: no moves")
    vmax_axes = [a.limits.max_velocity_mm_s for a in machine.axes[:2]]
    amax = min(a.limits.max_acceleration_mm_s2 for a in machine.axes[:2])
    if holds_s is not None and len(holds_s) != len(moves) + 1:
        raise MotionCardError(f"{description}: {len(holds_s)} holds for {len(moves)} moves (need one more than moves)")
    pieces, seg_idx = [], []
    if holds_s is not None and holds_s[0] > 0:
        start = moves[0][0].point(np.zeros(1))
        pieces.append(np.tile(start, (int(round(holds_s[0] / machine.period_s)), 1)))
        seg_idx.append(np.zeros(pieces[-1].shape[0], dtype=int))
    for j, (seg, feed) in enumerate(moves):
        v = min(feed, _segment_speed_limit(seg, vmax_axes))
        if isinstance(seg, Arc):
            v = min(v, math.sqrt(amax * seg.radius))
        hold = 0.0 if holds_s is None else holds_s[j + 1]
        s, _ = ramp_profile(seg.length, v, amax, machine.period_s, hold_s=hold)
        pieces.append(seg.point(s))
        seg_idx.append(np.full(s.size, j))
    last = pieces[-1][-1]
    hold = int(round(settle_s / machine.period_s))
    xy = np.concatenate(pieces + [np.tile(last, (hold, 1))])
    idx = np.concatenate(seg_idx + [np.full(hold, len(moves) - 1)])
    ref = np.zeros((xy.shape[0], len(machine.axes)))
    ref[:, :2] = xy
    return Trajectory(machine.period_s, ref, np.ones(xy.shape[0], bool), tuple(m[0] for m in moves), idx,
                      None, description, {"kind": "path", "moves": len(moves)})


def _segment_speed_limit(seg: Segment, vmax_axes: list[float]) -> float:
    """Largest path speed that keeps every axis within its velocity limit on this segment."""
    if isinstance(seg, Arc):
        return min(vmax_axes)                     # every direction occurs on an arc
    dx = seg.end[0] - seg.start[0]
    dy = seg.end[1] - seg.start[1]
    L = math.hypot(dx, dy) or 1.0
    limits = [vm / (abs(c) / L) for vm, c in zip(vmax_axes, (dx, dy)) if c != 0]
    return min(limits) if limits else min(vmax_axes)
