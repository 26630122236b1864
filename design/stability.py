"""Stability of the disturbance-observer loop (§III, Fig. 4) and robustness margins.

For a real plant N/D and the observer built on the nominal N_n/D_n with filter Q = Q_n/Q_d:

* equivalent plant  R_eq = D_n N/D - N_n, equivalent loop S = 1/(1 + Q R_eq) (Fig. 4). The observer
  is internally stable when Q, R_eq and S are stable (conditions (a)-(c) of §III), i.e. the roots of
  Q_d D + Q_n (D_n N - N_n D) lie inside the unit circle;
* the velocity response with the observer is v = N Q_d / (D (Q_d - N_n Q_n) + N D_n Q_n) u (eq. 15
  with N_eps = -N_n, N_v = D_n), and the case B position loop closes K_p T / (1 - z^-1) around it.

Robustness is reported as the range of plant gain factor k (real plant = k x nominal) and the largest
extra dead time (real plant = z^-delay x nominal, whole samples) that keep the closed position loop
with the observer stable, next to the same margins without the observer (case A).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import poly
from .tf import DiscreteTF
from .timing import INTEGRATOR

MAX_DELAY_SAMPLES = 50
MAX_GAIN_FACTOR = 1e3


def _stable(char_poly: np.ndarray) -> bool:
    c = poly.trim(np.asarray(char_poly, dtype=float), tol=0.0)
    if c.size <= 1:
        return True
    return bool(np.max(np.abs(np.roots(c))) < 1.0)


def observer_char_poly(q: DiscreteTF, nominal: DiscreteTF, n: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Characteristic polynomial of the equivalent loop S: Q_d D + Q_n (D_n N - N_n D)."""
    r_eq = poly.add(poly.mul(nominal.den, n), -poly.mul(nominal.num, d))
    return poly.add(poly.mul(q.den, d), poly.mul(q.num, r_eq))


def observer_velocity_loop(q: DiscreteTF, nominal: DiscreteTF, n: np.ndarray, d: np.ndarray,
                           dt_s: float) -> DiscreteTF:
    """u -> v with the observer in the loop (eq. 15 with Fig. 3's filters)."""
    den = poly.add(poly.mul(d, poly.add(q.den, -poly.mul(nominal.num, q.num))),
                   poly.mul(n, nominal.den, q.num))
    return DiscreteTF(poly.mul(n, q.den), den, dt_s)


def position_char_poly(velocity: DiscreteTF, kp: float, ki: float = 0.0) -> np.ndarray:
    """(1 - z^-1) den + K_p T num for a velocity loop num/den (the closed position loop); with an integral
    gain K_i (1/s^2, the controller K_p + K_i T / (1 - z^-1)): (1 - z^-1)^2 den + T num (K_p (1 - z^-1) + K_i T)."""
    if ki == 0.0:
        return poly.add(poly.mul(velocity.den, INTEGRATOR), kp * velocity.dt_s * velocity.num)
    T = velocity.dt_s
    controller = poly.add(kp * np.asarray(INTEGRATOR, float), np.array([ki * T]))
    return poly.add(poly.mul(velocity.den, INTEGRATOR, INTEGRATOR), T * poly.mul(velocity.num, controller))


def closed_loop_stable(nominal: DiscreteTF, kp: float, q: DiscreteTF | None,
                       gain: float = 1.0, extra_delay: int = 0, ki: float = 0.0) -> bool:
    """Is the position loop stable for the real plant gain * z^-extra_delay * nominal?"""
    n = poly.delay(gain * nominal.num, extra_delay)
    d = nominal.den
    if q is None:
        return _stable(position_char_poly(DiscreteTF(n, d, nominal.dt_s), kp, ki))
    if not _stable(observer_char_poly(q, nominal, n, d)):
        return False
    return _stable(position_char_poly(observer_velocity_loop(q, nominal, n, d, nominal.dt_s), kp, ki))


@dataclass(frozen=True)
class Margins:
    """How far a loop stays stable: the range of plant gain factors and the largest extra dead time."""
    stable: bool                 # nominal loop stable
    gain_low: float              # smallest plant gain factor that keeps it stable (down to 0)
    gain_high: float             # largest plant gain factor that keeps it stable
    delay_samples: int           # largest extra dead time (samples) that keeps it stable


def _edge(ok, inside: float, outside: float, iters: int = 60) -> float:
    for _ in range(iters):
        mid = np.sqrt(inside * outside) if inside > 0 and outside > 0 else 0.5 * (inside + outside)
        if ok(mid):
            inside = mid
        else:
            outside = mid
    return inside


def margins(nominal: DiscreteTF, kp: float, q: DiscreteTF | None, ki: float = 0.0) -> Margins:
    """Gain and delay margins of the position loop K_p (+ K_i T / (1 - z^-1)) around the plant (with the
    observer Q when given)."""
    if not closed_loop_stable(nominal, kp, q, ki=ki):
        return Margins(False, float("nan"), float("nan"), -1)

    def ok(g: float) -> bool:
        return closed_loop_stable(nominal, kp, q, gain=g, ki=ki)

    hi = 2.0
    while hi < MAX_GAIN_FACTOR and ok(hi):
        hi *= 2.0
    gain_high = hi if hi >= MAX_GAIN_FACTOR else _edge(ok, hi / 2.0, hi)
    lo = 0.5
    while lo > 1e-6 and ok(lo):
        lo /= 2.0
    gain_low = 0.0 if lo <= 1e-6 else _edge(ok, 2.0 * lo, lo)
    delay = 0
    while delay < MAX_DELAY_SAMPLES and closed_loop_stable(nominal, kp, q, extra_delay=delay + 1, ki=ki):
        delay += 1
    return Margins(True, float(gain_low), float(gain_high), delay)
