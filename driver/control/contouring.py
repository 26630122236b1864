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
outside the observer's nominal input (``kernels.commit`` gives the observer the command without it): the observer still removes what the model misses below its bandwidth, the feedforward acts at
the reversals, where the observer is too slow (the two are complementary, 1 - Q and Q).

Pure numerics: ``path_frame`` and the friction feedforward are computed for the whole reference
before a run (``Controller.prepare``), the correction per tick by the tick kernel.
"""

from __future__ import annotations

import numpy as np

from design.jit import kernel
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


@kernel
def contour_estimate(dx, dy, tx, ty, nx, ny, kappa):
    """(eps, C_x, C_y) for the deviation d = p - r (see the module docstring); scalars or arrays (the
    tick kernel's CCC, ``kernels.extend``, calls it per tick)."""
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
