"""The field's reference planners as yardsticks of ours: TOPP-RA (time-optimal along a fixed path,
velocity and acceleration limited) and Ruckig (time-optimal, jerk-limited, rest to rest).

* ``toppra_time_s``: the least time in which a plan's own path (the geometry of its reference,
  blends included) can be traversed within each axis's velocity and acceleration limits and the
  programmed feed, jerk unbounded, stopping where the plan stops (exact stops, reversals, dwells),
  plus the program's dwells. So ``time_optimal_bound_s`` (a bound over every path within the
  tolerance) <= this <= the plan's cycle time, and the last ratio says what jerk limiting and the
  FIR profile cost on that path.
* ``ruckig_time_s``: the least time of a jerk-limited rest-to-rest straight move within each axis's
  limits (Ruckig with phase synchronization keeps it on the line).

Neither is the planner: Ruckig's free edition plans point to point (waypoints through blended
corners are in its commercial edition), and TOPP-RA has no jerk limit and needs the twice
differentiable path that a planner must first build. Both are optional (``pip install
'motioncard[test]'`` installs them); without them these raise one clear error. Pure numerics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from driver.motion.moves import Dwell, MoveKind, Program
from driver.motion.planner import Plan, PlannerLimits
from machine.errors import MotionCardError

RESAMPLE_MM = 0.02          # the path's points for TOPP-RA's spline, along its length
MOVING_MM = 1e-9            # a tick that moves less than this stands: the plan stops there
METRE = 1e-3                # TOPP-RA is solved in metres: its LP solver is badly conditioned in mm


@dataclass(frozen=True)
class ToppraTime:
    """TOPP-RA's time-optimal traversal of a plan's path: its time, the stretches solved and the grid
    spacing.
    """
    time_s: float           # the time-optimal traversal of the plan's path, plus the program's dwells
    runs: int               # the stretches between the plan's stops, each solved from rest to rest
    grid_mm: float


def _require(module: str):
    try:
        return __import__(module)
    except ImportError:
        raise MotionCardError(f"the reference planner {module!r} is not installed: pip install "
                              f"'motioncard[test]' (or pip install {module})") from None


def toppra_time_s(program: Program, plan: Plan, limits: PlannerLimits, grid_mm: float = 0.05) -> ToppraTime:
    """TOPP-RA's time-optimal time of ``plan``'s path (see the module's docstring); ``grid_mm`` is
    the spacing of its grid along the path (its constraints hold at the grid's points)."""
    _require("toppra")
    import toppra
    import toppra.algorithm as algorithm
    import toppra.constraint as constraint
    toppra.setup_logging("ERROR")
    if not grid_mm > 0:
        raise MotionCardError(f"grid {grid_mm!r} mm must be > 0")
    ref = plan.ref_mm[:, :3]
    step = np.linalg.norm(np.diff(ref, axis=0), axis=1)
    V, A = np.asarray(limits.max_velocity_mm_s), np.asarray(limits.max_acceleration_mm_s2)
    feed = np.array([m.feed_mm_s if m.kind is MoveKind.FEED else np.inf for m in plan.moves])
    tick_feed = np.minimum(feed[plan.block], 2 * V.max())        # a rapid: the axes' limits alone
    edges = np.flatnonzero(np.diff(np.concatenate([[0], (step > MOVING_MM).astype(int), [0]])))
    # the arc length rides along as a fourth coordinate: its velocity limit is the feed, its
    # acceleration is the path's (left free: ten times any axis's)
    accel = np.column_stack([-np.append(A, 10 * A.max()), np.append(A, 10 * A.max())]) * METRE
    total = 0.0
    for lo, hi in zip(edges[::2], edges[1::2]):
        s = np.concatenate([[0.0], np.cumsum(step[lo:hi])])
        n = max(4, int(s[-1] / RESAMPLE_MM) + 1)
        su = np.linspace(0.0, s[-1], n)
        points = np.column_stack([np.interp(su, s, ref[lo:hi + 1, i]) for i in range(3)] + [su])
        feed_at = tick_feed[lo:hi + 1][np.clip(np.searchsorted(s, su), 0, hi - lo)]
        path = toppra.SplineInterpolator(su * METRE, points * METRE)

        def velocity(x, su=su, feed_at=feed_at):
            f = feed_at[np.clip(np.searchsorted(su * METRE, x), 0, len(su) - 1)]
            return np.column_stack([-np.append(V, f), np.append(V, f)]) * METRE

        grid = np.linspace(*path.path_interval, max(50, int(s[-1] / grid_mm) + 1))
        solved = algorithm.TOPPRA([constraint.JointVelocityConstraintVarying(velocity),
                                   constraint.JointAccelerationConstraint(accel)],
                                  path, gridpoints=grid, parametrizer="ParametrizeConstAccel").compute_trajectory(0, 0)
        if solved is None:
            raise MotionCardError(f"TOPP-RA found no parametrization of the path from tick {lo} to {hi}")
        total += solved.duration
    dwells = sum(b.seconds for b in program.blocks if isinstance(b, Dwell))
    return ToppraTime(total + dwells, len(edges) // 2, grid_mm)


def ruckig_time_s(start_mm, end_mm, limits: PlannerLimits) -> float:
    """Ruckig's time-optimal, jerk-limited time (s) from rest at ``start_mm`` to rest at ``end_mm``
    (x, y, z) within each axis's velocity, acceleration and jerk limit, on the straight line."""
    ruckig = _require("ruckig")
    otg, given = ruckig.Ruckig(3), ruckig.InputParameter(3)
    given.current_position, given.target_position = list(map(float, start_mm)), list(map(float, end_mm))
    given.current_velocity = given.current_acceleration = [0.0] * 3
    given.target_velocity = given.target_acceleration = [0.0] * 3
    given.max_velocity = list(limits.max_velocity_mm_s)
    given.max_acceleration = list(limits.max_acceleration_mm_s2)
    given.max_jerk = list(limits.max_jerk_mm_s3)
    given.synchronization = ruckig.Synchronization.Phase
    trajectory = ruckig.Trajectory(3)
    result = otg.calculate(given, trajectory)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise MotionCardError(f"Ruckig found no trajectory from {start_mm} to {end_mm}: {result}")
    return float(trajectory.duration)
