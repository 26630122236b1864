"""Circular-test metrics from feedback positions, after ISO 230-4, and the usual diagnostics.

* circular deviation G: the radial width of the band, about the least-squares (LSQ) centre, that
  holds the whole path; radial deviation F: the largest and smallest distance of the path from the
  nominal circle (nominal centre and radius), for each direction; with both directions, the
  bidirectional G and the hysteresis H (largest radial difference between the directions at the same
  angle);
* diagnostics from a harmonic fit of the radial error e(theta) = r - R about the nominal centre,

      e = a0 + a1 cos t + b1 sin t + a2 cos 2t + b2 sin 2t + spikes,

  with windows around the quadrant points left out of the fit:
  - scaling mismatch  (eps_x - eps_y) = 2 a2 / R                                   (ppm)
  - squareness alpha (x picks up alpha y) and servo mismatch dtau = tau_x - tau_y
    (x lags y by dtau) share b2: b2 = alpha R / 2 + R omega dtau / 2 with omega signed (CCW > 0),
    so both directions separate them: alpha = (b2_ccw + b2_cw) / R (um/m),
    dtau = (b2_ccw - b2_cw) / (R |omega|) (ms); one direction alone cannot tell them apart;
  - reversal spikes: the peak of the fit residual within the window after each quadrant point (um).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

SPIKE_WINDOW_DEG = 12.0
QUADRANTS_DEG = (0.0, 90.0, 180.0, 270.0)
FULL_TURN_DEG = 355.0          # measured arc needed for the harmonic fit and the hysteresis


def coverage_deg(p: np.ndarray, center) -> float:
    """How much of the circle the points cover, in degrees (360 for a full turn)."""
    if len(p) < 3:
        return 0.0
    th = np.sort(_angle_deg(p, center))
    gaps = np.diff(np.concatenate([th, [th[0] + 360.0]]))
    return float(360.0 - gaps.max())


def lsq_circle(p: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle (geometric, Gauss-Newton from the algebraic fit): centre, radius."""
    x, y = p[:, 0], p[:, 1]
    a = np.column_stack([x, y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    c = np.array([sol[0] / 2, sol[1] / 2])
    r = math.sqrt(max(sol[2] + c @ c, 0.0))
    for _ in range(20):
        d = p - c
        dist = np.linalg.norm(d, axis=1)
        res = dist - r
        jac = np.column_stack([-d[:, 0] / dist, -d[:, 1] / dist, -np.ones_like(dist)])
        step, *_ = np.linalg.lstsq(jac, -res, rcond=None)
        c = c + step[:2]
        r = r + step[2]
        if np.max(np.abs(step)) < 1e-13:
            break
    return c, float(r)


def _angle_deg(p: np.ndarray, center) -> np.ndarray:
    d = p - np.asarray(center)
    return np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 360.0


def _window_mask(theta_deg: np.ndarray) -> np.ndarray:
    """Points within the spike window around any quadrant point."""
    near = np.zeros(theta_deg.shape, bool)
    for q in QUADRANTS_DEG:
        near |= np.abs((theta_deg - q + 180.0) % 360.0 - 180.0) <= SPIKE_WINDOW_DEG
    return near


@dataclass
class Harmonics:
    """The first two harmonics of a radial error over the angle: a0 + a1 cos + b1 sin + a2 cos 2 + b2
    sin 2, in mm.
    """
    a0: float
    a1: float
    b1: float
    a2: float
    b2: float                       # all in mm

    def evaluate(self, theta_rad: np.ndarray) -> np.ndarray:
        """The harmonics at angles ``theta_rad``, in mm."""
        t = theta_rad
        return (self.a0 + self.a1 * np.cos(t) + self.b1 * np.sin(t) + self.a2 * np.cos(2 * t)
                + self.b2 * np.sin(2 * t))


def fit_harmonics(theta_rad: np.ndarray, e: np.ndarray, exclude: np.ndarray | None = None) -> Harmonics:
    """Least-squares ``Harmonics`` of the radial error ``e`` (mm) over ``theta_rad``, leaving out the
    samples ``exclude`` marks (the reversal windows).
    """
    keep = np.ones(theta_rad.shape, bool) if exclude is None else ~exclude
    t = theta_rad[keep]
    a = np.column_stack([np.ones_like(t), np.cos(t), np.sin(t), np.cos(2 * t), np.sin(2 * t)])
    sol, *_ = np.linalg.lstsq(a, e[keep], rcond=None)
    return Harmonics(*[float(v) for v in sol])


@dataclass
class DirectionResult:
    """The circular test of one direction (ISO 230-4): circular and radial deviations, the least-
    squares circle, the harmonics and the reversal spikes.
    """
    direction: str                                  # "ccw" or "cw"
    points: int
    circular_deviation_G_um: float
    radial_deviation_F_max_um: float
    radial_deviation_F_min_um: float
    lsq_center_offset_um: tuple[float, float]
    lsq_radius_error_um: float
    harmonics_um: dict[str, float]
    reversal_spikes_um: dict[str, float]            # by quadrant angle, e.g. "90"
    theta_deg: np.ndarray = field(repr=False, default=None)
    radial_error_mm: np.ndarray = field(repr=False, default=None)
    _harmonics: Harmonics = field(repr=False, default=None)

    def as_dict(self) -> dict:
        """The figures for JSON (without the per-sample arrays)."""
        d = asdict(self)
        for k in ("theta_deg", "radial_error_mm", "_harmonics"):
            d.pop(k, None)
        return d


def analyze_direction(points_mm: np.ndarray, center, radius_mm: float, direction: str) -> DirectionResult:
    """The ISO 230-4 figures of the measured ``points_mm`` (n, 2) of one circle of ``radius_mm`` around
    ``center``, run in ``direction`` ("ccw" or "cw").
    """
    c = np.asarray(center, float)
    r = np.linalg.norm(points_mm - c, axis=1)
    e = r - radius_mm
    theta = _angle_deg(points_mm, c)
    lsq_c, lsq_r = lsq_circle(points_mm)
    r_lsq = np.linalg.norm(points_mm - lsq_c, axis=1)
    h = fit_harmonics(np.radians(theta), e, _window_mask(theta))
    resid = e - h.evaluate(np.radians(theta))
    spikes = {}
    sign = 1.0 if direction == "ccw" else -1.0
    for q in QUADRANTS_DEG:
        after = (sign * ((theta - q + 180.0) % 360.0 - 180.0))      # angle travelled past the quadrant point
        win = (after >= -2.0) & (after <= SPIKE_WINDOW_DEG)
        if win.any():
            k = np.argmax(np.abs(resid[win]))
            spikes[f"{q:g}"] = float(resid[win][k] * 1e3)
    return DirectionResult(
        direction=direction, points=int(points_mm.shape[0]),
        circular_deviation_G_um=float((r_lsq.max() - r_lsq.min()) * 1e3),
        radial_deviation_F_max_um=float(e.max() * 1e3), radial_deviation_F_min_um=float(e.min() * 1e3),
        lsq_center_offset_um=(float((lsq_c[0] - c[0]) * 1e3), float((lsq_c[1] - c[1]) * 1e3)),
        lsq_radius_error_um=float((lsq_r - radius_mm) * 1e3),
        harmonics_um={k: v * 1e3 for k, v in asdict(h).items()}, reversal_spikes_um=spikes,
        theta_deg=theta, radial_error_mm=e, _harmonics=h)


@dataclass
class Diagnostics:
    """What a circular test says about the machine: scaling mismatch, squareness, servo mismatch, the
    ellipse and the reversal spikes.
    """
    scaling_mismatch_ppm: float
    squareness_um_per_m: float | None
    servo_mismatch_ms: float | None
    separable: bool                    # both directions: squareness and servo mismatch told apart
    ellipse_um: float                  # amplitude of the second harmonic (half the major-minor difference)
    ellipse_axis_deg: float            # orientation of the major axis
    reversal_spikes_um: dict[str, float]
    note: str = ""


def diagnose(results: list[DirectionResult], radius_mm: float, feed_mm_min: float) -> Diagnostics:
    """The machine's errors read from the circle ``results`` of one test (one or both directions) at
    ``radius_mm`` and ``feed_mm_min``; squareness and servo mismatch are told apart only with both
    directions.
    """
    omega = feed_mm_min / 60.0 / radius_mm                           # rad/s
    by_dir = {r.direction: r for r in results}
    a2 = float(np.mean([r._harmonics.a2 for r in results]))
    b2_all = float(np.mean([r._harmonics.b2 for r in results]))
    spikes: dict[str, float] = {}
    for r in results:
        for q, v in r.reversal_spikes_um.items():
            spikes[f"{r.direction}_{q}"] = v
    if "ccw" in by_dir and "cw" in by_dir:
        b_ccw, b_cw = by_dir["ccw"]._harmonics.b2, by_dir["cw"]._harmonics.b2
        alpha = (b_ccw + b_cw) / radius_mm
        dtau = (b_ccw - b_cw) / (radius_mm * omega)
        separable, note = True, ""
    else:
        r = results[0]
        sign = 1.0 if r.direction == "ccw" else -1.0
        alpha = 2 * r._harmonics.b2 / radius_mm                     # if it were all squareness
        dtau = 2 * r._harmonics.b2 / (radius_mm * omega * sign)     # if it were all servo mismatch
        separable = False
        note = ("one direction only: the sin 2theta term is squareness or servo mismatch; each figure assumes "
                "the other is zero (run both directions to separate them)")
    amp = math.hypot(a2, b2_all)
    return Diagnostics(scaling_mismatch_ppm=2 * a2 / radius_mm * 1e6, squareness_um_per_m=alpha * 1e6,
                       servo_mismatch_ms=dtau * 1e3, separable=separable, ellipse_um=amp * 1e3,
                       ellipse_axis_deg=float(math.degrees(0.5 * math.atan2(b2_all, a2)) % 180.0),
                       reversal_spikes_um=spikes, note=note)


def bidirectional(ccw_points: np.ndarray, cw_points: np.ndarray, center, radius_mm: float) -> dict[str, float]:
    """Bidirectional circular deviation G(b) about a common LSQ centre, and hysteresis H (um)."""
    both = np.concatenate([ccw_points, cw_points])
    c, _ = lsq_circle(both)
    r = np.linalg.norm(both - c, axis=1)
    grid = np.arange(0.0, 360.0, 0.5)
    curves = []
    for pts in (ccw_points, cw_points):
        th = _angle_deg(pts, center)
        e = np.linalg.norm(pts - np.asarray(center), axis=1) - radius_mm
        order = np.argsort(th)
        curves.append(np.interp(grid, th[order], e[order], period=360.0))
    return {"circular_deviation_Gb_um": float((r.max() - r.min()) * 1e3),
            "hysteresis_H_um": float(np.max(np.abs(curves[0] - curves[1])) * 1e3)}
