"""What a plan of a part program is: its cycle time against the bound and the exact-stop plan, its
peaks against every axis's limits, how far it leaves the programmed path, what limits its feed.

Pure: ``motioncard plan`` prints and plots what this returns.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np

from driver.motion.moves import ArcMove, Blending, LinearMove, MoveKind, PathMode, Program
from driver.motion.path_arrays import path_arrays
from driver.motion.planner import Plan, PlannerLimits, path_distance, plan_program, time_optimal_bound_s

SLOWEST_SHOWN = 5


def exact_stop_program(program: Program) -> Program:
    """The same program with every move an exact stop (G61.1): rest-to-rest, as before look-ahead."""
    stop = Blending(PathMode.EXACT_STOP)
    blocks = tuple(replace(b, blending=stop) if isinstance(b, (LinearMove, ArcMove)) else b for b in program.blocks)
    return replace(program, blocks=blocks)


def planned_deviation_mm(plan: Plan) -> np.ndarray:
    """Per tick, the distance of the planned reference to the programmed blocks near it."""
    geo = path_arrays(plan.moves)
    w = sum(plan.filter_ticks)
    block = plan.block
    lo = np.concatenate([np.full(w, block[0]), block[:-w]])[:block.size]
    hi = np.concatenate([block[w:], np.full(w, block[-1])])[:block.size]
    return path_distance(plan.ref_mm, geo, lo, hi)


def analyse_plan(program: Program, plan: Plan, limits: PlannerLimits, axes: int = 3, exact: Plan | None = None) -> dict:
    """The plan's figures (JSON-ready); ``axes``: how many of x y z the machine has; ``exact``: the
    exact-stop plan of the same program (planned here if not given)."""
    dt = limits.period_s
    names = "xyz"[:axes]
    ref = plan.ref_mm
    peaks = {}
    for i, name in enumerate(names):
        col = ref[:, i]
        v = np.abs(np.diff(col)) / dt
        a = np.abs(np.diff(col, 2)) / dt ** 2
        j = np.abs(np.diff(col, 3)) / dt ** 3
        peaks[name] = {
            "velocity_mm_s": float(v.max(initial=0.0)), "velocity_limit_mm_s": limits.max_velocity_mm_s[i],
            "acceleration_mm_s2": float(a.max(initial=0.0)), "acceleration_limit_mm_s2": limits.max_acceleration_mm_s2[i],
            "jerk_mm_s3": float(j.max(initial=0.0)), "jerk_limit_mm_s3": limits.max_jerk_mm_s3[i],
        }
    cycle_s = plan.ticks * dt
    bound_s = time_optimal_bound_s(program, limits)
    exact = exact if exact is not None else plan_program(exact_stop_program(program), limits)
    deviation = planned_deviation_mm(plan)
    feeds = [m.feed_mm_s if m.kind is MoveKind.FEED else None for m in plan.moves]
    slow = []
    for k, (m, limit, why) in enumerate(zip(plan.moves, plan.speed_limit_mm_s, plan.limited_by)):
        if feeds[k] is not None and limit < feeds[k] * (1 - 1e-9):
            slow.append((limit / feeds[k], k))
    slow.sort()
    return {
        "source": program.source, "moves": len(plan.moves), "lines": len(set(plan.lines)),
        "cycle_time_s": cycle_s, "time_optimal_bound_s": bound_s, "ratio_to_bound": cycle_s / bound_s if bound_s else None,
        "exact_stop_cycle_time_s": exact.ticks * dt,
        "peaks": peaks,
        "path_deviation_max_mm": float(deviation.max()),
        "tolerance_mm": limits.default_tolerance_mm,
        "limited_by": dict(Counter(plan.limited_by)),
        "corners": {"blended": int(np.sum(plan.corner_mm_s[:-1] > 0)), "exact_stops": int(np.sum(plan.corner_mm_s <= 0))},
        "slowest": [{"line": plan.lines[k], "move": k + 1, "planned_mm_min": float(plan.speed_limit_mm_s[k] * 60),
                     "programmed_mm_min": float(feeds[k] * 60), "limited_by": plan.limited_by[k]}
                    for _, k in slow[:SLOWEST_SHOWN]],
        "filter_ms": [t * dt * 1e3 for t in plan.filter_ticks], "check_passes": plan.passes,
        "pauses": [{"code": code, "tick": tick} for tick, code in plan.pauses],
        "events": len(program.events), "warnings": list(program.warnings),
        "naive_cam": _naive_cam(program),
    }


def _naive_cam(program: Program) -> dict | None:
    """What G64 Q's detector joined (None: the program was planned without it)."""
    merge = program.naive_cam
    if merge is None:
        return None
    return {"chains": merge.chains, "moves_joined": merge.moves_joined, "moves_removed": merge.moves_removed,
            "deviation_max_mm": merge.deviation_max_mm}
