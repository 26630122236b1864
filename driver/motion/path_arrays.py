"""A program's moves as arrays, for vectorized points, tangents and distances (the planner's geometry).

Every block, line or arc, is one form: p(f) = base + lin f + r(f) (cos th(f) e_a + sin th(f) e_b), with
f the fraction of the block in [0, 1], th(f) = th0 + sweep f and r(f) = r0 + (r1 - r0) f. A line has
r = 0 and lin = end - start; an arc (circle, helix or the small spiral of an end a little off its
circle) has base = its centre, lin = its rise along the plane's normal. A hold (a dwell or an exact
stop's pause) is a line of length 0. Distances to a block are exact for lines and planar arcs and an
upper bound for helices and spirals (the point on the block at the query's angle), so a deviation
check on them is on the safe side. Pure numerics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from driver.motion.moves import ArcMove, LinearMove, Vec3

_UNIT = np.eye(3)


@dataclass(frozen=True)
class PathArrays:
    """A program's moves as arrays (one row per move), for the planner's vectorised geometry."""
    is_arc: np.ndarray      # (n,) bool
    base: np.ndarray        # (n, 3)
    lin: np.ndarray         # (n, 3)
    ea: np.ndarray          # (n, 3) the plane's first axis (arcs)
    eb: np.ndarray          # (n, 3) its second axis
    r0: np.ndarray          # (n,)
    r1: np.ndarray
    th0: np.ndarray
    sweep: np.ndarray
    length: np.ndarray      # (n,) mm

    @property
    def n(self) -> int:
        """How many moves."""
        return self.length.size

    def point(self, block: np.ndarray, frac: np.ndarray) -> np.ndarray:
        """Points (m, 3) at ``frac`` of ``block`` (both (m,))."""
        f = frac[:, None]
        th = self.th0[block] + self.sweep[block] * frac
        r = (self.r0[block] + (self.r1[block] - self.r0[block]) * frac)[:, None]
        return (self.base[block] + self.lin[block] * f
                + r * (np.cos(th)[:, None] * self.ea[block] + np.sin(th)[:, None] * self.eb[block]))

    def tangent(self, block: np.ndarray, frac: np.ndarray) -> np.ndarray:
        """Unit tangents (m, 3) in the direction of travel (a hold: zero)."""
        th = self.th0[block] + self.sweep[block] * frac
        r = self.r0[block] + (self.r1[block] - self.r0[block]) * frac
        w = (self.sweep[block] * r)[:, None]
        d = (self.lin[block] + (self.r1[block] - self.r0[block])[:, None]
             * (np.cos(th)[:, None] * self.ea[block] + np.sin(th)[:, None] * self.eb[block])
             + w * (-np.sin(th)[:, None] * self.ea[block] + np.cos(th)[:, None] * self.eb[block]))
        norm = np.linalg.norm(d, axis=1)
        return np.divide(d, norm[:, None], out=np.zeros_like(d), where=norm[:, None] > 0)

    def distance(self, points: np.ndarray, block: np.ndarray) -> np.ndarray:
        """Distance (m,) of each point to its block (exact for lines and planar arcs, an upper bound else)."""
        out = np.empty(points.shape[0])
        line = ~self.is_arc[block]
        if line.any():
            b, p = block[line], points[line]
            a, d = self.base[b], self.lin[b]
            l2 = np.einsum("ij,ij->i", d, d)
            t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.where(l2 > 0, l2, 1.0), 0.0, 1.0)
            out[line] = np.linalg.norm(p - (a + t[:, None] * d), axis=1)
        arc = ~line
        if arc.any():
            b, p = block[arc], points[arc]
            rel = p - self.base[b]
            ang = np.arctan2(np.einsum("ij,ij->i", rel, self.eb[b]), np.einsum("ij,ij->i", rel, self.ea[b]))
            sw = self.sweep[b]
            # the fraction at the query's angle nearest along the sweep (every turn tried: helices)
            rel_ang = (ang - self.th0[b]) * np.sign(sw)
            turns = np.abs(sw) / (2 * np.pi)
            base_f = np.mod(rel_ang, 2 * np.pi) / np.maximum(np.abs(sw), 1e-300)
            best = np.full(p.shape[0], np.inf)
            for k in range(int(np.ceil(turns.max())) + 1):
                f = base_f + k * 2 * np.pi / np.maximum(np.abs(sw), 1e-300)
                ok = f <= 1.0
                f = np.clip(f, 0.0, 1.0)
                dist = np.linalg.norm(p - self.point(b, f), axis=1)
                best = np.where(ok, np.minimum(best, dist), best)
            ends = np.minimum(np.linalg.norm(p - self.point(b, np.zeros(b.size)), axis=1),
                              np.linalg.norm(p - self.point(b, np.ones(b.size)), axis=1))
            out[arc] = np.minimum(best, ends)
        return out


def path_arrays(moves: list[LinearMove | ArcMove | Vec3]) -> PathArrays:
    """The arrays of ``moves``; a bare point (Vec3) is a hold there."""
    n = len(moves)
    is_arc = np.zeros(n, bool)
    base, lin, ea, eb = (np.zeros((n, 3)) for _ in range(4))
    r0, r1, th0, sweep, length = (np.zeros(n) for _ in range(5))
    for k, m in enumerate(moves):
        if isinstance(m, ArcMove):
            a, b, nrm = m.plane.axes
            is_arc[k] = True
            base[k] = m.center
            lin[k] = _UNIT[nrm] * m.rise_mm
            ea[k], eb[k] = _UNIT[a], _UNIT[b]
            r0[k], r1[k] = m.radius_start_mm, m.radius_end_mm
            th0[k], sweep[k] = m.start_angle_rad, m.sweep_rad
            length[k] = m.length_mm
        elif isinstance(m, LinearMove):
            base[k] = m.start
            lin[k] = np.subtract(m.end, m.start)
            length[k] = m.length_mm
        else:
            base[k] = m
    return PathArrays(is_arc, base, lin, ea, eb, r0, r1, th0, sweep, length)
