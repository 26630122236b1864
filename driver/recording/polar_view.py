"""The geometry of the live polar contour-error view (pure numerics; the scene is built in live.py).

The view is the report's polar plot (driver/analysis/plots.py, Fig. 6 of the paper) drawn in the
plane: each measured position at its angle about the circle's centre, at radius R + m e, where e
is its radial (contour) error and m the magnification. Live, the largest error so far sets m (a
1-2-5 step), so that the trace fills the view as the circle is cut. All lengths in mm.
"""

from __future__ import annotations

import math

import numpy as np

FILL = 0.25                 # the largest error so far is drawn at this fraction of R off the circle
MAX_POINTS = 2000           # a trace longer than this is thinned to it


def magnification_for(max_error_mm: float, radius_mm: float, fill: float = FILL) -> float:
    """The largest 1-2-5 step m >= 1 with m * ``max_error_mm`` <= ``fill`` * ``radius_mm``
    (1 when there is no error yet)."""
    if not radius_mm > 0:
        raise ValueError(f"radius {radius_mm!r} mm: must be > 0")
    if not max_error_mm > 0 or not math.isfinite(max_error_mm):
        return 1.0
    raw = fill * radius_mm / max_error_mm
    if raw <= 1.0:
        return 1.0
    decade = 10.0 ** math.floor(math.log10(raw))
    for step in (5.0, 2.0, 1.0):
        if step * decade <= raw * (1 + 1e-12):
            return step * decade
    return decade                                            # not reached: 1 * decade <= raw


def radial_errors_mm(points_mm: np.ndarray, center_mm, radius_mm: float) -> np.ndarray:
    """Radial error of each point (n, 2): distance from the centre minus R (outside > 0)."""
    d = np.asarray(points_mm, float)[:, :2] - np.asarray(center_mm, float)
    return np.hypot(d[:, 0], d[:, 1]) - radius_mm


def polar_trace(points_mm: np.ndarray, center_mm, radius_mm: float, magnification: float) -> np.ndarray:
    """The points (n, 2) of the magnified trace: each at its own angle, at R + m e from the centre."""
    c = np.asarray(center_mm, float)
    d = np.asarray(points_mm, float)[:, :2] - c
    r = np.hypot(d[:, 0], d[:, 1])
    ang = np.arctan2(d[:, 1], d[:, 0])
    rr = radius_mm + magnification * (r - radius_mm)
    return c + np.column_stack((rr * np.cos(ang), rr * np.sin(ang)))


def circle_points(center_mm, radius_mm: float, n: int = 361) -> np.ndarray:
    """A closed polygon (n, 2) on the circle."""
    th = np.linspace(0.0, 2 * np.pi, n)
    c = np.asarray(center_mm, float)
    return c + radius_mm * np.column_stack((np.cos(th), np.sin(th)))


def thin(points: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Every k-th row so that at most ``max_points`` remain (the last row always kept)."""
    n = len(points)
    if n <= max_points:
        return points
    step = -(-n // max_points)
    idx = np.arange(0, n, step)
    if idx[-1] != n - 1:
        idx = np.append(idx[:-1], n - 1)
    return points[idx]
