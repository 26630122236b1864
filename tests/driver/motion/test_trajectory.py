import math

import numpy as np
import pytest

from driver.motion.gcode import EXACT_STOP, PLANNER, gcode_text_trajectory, parse_gcode
from driver.motion.paths import Arc, Line
from driver.motion.trajectory import circle_test, path_trajectory, ramp_profile
from machine.errors import MotionCardError
from machine.model import load_machine

M = load_machine()


def test_ramp_profile_respects_feed_and_acceleration():
    s, v = ramp_profile(100.0, 80.0, 2000.0, 1e-3)
    vel = np.diff(s) / 1e-3
    acc = np.diff(vel) / 1e-3
    assert v == 80.0 and s[0] == 0.0 and s[-1] == pytest.approx(100.0)
    assert vel.max() <= 80.0 + 1e-9 and np.abs(acc).max() <= 2000.0 * 1.01
    short, vpeak = ramp_profile(1.0, 80.0, 2000.0, 1e-3)
    assert vpeak < 80.0 and short[-1] == pytest.approx(1.0)


@pytest.mark.parametrize("direction", ["ccw", "cw"])
def test_circle_starts_at_origin_at_rest_and_measures_only_at_feed(direction):
    t = circle_test(M, 30.0, 5000.0, direction)
    ref = t.ref_mm
    assert np.allclose(ref[0], 0.0, atol=1e-12)
    r = np.linalg.norm(ref[:, :2] - np.array(t.circle.center), axis=1)
    assert np.allclose(r, 30.0, atol=1e-9)                       # the whole path lies on the circle
    speed = np.linalg.norm(np.diff(ref, axis=0), axis=1) / 1e-3
    m = t.measured[1:]
    assert np.allclose(speed[m], 5000 / 60, rtol=1e-6)           # constant feed where measured
    ang = np.unwrap(np.arctan2(ref[t.measured, 1] - t.circle.center[1], ref[t.measured, 0] - t.circle.center[0]))
    assert abs(ang[-1] - ang[0]) == pytest.approx(2 * math.pi, rel=2e-3)
    assert np.sign(ang[-1] - ang[0]) == (1 if direction == "ccw" else -1)
    assert not t.measured[0] and not t.measured[-1]              # lead-in and lead-out excluded


def test_circle_refuses_impossible_requests():
    with pytest.raises(MotionCardError, match="centripetal"):
        circle_test(M, 1.0, 5000.0)
    with pytest.raises(MotionCardError, match="feed"):
        circle_test(M, 30.0, 50000.0)
    with pytest.raises(MotionCardError, match="radius"):
        circle_test(M, -1.0, 600.0)


def test_contour_error_of_a_circle_is_signed_radial():
    t = circle_test(M, 30.0, 600.0)
    c = np.array(t.circle.center)
    p = c + np.array([[30.01, 0.0], [0.0, 29.99]])
    assert np.allclose(t.contour_error_mm(p), [0.01, -0.01])


GCODE = """
(a square with a rounded corner)
G21 G90
G0 X0 Y0
G1 X20 F1200 ; a line
G1 Y10
G3 X10 Y20 I-10 J0     (quarter arc, centre by offset)
G2 X0 Y10 R10
G1 X0 Y0
M30
G1 X99 (after the end: ignored)
"""


def test_gcode_subset_parses_lines_and_arcs():
    moves = parse_gcode(GCODE, M)
    kinds = [type(s).__name__ for s, _ in moves]
    assert kinds == ["Line", "Line", "Arc", "Arc", "Line"]
    arc = moves[2][0]
    assert arc.center == (10.0, 10.0) and arc.radius == pytest.approx(10.0) and arc.sweep > 0
    cw = moves[3][0]
    assert cw.sweep < 0 and cw.radius == pytest.approx(10.0)
    assert moves[0][1] == pytest.approx(20.0)                    # F1200 mm/min


@pytest.mark.parametrize("text,match", [
    ("G1 X1", "before any feed"), ("G20\n", "no moves"),
    ("G1 X1 Z2 F100", r"part.ngc:1: Z2: machine 'DYNA 1007' has 2 axes \(x, y\); Z needs a third axis"),
    ("G18\n", "needs a third axis"), ("G2 X10 Y0 F100", "needs I J K or R"),
    ("G2 X10 Y0 I3 F100", "off the circle"), ("G1 X1 X2 F100", "X given twice"), ("G1 X1 @ F100", "cannot read"),
    ("G1 X1 F100\nM0\nG1 X2", "part.ngc:2: M0 \\(pause\\) is not run by this planner"),
    ("G53 G0 X1", "machine coordinates")])
