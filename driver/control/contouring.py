"""Contouring control beyond the paper: cross-coupled control and friction feedforward.

Cross-coupled control (CCC), Y. Koren, "Cross-coupled biaxial computer control for manufacturing
systems", ASME J. Dyn. Sys. Meas. Control 102(4), 265-272, 1980 (the paper's ref. [6]): the contour
error, estimated from the axes' tracking errors, drives one more controller whose output goes back
to every axis through the estimate's own coefficients, so the loop normal to the path is stiffer
while the loop along it is unchanged. The estimate for a path of curvature kappa at the reference
point with unit tangent t and left normal n, for the position p = r - e:

    eps = C_x d_x + C_y d_y,    d = p - r,    C = n - (kappa / 2) (d . t) t

With kappa = 0 this is Koren's linear estimate eps = d . n (the coefficients sin/cos of the line's
angle); with kappa = 1/R it is the variable-gain estimate for circles of Y. Koren and C. C. Lo,
"Variable-gain cross-coupling controller for contouring", CIRP Annals 40(1), 371-374, 1991: the
second-order term makes it exact to O(|d|^3 / R^2) where the linear one is off by kappa |d . t|^2 / 2
(the lag along a circle shows up as a false contour error). The correction is PI on eps:

    u_c = K_c (eps + K_i sum(eps) T),    du_x = -C_x u_c,    du_y = -C_y u_c    (velocity command, mm/s)

Friction feedforward: the model-based compensation of B. Armstrong-Helouvry, P. Dupont, C. Canudas
de Wit, "A survey of models, analysis tools and compensation methods for the control of machines
with friction", Automatica 30(7), 1083-1138, 1994 (sec. 5.1, feedforward from the desired
velocity): the friction the model predicts at the reference velocity ``lead`` ticks ahead (to cover
the loop's delay) is added to the command. With the observer of case B in the loop it is added
outside the observer's nominal input (``blocks.DisturbanceObserver.commit`` gets the command without
it): the observer still removes what the model misses below its bandwidth, the feedforward acts at
the reversals, where the observer is too slow (the two are complementary, 1 - Q and Q).

Pure numerics on arrays: the scalar controller and the batch simulator call the same functions.
"""

from __future__ import annotations

import numpy as np

from machine.model import FrictionModel

MOVING_MM_S = 1e-3          # below this reference speed there is no path direction: no coupling


def path_frame(ref_mm: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per tick of a reference (ticks, >= 2 axes): unit tangent (ticks, 2), left normal (ticks, 2) and
    signed curvature (ticks,) in 1/mm of its first two axes, from central differences. Ticks where the
    reference is (nearly) at rest get zero tangent, normal and curvature: the coupling is off there."""
    xy = np.asarray(ref_mm, float)[:, :2]
    n = xy.shape[0]
    v = np.zeros_like(xy)
    a = np.zeros_like(xy)
    if n >= 3:
        v[1:-1] = (xy[2:] - xy[:-2]) / (2 * dt_s)
        a[1:-1] = (xy[2:] - 2 * xy[1:-1] + xy[:-2]) / (dt_s * dt_s)
        v[0], v[-1], a[0], a[-1] = v[1], v[-2], a[1], a[-2]
    speed = np.hypot(v[:, 0], v[:, 1])
    moving = speed > MOVING_MM_S
    safe = np.where(moving, speed, 1.0)
    tangent = np.where(moving[:, None], v / safe[:, None], 0.0)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    curvature = np.where(moving, (v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / safe ** 3, 0.0)
    return tangent, normal, curvature


def contour_estimate(dx, dy, tx, ty, nx, ny, kappa):
    """(eps, C_x, C_y) for the deviation d = p - r (see the module docstring); scalars or arrays."""
    along = dx * tx + dy * ty
    half = 0.5 * kappa * along
    cx = nx - half * tx
    cy = ny - half * ty
    return cx * dx + cy * dy, cx, cy


def friction_feedforward_mm_s(v_mm_s: np.ndarray, model: FrictionModel) -> np.ndarray:
    """The model's friction at velocity v, as equivalent velocity command (the emulator's Stribeck curve
    with the regularised sign, ``emulator.plant``); zero for a model without friction."""
    v = np.asarray(v_mm_s, float)
    if not model.present:
        return np.zeros_like(v)
    fs = max(model.static_mm_s, model.coulomb_mm_s)
    r = v / model.stribeck_mm_s
    return (model.coulomb_mm_s + (fs - model.coulomb_mm_s) * np.exp(-r * r)) * np.tanh(v / model.smoothing_mm_s)


def reference_velocity_mm_s(ref_mm: np.ndarray, dt_s: float, lead_ticks: int) -> np.ndarray:
    """(ticks, axes): each axis's reference velocity ``lead_ticks`` ahead (central differences, held at
    the ends)."""
    r = np.asarray(ref_mm, float)
    v = np.gradient(r, dt_s, axis=0) if r.shape[0] >= 2 else np.zeros_like(r)
    idx = np.minimum(np.arange(r.shape[0]) + lead_ticks, r.shape[0] - 1)
    return v[idx]


class CrossCoupling:
    """The CCC of two axes (indices 0 and 1), per tick: ``correction(k, p_x, p_y, r_x, r_y)`` returns the
    velocity commands to add to each axis (mm/s) and keeps eps and u_c for the log. Arrays are the
    trajectory's frame, computed once by ``prepare``; the tick allocates nothing."""
    __slots__ = ("gain", "integral", "dt", "tx", "ty", "nx", "ny", "kappa", "sum", "eps", "u", "du_x", "du_y")

    def __init__(self, gain_per_s: float, integral_per_s: float, dt_s: float):
        self.gain, self.integral, self.dt = float(gain_per_s), float(integral_per_s), float(dt_s)
        self.tx = self.ty = self.nx = self.ny = self.kappa = []
        self.reset()

    def reset(self) -> None:
        self.sum = self.eps = self.u = self.du_x = self.du_y = 0.0

    def prepare(self, ref_mm: np.ndarray) -> None:
        t, n, kappa = path_frame(ref_mm, self.dt)
        self.tx, self.ty = t[:, 0].tolist(), t[:, 1].tolist()
        self.nx, self.ny = n[:, 0].tolist(), n[:, 1].tolist()
        self.kappa = kappa.tolist()
        self.reset()

    def correction(self, k: int, p_x: float, p_y: float, r_x: float, r_y: float) -> tuple[float, float]:
        eps, cx, cy = contour_estimate(p_x - r_x, p_y - r_y, self.tx[k], self.ty[k], self.nx[k], self.ny[k],
                                       self.kappa[k])
        self.sum += eps * self.dt
        u = self.gain * (eps + self.integral * self.sum)
        self.eps, self.u = eps, u
        self.du_x, self.du_y = -cx * u, -cy * u
        return self.du_x, self.du_y
