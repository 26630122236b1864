"""The look-ahead planner: limits on every tick, the tolerance kept, near the bound, deterministic."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from driver.motion.interpreter import InterpreterSettings, interpret
from driver.motion.path_arrays import path_arrays
from driver.motion.planner import PlannerLimits, plan_program, time_optimal_bound_s
from machine.errors import MotionCardError

LIMITS = PlannerLimits(1e-3, (200.0, 200.0, 100.0), (2000.0, 2000.0, 1500.0), (1e5, 1e5, 8e4))
MILL = InterpreterSettings(axes=3)


def plan(text, limits=LIMITS):
    return plan_program(interpret(text, MILL, "p.ngc"), limits)


def peaks(ref, dt=1e-3):
    return [np.abs(np.diff(ref, n=o, axis=0)).max(axis=0) / dt ** o for o in (1, 2, 3)]


def assert_within_limits(p, limits=LIMITS):
    for peak, limit in zip(peaks(p.ref_mm), (limits.max_velocity_mm_s, limits.max_acceleration_mm_s2,
                                            limits.max_jerk_mm_s3)):
        assert np.all(peak <= np.array(limit) * (1 + 1e-6)), (peak, limit)


def deviation(p):
    geo = path_arrays(p.moves)
    # distance of every tick to the nearest programmed block (all of them: no window assumed)
    out = np.full(p.ticks, np.inf)
    for k in range(len(p.moves)):
        out = np.minimum(out, geo.distance(p.ref_mm, np.full(p.ticks, k)))
    return out


CORNERS = """G21 G90 G64 P0.02
G0 X0 Y0 Z5
G1 Z0 F600
G1 X20 F3000
G1 Y10
G3 X10 Y20 I-10 J0
G2 X0 Y10 R10 Z-1
G1 X0 Y0
M2
"""


def test_corners_and_arcs_stay_within_limits_and_tolerance():
    p = plan(CORNERS)
    assert_within_limits(p)
    assert deviation(p).max() <= 0.02 * (1 + 1e-6)
    assert np.allclose(p.ref_mm[0], 0.0) and np.allclose(p.ref_mm[-1], [0.0, 0.0, -1.0], atol=1e-12)
    # the corners are blended, not stopped at: the reference never stands still between the ends
    speed = np.linalg.norm(np.diff(p.ref_mm, axis=0), axis=1)
    moving = np.flatnonzero(speed > 0)
    assert np.all(speed[moving[0] + 60:moving[-1] - 60] > 0)


def test_exact_path_passes_every_vertex_within_a_micrometre():
    p = plan("G21 G61\nG1 X10 F3000\nY10\nX0\nY0\nM2")
    assert_within_limits(p)
    d = deviation(p)
    assert d.max() <= 1e-3
    for vertex in ([10, 0, 0], [10, 10, 0], [0, 10, 0]):
        assert np.linalg.norm(p.ref_mm - vertex, axis=1).min() < 1e-9


def test_a_looser_tolerance_is_faster_and_uses_it():
    tight = plan("G21 G64 P0.005\nG1 X10 F3000\nY10\nX0\nY0\nM2")
    loose = plan("G21 G64 P0.05\nG1 X10 F3000\nY10\nX0\nY0\nM2")
    assert loose.ticks < tight.ticks
    assert 0.01 < deviation(loose).max() <= 0.05 * (1 + 1e-6)
    assert deviation(tight).max() <= 0.005 * (1 + 1e-6)


def test_short_blocks_on_a_smooth_curve_do_not_stop_and_come_near_the_bound():
    lines = ["G21 G64 P0.01 F1500"] + [f"G1 X{0.025 * k:.4f} Y{2 * math.sin(0.025 * k / 3):.4f}"
                                       for k in range(1, 2001)]
    prog = interpret("\n".join(lines), MILL)
    p = plan_program(prog, LIMITS)
    assert_within_limits(p)
    bound = time_optimal_bound_s(prog, LIMITS)
    assert bound <= p.ticks * 1e-3 <= 1.05 * bound
    assert p.ticks * 1e-3 < 0.2 * 2000 * 0.01       # rest-to-rest would stop 2000 times (>= 10 ms each)


def test_dwell_holds_and_the_time_bound_counts_it():
    p0 = plan("G21 G1 X10 F600\nG1 X20\nM2")
    p1 = plan("G21 G1 X10 F600\nG4 P0.5\nG1 X20\nM2")
    assert p1.ticks - p0.ticks >= 500
    at = np.flatnonzero(np.all(np.abs(p1.ref_mm - [10, 0, 0]) < 1e-12, axis=1))
    assert at.size >= 500


def test_pauses_are_reported_at_the_point_they_stand():
    p = plan("G21 G1 X10 F600\nM0\nG1 X20\nM2")
    assert [c for _, c in p.pauses] == ["M0"]
    tick = p.pauses[0][0]
    assert np.allclose(p.ref_mm[tick], [10, 0, 0], atol=1e-9)


def test_planning_is_deterministic():
    a, b = plan(CORNERS), plan(CORNERS)
    assert np.array_equal(a.ref_mm, b.ref_mm) and a.limited_by == b.limited_by


def test_bad_limits_are_refused():
    with pytest.raises(MotionCardError, match="axis y: max_jerk_mm_s3 0.0 must be a finite number > 0"):
        PlannerLimits(1e-3, (1, 1, 1), (1, 1, 1), (1, 0.0, 1))


@st.composite
def programs(draw):
    n = draw(st.integers(2, 8))
    tol = draw(st.sampled_from([0.005, 0.02, 0.05]))
    lines = [f"G21 G90 G64 P{tol}", f"F{draw(st.sampled_from([300, 1500, 6000]))}"]
    for _ in range(n):
        x, y, z = (round(draw(st.floats(-20, 20)), 3) for _ in range(3))
        kind = draw(st.sampled_from(["G0", "G1", "G2", "G3", "G61", "G4"]))
        if kind in ("G2", "G3"):
            lines.append(f"{kind} X{x} Y{y} Z{z} R{draw(st.sampled_from([-30, 30]))}")
        elif kind == "G61":
            lines.append(f"G61 G1 X{x} Y{y}\nG64 P{tol}")
        elif kind == "G4":
            lines.append("G4 P0.05")
        else:
            lines.append(f"{kind} X{x} Y{y} Z{z}")
    return "\n".join(lines) + "\nM2\n", tol


@pytest.mark.slow
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs())
def test_random_programs_keep_every_limit_and_the_tolerance(case):
    text, tol = case
    try:
        prog = interpret(text, MILL)
    except MotionCardError:                      # an R arc that cannot join its points, or no moves
        return
    p = plan_program(prog, LIMITS)
    assert_within_limits(p)
    assert deviation(p).max() <= tol * (1 + 1e-6)
    assert p.ticks * 1e-3 >= time_optimal_bound_s(prog, LIMITS)


def test_a_rapid_into_a_slow_feed_that_the_first_repairs_cannot_plan_is_planned_within_every_limit():
    # found by the random programs above: the rapid's deceleration meets the feed's ramp in the
    # filters' window and y's jerk stays 6 % over its limit however slow the corner gets; the first
    # repairs (what every recorded plan used) find no plan, the wider ones slow the ramps too
    text = "G21 G90 G64 P0.005\nF300\nG0 X0.0 Y-3.0 Z0.0\nG1 X0.0 Y-8.0 Z2.0\nM2\n"
    prog = interpret(text, MILL)
    p = plan_program(prog, LIMITS)
    assert_within_limits(p)
    assert deviation(p).max() <= 0.005 * (1 + 1e-6)
    assert p.ticks * 1e-3 >= time_optimal_bound_s(prog, LIMITS)
    assert np.allclose(p.ref_mm[-1], [0.0, -8.0, 2.0], atol=1e-9)