def test_gcode_errors_name_the_line(text, match):
    with pytest.raises(MotionCardError, match=match):
        parse_gcode(text, M, "part.ngc")


def test_gcode_incremental_inch_program_is_the_same_path_as_its_absolute_mm_twin():
    inch = parse_gcode("G20 G91\nG1 X1 Y0.5 F10\nG3 X-1 Y1 I-1 J0\nM2", M)
    mm = parse_gcode("G21 G90\nG1 X25.4 Y12.7 F254\nG3 X0 Y38.1 I-25.4 J0\nM2", M)
    assert [type(s) for s, _ in inch] == [type(s) for s, _ in mm] == [Line, Arc]
    assert np.allclose(inch[0][0].end, mm[0][0].end) and inch[0][1] == pytest.approx(mm[0][1])
    assert inch[1][0].center == pytest.approx(mm[1][0].center) and inch[1][0].radius == pytest.approx(25.4)


def test_gcode_dwell_holds_the_axes_for_its_time():
    plain = gcode_text_trajectory(M, "G1 X10 F600\nG1 X0\nM2", planner=EXACT_STOP)
    dwelled = gcode_text_trajectory(M, "G1 X10 F600\nG4 P0.25\nG1 X0\nM2", planner=EXACT_STOP)
    assert dwelled.ticks - plain.ticks == 250
    at_end = np.flatnonzero(np.abs(dwelled.ref_mm[:, 0] - 10.0) < 1e-12)
    assert at_end.size >= 250


def test_gcode_equipment_words_are_a_warning_not_a_move():
    t = gcode_text_trajectory(M, "S1000 M3 M8\nT2 M6\nG1 X10 F600\nM5 M9\nM2")
    assert t.params["warnings"] == ["<gcode>: 7 word(s) for equipment this machine does not drive "
                                    "(M3 M5 M6 M8 M9 S T) recorded as events, not executed"]
    assert "warnings" not in gcode_text_trajectory(M, "G1 X10 F600\nM2").params


def test_path_trajectory_respects_axis_limits():
    moves = [(Line((0, 0), (100, 50)), 1e6), (Arc((100, 60), 10, -math.pi / 2, math.pi), 1e6)]
    t = path_trajectory(M, moves, "test")
    v = np.diff(t.ref_mm, axis=0) / 1e-3
    assert np.abs(v).max() <= M.axes[0].limits.max_velocity_mm_s * 1.001
    acc = np.diff(v, axis=0) / 1e-3
    assert np.abs(acc).max() <= M.axes[0].limits.max_acceleration_mm_s2 * 1.05
    on_path = t.contour_error_mm(t.ref_mm)
    assert np.max(on_path) < 1e-9


def test_contour_error_of_some_ticks_uses_those_ticks_segments():
    """The log writer asks for one tick at a time: row i is tick ticks[i] (before, one position was set
    against every tick's segment index and the writer crashed on any non-circle trajectory)."""
    moves = [(Line((0, 0), (50, 0)), 100.0), (Line((50, 0), (50, 50)), 100.0)]
    t = path_trajectory(M, moves, "test")
    k = int(np.argmax(t.segment_index == 1)) + 200            # on the second line
    p = t.ref_mm[k] + np.array([-0.01, 0.0] + [0.0] * (t.ref_mm.shape[1] - 2))
    assert t.contour_error_mm(p[None, :], np.array([k]))[0] == pytest.approx(0.01)
    assert t.contour_error_mm(t.ref_mm[:k]).shape == (k,)     # fewer rows than ticks: the first ones


def test_planned_gcode_follows_the_program_within_the_limits_and_its_reference_is_the_path():
    t = gcode_text_trajectory(M, "G21 G64 P0.02\nG1 X20 F3000\nY10\nG3 X10 Y20 I-10 J0\nG1 X0 Y0\nM2", "p.ngc")
    assert t.params["planner"] == PLANNER and t.path_is_reference and t.lines == [2, 3, 4, 5]
    v = np.diff(t.ref_mm, axis=0) / 1e-3
    a = np.diff(v, axis=0) / 1e-3
    j = np.diff(a, axis=0) / 1e-3
    assert np.abs(v).max() <= 200.0 and np.abs(a).max() <= 2000.0 * (1 + 1e-6) and np.abs(j).max() <= 1e5 * (1 + 1e-6)
    assert np.max(t.contour_error_mm(t.ref_mm)) < 1e-9             # the reference is on its own path
    off = t.ref_mm.copy()
    off[:, 1] += 0.01                                               # 10 um off in y
    e = t.contour_error_mm(off)
    assert 0.0 <= e.min() and e.max() <= 0.01 + 1e-9 and np.median(e) > 0.002


