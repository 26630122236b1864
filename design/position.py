"""Case A position controllers: proportional gains for a target damping with matched velocity gains.

Each axis is the loop P_i(z^-1) = T V_i / (1 - z^-1) (``design.timing``) under a proportional
position controller K_pi (commanded mm/s per mm of error, i.e. 1/s). Its closed loop is eq. (1):

    T_i = K_pi P_i / (1 + K_pi P_i).

The damping of an axis is that of its dominant closed-loop poles (the slowest, largest |z|),
mapped to the s-plane by s = ln(z) / T. The zero-frequency gain that must match across axes is the
velocity (following-error) constant Kv_i = K_pi V_i(1) in 1/s: equal Kv gives equal steady-state lag
on every axis, so a circle stays a circle (Poo et al., ref. [1]). One common Kv cannot in general
give every axis exactly the target damping; ``gain_matching`` says what is matched then.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize

from machine.errors import DesignError
from machine.model import GAIN_MATCHING

from .tf import DiscreteTF
from .timing import loop_model


@dataclass(frozen=True, eq=False)
class AxisPositionDesign:
    """Case A's position controller of one axis (eq. 1): its gains, the damping it achieves, and the
    closed loop.
    """
    name: str
    position_gain: float        # K_p, 1/s (mm/s commanded per mm of position error)
    velocity_gain: float        # Kv = K_p V(1), 1/s
    damping: float              # achieved damping ratio of the dominant closed-loop poles
    exact_gain: float           # the K_p that would give exactly the target damping on this axis
    closed_loop: DiscreteTF     # T_i of eq. (1)
    dominant_pole: complex      # in the z-plane


@dataclass(frozen=True, eq=False)
class PositionDesign:
    """Case A's position controllers of every axis, designed for ``target_damping`` with the gains
    matched as ``gain_matching`` says.
    """
    target_damping: float
    gain_matching: str
    velocity_gain: float | None   # the common Kv when matched, else None
    axes: tuple[AxisPositionDesign, ...]


def closed_loop(velocity: DiscreteTF, kp: float) -> DiscreteTF:
    """T = K_p P / (1 + K_p P), eq. (1), with P from the timing contract."""
    return (loop_model(velocity) * kp).feedback()


def dominant_pole(tf: DiscreteTF) -> complex:
    """The pole of ``tf`` with the largest magnitude; raises when it has none."""
    p = tf.poles()
    if p.size == 0:
        raise DesignError("closed loop has no poles")
    return complex(p[np.argmax(np.abs(p))])


def damping_of_pole(z: complex, dt_s: float) -> float:
    """Damping ratio of a z-plane pole: zeta = -Re(s)/|s| with s = ln(z)/T (1 for a real pole in (0, 1))."""
    if z == 0:
        return 1.0
    s = np.log(complex(z)) / dt_s
    if abs(s) == 0.0:
        return 0.0
    return float(-s.real / abs(s))


def damping(velocity: DiscreteTF, kp: float) -> float:
    """The damping ratio of the dominant pole of ``velocity``'s position loop closed with gain ``kp``
    (1/s); -1 when that loop is unstable.
    """
    t = closed_loop(velocity, kp)
    return damping_of_pole(dominant_pole(t), velocity.dt_s) if t.is_stable() else -1.0


def gain_for_damping(velocity: DiscreteTF, target: float, kp_max: float | None = None) -> float:
    """The smallest K_p (1/s) whose stable closed loop has dominant damping equal to ``target``."""
    if not 0.0 < target < 1.0:
        raise DesignError(f"damping target {target!r}: must be in (0, 1)")
    kp_max = kp_max or 50.0 / velocity.dt_s
    grid = np.geomspace(1e-3, kp_max, 600)
    prev = None
    for kp in grid:
        z = damping(velocity, kp)
        if z < 0.0:
            break            # unstable before reaching the target
        if z <= target:
            if prev is None:
                raise DesignError(f"velocity loop is too lightly damped: damping {z:.3f} already at K_p = {kp:.3g} 1/s")
            return float(optimize.brentq(lambda k: damping(velocity, k) - target, prev, kp, xtol=1e-12, rtol=1e-13))
        prev = kp
    raise DesignError(f"no stable proportional gain reaches damping {target} "
                      f"(searched K_p up to {kp_max:.3g} 1/s)")


def design_position(names: list[str], velocities: list[DiscreteTF], target: float = 0.707,
                    gain_matching: str = "balanced") -> PositionDesign:
    """Case A: per-axis gains for ``target`` damping, matched Kv per ``gain_matching``."""
    if gain_matching not in GAIN_MATCHING:
        raise DesignError(f"gain_matching {gain_matching!r}: must be one of {', '.join(GAIN_MATCHING)}")
    dc = [v.dc_gain() for v in velocities]
    if any(g <= 0 for g in dc):
        bad = next(i for i, g in enumerate(dc) if g <= 0)
        raise DesignError(f"axis {names[bad]}: velocity loop DC gain {dc[bad]:.6g} must be positive")
    exact = [gain_for_damping(v, target) for v in velocities]
    exact_kv = [k * g for k, g in zip(exact, dc)]
    if gain_matching == "none" or len(velocities) == 1:
        gains, common = exact, (exact_kv[0] if len(velocities) == 1 else None)
    else:
        if gain_matching == "min_damping":
            kv = min(exact_kv)
        else:
            def worst(kv_: float) -> float:
                return max(abs(damping(v, kv_ / g) - target) for v, g in zip(velocities, dc))
            lo, hi = min(exact_kv), max(exact_kv)
            kv = lo if hi - lo < 1e-12 * hi else float(
                optimize.minimize_scalar(worst, bounds=(lo, hi), method="bounded",
                                         options={"xatol": 1e-10 * hi}).x)
        gains, common = [kv / g for g in dc], kv
    axes = []
    for name, v, kp, kx, g in zip(names, velocities, gains, exact, dc):
        t = closed_loop(v, kp)
        if not t.is_stable():
            raise DesignError(f"axis {name}: matched gain K_p = {kp:.6g} 1/s gives an unstable loop")
        zp = dominant_pole(t)
        axes.append(AxisPositionDesign(name=name, position_gain=float(kp), velocity_gain=float(kp * g),
                                       damping=damping_of_pole(zp, v.dt_s), exact_gain=float(kx),
                                       closed_loop=t, dominant_pole=zp))
    return PositionDesign(target_damping=target, gain_matching=gain_matching,
                          velocity_gain=common, axes=tuple(axes))

