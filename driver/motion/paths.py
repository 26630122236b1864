"""Path geometry in the plane of the first two axes: lines and arcs, and distance to them (contour error)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Line:
    """A straight segment of a planar path, in mm."""
    start: tuple[float, float]
    end: tuple[float, float]

    @property
    def length(self) -> float:
        """The segment's length, mm."""
        return math.dist(self.start, self.end)

    def point(self, s: np.ndarray) -> np.ndarray:
        """Points at arc length s (mm) from the start."""
        L = self.length
        t = np.clip(np.asarray(s, float) / L, 0.0, 1.0) if L > 0 else np.zeros_like(np.asarray(s, float))
        a, b = np.asarray(self.start), np.asarray(self.end)
        return a + t[..., None] * (b - a)

    def distance(self, p: np.ndarray) -> np.ndarray:
        """Distance of points ``p`` (..., 2) from the segment, mm."""
        a, b = np.asarray(self.start), np.asarray(self.end)
        d = b - a
        L2 = float(d @ d)
        if L2 == 0.0:
            return np.linalg.norm(p - a, axis=-1)
        t = np.clip(((p - a) @ d) / L2, 0.0, 1.0)
        return np.linalg.norm(p - (a + t[..., None] * d), axis=-1)


@dataclass(frozen=True)
class Arc:
    """A circular arc of a planar path: centre and radius in mm, angles in rad."""
    center: tuple[float, float]
    radius: float
    start_angle: float          # rad
    sweep: float                # rad, positive counter-clockwise

    @property
    def length(self) -> float:
        """The arc's length, mm."""
        return abs(self.sweep) * self.radius

    def point(self, s: np.ndarray) -> np.ndarray:
        """Points at arc length ``s`` (mm) from the start."""
        ang = self.start_angle + math.copysign(1.0, self.sweep) * np.asarray(s, float) / self.radius
        c = np.asarray(self.center)
        return c + self.radius * np.stack([np.cos(ang), np.sin(ang)], axis=-1)

    def distance(self, p: np.ndarray) -> np.ndarray:
        """Distance to the arc: radial where the point's angle lies within the sweep, else to an end."""
        c = np.asarray(self.center)
        rel = p - c
        r = np.linalg.norm(rel, axis=-1)
        ang = np.arctan2(rel[..., 1], rel[..., 0])
        if abs(self.sweep) >= 2 * math.pi - 1e-12:
            return np.abs(r - self.radius)
        lo = self.start_angle if self.sweep > 0 else self.start_angle + self.sweep
        within = np.mod(ang - lo, 2 * math.pi) <= abs(self.sweep)
        ends = np.minimum(np.linalg.norm(p - self.point(0.0), axis=-1),
                          np.linalg.norm(p - self.point(self.length), axis=-1))
        return np.where(within, np.abs(r - self.radius), ends)


@dataclass(frozen=True)
class Circle:
    """A full circle: the nominal path of a circular test. Contour error is signed (outside > 0)."""
    center: tuple[float, float]
    radius: float

    def signed_error(self, p: np.ndarray) -> np.ndarray:
        """Radial error of points ``p`` (..., 2): positive outside the circle, mm."""
        return np.linalg.norm(p - np.asarray(self.center), axis=-1) - self.radius

    def distance(self, p: np.ndarray) -> np.ndarray:
        """Distance of points ``p`` from the circle, mm."""
        return np.abs(self.signed_error(p))


Segment = Line | Arc