def test_a_pause_ends_the_planned_run_where_it_stands():
    t = gcode_text_trajectory(M, "G1 X10 F600\nM0 (check the part)\nG1 X20\nM2", "p.ngc")
    assert t.params["paused"] == {"code": "M0", "line": 2} and "paused at M0 (line 2)" in t.description
    assert np.allclose(t.ref_mm[-1], [10.0, 0.0]) and t.ref_mm[:, 0].max() <= 10.0 + 1e-9


def test_a_log_of_before_the_look_ahead_planner_is_rebuilt_with_its_exact_stop_planner():
    from driver.motion.rebuild import trajectory_from_params
    text = "G21 G90\nG1 X10 Y5 F600\nG2 X20 Y5 R5\nM2\n"
    old = trajectory_from_params(M, {"kind": "gcode", "text": text, "source": "part.ngc"})   # no "planner": then
    assert np.array_equal(old.ref_mm, gcode_text_trajectory(M, text, "part.ngc", planner=EXACT_STOP).ref_mm)
    new = gcode_text_trajectory(M, text, "part.ngc")
    assert np.array_equal(trajectory_from_params(M, new.params).ref_mm, new.ref_mm)
    assert not np.array_equal(old.ref_mm[:min(old.ticks, new.ticks)], new.ref_mm[:min(old.ticks, new.ticks)])


def _with_g28(machine, g28, g30=None):
    from dataclasses import replace
    axes = tuple(replace(a, g28_mm=g28[i], g30_mm=None if g30 is None else g30[i]) for i, a in enumerate(machine.axes))
    return replace(machine, axes=axes)


def test_a_program_in_machine_coordinates_is_planned_from_where_the_axes_stand_and_not_shifted():
    from driver.motion.rebuild import trajectory_from_params
    m = _with_g28(M, (-50.0, 20.0))
    text = "G21 G90\nG1 X10 F1200\nG53 G0 X-5 Y5\nG28\nM2"
    with pytest.raises(MotionCardError, match="p.ngc: G53/G28/G30 address machine coordinates: the run needs where"):
        gcode_text_trajectory(m, text, "p.ngc")
    t = gcode_text_trajectory(m, text, "p.ngc", start_mm=[3.0, -2.0])
    assert t.params["absolute"] and t.params["start_mm"] == [3.0, -2.0]
    assert np.allclose(t.ref_mm[0], [3.0, -2.0])             # where the axes stand, in machine coordinates
    path = t.ref_mm[:, 0]
    assert path.max() == pytest.approx(10.0, abs=m.path_tolerance_mm)   # G1 X10: machine 10 (G54: machine zero), blended
    assert np.allclose(t.ref_mm[-1], [-50.0, 20.0])           # G28: the machine file's position
    again = trajectory_from_params(m, t.params)               # replay --check rebuilds it the same
    assert np.array_equal(again.ref_mm, t.ref_mm)
    with pytest.raises(MotionCardError, match="p.ngc:2: G30: the machine file gives no G30 position for axis x"):
        gcode_text_trajectory(m, "G21\nG30\nM2", "p.ngc", start_mm=[0.0, 0.0])
    plain = gcode_text_trajectory(m, "G21 G1 X10 F1200\nM2", "p.ngc")
    assert "absolute" not in plain.params and "start_mm" not in plain.params


def test_a_tool_table_is_recorded_so_that_a_replay_rebuilds_the_same_lengths():
    from driver.motion.rebuild import trajectory_from_params
    from driver.motion.tool_table import parse_tool_table
    xyz = load_machine("dyna1007-xyz")
    tools = parse_tool_table("T1 P1 Z12.5 D6 ;end mill\nT2 P2 Z-3 D3\n")
    text = "G21 G90 G43 H1\nG1 X10 Z-1 F1200\nG43 H2\nG1 Z2\nM2"
    t = gcode_text_trajectory(xyz, text, "p.ngc", tools=tools)
    again = trajectory_from_params(xyz, t.params)
    assert np.array_equal(again.ref_mm, t.ref_mm)
    assert not np.array_equal(gcode_text_trajectory(xyz, text, "p.ngc").ref_mm, t.ref_mm)
