"""Known answers of the RS274/NGC interpreter (LinuxCNC's rules) and each refusal with its line."""

import math

import numpy as np
import pytest

from driver.motion.interpreter import InterpreterSettings, interpret
from driver.motion.moves import ArcMove, Dwell, LinearMove, MoveKind, PathMode, Pause, Plane
from driver.motion.tool_table import parse_tool_table
from machine.errors import MotionCardError

MILL = InterpreterSettings(axes=3, machine_name="machine 'mill'")


def moves(text, settings=MILL):
    return interpret(text, settings, "p.ngc").moves


def ends(text, settings=MILL):
    return [tuple(round(v, 9) for v in m.end) for m in moves(text, settings)]


def test_motion_is_modal_and_rapids_have_no_feed():
    ms = moves("G0 X1\nY2\nG1 Z-1 F120\nX3")
    assert [m.kind for m in ms] == [MoveKind.RAPID, MoveKind.RAPID, MoveKind.FEED, MoveKind.FEED]
    assert ms[0].feed_mm_s is None and ms[3].feed_mm_s == pytest.approx(2.0)
    assert [m.line for m in ms] == [1, 2, 3, 4]
    assert ends("G0 X1\nY2\nG1 Z-1 F120\nX3")[-1] == (3.0, 2.0, -1.0)


def test_inch_units_and_incremental_distance():
    assert ends("G20 G91 G1 X1 Y-0.5 F10\nX1\nG90 G21 X0") == [(25.4, -12.7, 0.0), (50.8, -12.7, 0.0), (0.0, -12.7, 0.0)]
    m = moves("G20\nG1 X1 F10")[0]
    assert m.feed_mm_s == pytest.approx(25.4 * 10 / 60)


def test_feed_takes_the_units_in_force_before_its_line_as_linuxcnc_executes_it():
    # order of execution: F (step 2) before G20/G21 (step 11), and a units change keeps the feed's speed
    assert moves("G20\nG21 G1 X1 F10")[0].feed_mm_s == pytest.approx(25.4 * 10 / 60)
    assert moves("G20 F10\nG21\nG1 X1")[0].feed_mm_s == pytest.approx(10 / 60)


def test_two_codes_of_one_modal_group_are_refused():
    with pytest.raises(MotionCardError, match=r"p.ngc:2: G1 and G0 are both in the motion group"):
        interpret("G21\nG1 G0 X1", MILL, "p.ngc")
    with pytest.raises(MotionCardError, match="G90 and G91 are both in the distance group"):
        interpret("G90 G91 X1", MILL, "p.ngc")


def test_arc_centre_incremental_by_default_and_absolute_under_g90_1():
    a = moves("G0 X10 Y0\nG3 X0 Y10 I-10 J0 F600")[-1]
    b = moves("G0 X10 Y0\nG90.1 G3 X0 Y10 I0 J0 F600")[-1]
    for arc in (a, b):
        assert isinstance(arc, ArcMove) and arc.center[:2] == (0.0, 0.0)
        assert arc.sweep_rad == pytest.approx(math.pi / 2) and arc.radius_start_mm == pytest.approx(10.0)


@pytest.mark.parametrize("r,sweep", [(10, -math.pi / 2), (-10, -3 * math.pi / 2)])
def test_radius_format_positive_short_negative_long(r, sweep):
    arc = moves(f"G0 X10 Y0\nG2 X0 Y-10 R{r} F600")[-1]
    assert arc.sweep_rad == pytest.approx(sweep) and arc.radius_start_mm == pytest.approx(10.0)
    assert np.allclose(arc.point(1.0), [0.0, -10.0, 0.0])


def test_full_circle_with_turns_and_a_helix():
    arc = moves("G0 X5\nG2 X5 Y0 Z-3 I-5 J0 P3 F300")[-1]
    assert arc.sweep_rad == pytest.approx(-6 * math.pi) and arc.rise_mm == pytest.approx(-3.0)
    assert arc.length_mm == pytest.approx(math.hypot(6 * math.pi * 5, 3))
    mid = arc.point(np.array([0.5]))[0]
    assert mid == pytest.approx([-5.0, 0.0, -1.5], abs=1e-9)          # after 1.5 turns, half-way down
    with pytest.raises(MotionCardError, match="radius format cannot make a full circle"):
        moves("G0 X5\nG2 X5 Y0 R5 F300")


@pytest.mark.parametrize("plane,text,center,normal", [
    ("G18", "G0 X10 Z0\nG18 G3 X0 Z10 I-10 K0 F600", (0.0, 0.0, 0.0), 1),
    ("G19", "G0 Y10 Z0\nG19 G3 Y0 Z10 J-10 K0 F600", (0.0, 0.0, 0.0), 0)])
def test_arcs_in_the_other_planes_turn_counter_clockwise_seen_from_the_normal(plane, text, center, normal):
    arc = moves(text)[-1]
    assert arc.plane is Plane(plane) and arc.center == center and arc.plane.axes[2] == normal
    a, b, _ = arc.plane.axes
    q = arc.point(np.array([0.5]))[0]                          # half-way: 45 deg from the first axis
    start = np.array(arc.start)
    cross = (start[a] * q[b] - start[b] * q[a])                 # (start x mid) along the normal: > 0 for CCW
    assert arc.sweep_rad > 0 and cross > 0


def test_offset_word_of_the_normal_axis_is_refused():
    with pytest.raises(MotionCardError, match=r"p.ngc:2: G2: K is no centre offset in the XY plane"):
        interpret("G0 X1\nG2 X0 Y1 I-1 K0 F100", MILL, "p.ngc")


def test_work_offsets_g10_l2_l20_and_g54_to_g59():
    text = ("G10 L2 P2 X100 Y50 Z-20\nG55 G0 X0 Y0 Z0\nG54 G0 X1\n"
            "G10 L20 P3 X0 Y0\nG56 G0 X5\nG53 G0 X7 Y8\n")
    assert ends(text) == [(100.0, 50.0, -20.0), (1.0, 50.0, -20.0), (6.0, 50.0, -20.0), (7.0, 8.0, -20.0)]
    assert interpret(text, MILL).machine_coordinates


def test_g92_shifts_the_program_and_g92_1_clears_it():
    assert ends("G0 X10\nG92 X0\nG0 X5\nG92.1\nG0 X5") == [(10.0, 0.0, 0.0), (15.0, 0.0, 0.0), (5.0, 0.0, 0.0)]


def test_g28_goes_through_the_named_intermediate_point_to_the_machine_file_position():
    s = InterpreterSettings(axes=3, g28_mm=(-10.0, -20.0, 50.0), g30_mm=(1.0, 2.0, 3.0))
    assert ends("G0 X5 Y5\nG28 Z10", s) == [(5.0, 5.0, 0.0), (5.0, 5.0, 10.0), (5.0, 5.0, 50.0)]
    assert ends("G0 X5 Y5\nG28", s)[-1] == (-10.0, -20.0, 50.0)
    assert ends("G0 X5 Y5\nG30", s)[-1] == (1.0, 2.0, 3.0)
    with pytest.raises(MotionCardError, match="p.ngc:1: G28: the machine file gives no G28 position for axis x"):
        interpret("G28", MILL, "p.ngc")


def test_tool_length_offsets_from_a_linuxcnc_tool_table():
    tools = parse_tool_table("T1 P1 Z+25.5 D6.0 ;end mill\nT2 P2 Z40 D3\n", "tool.tbl")
    assert tools[1].length_mm == 25.5 and tools[1].comment == "end mill" and tools[2].diameter_mm == 3.0
    s = InterpreterSettings(axes=3, tools=tools)
    assert ends("G43 H1 G0 Z0\nG49 G0 Z0\nT2 M6\nG43 G0 Z10\nG43.1 Z-1\nG0 Z0", s) == [
        (0.0, 0.0, 25.5), (0.0, 0.0, 0.0), (0.0, 0.0, 50.0), (0.0, 0.0, -1.0)]
    with pytest.raises(MotionCardError, match=r"p.ngc:1: G43 H7: tool 7 is not in the tool table \(tools: 1, 2\)"):
        interpret("G43 H7\nG0 X1", s, "p.ngc")
    p = interpret("G0 Z5\nG43 H1\nG0 Z0", MILL, "p.ngc")
    assert p.moves[1].end == (0.0, 0.0, 0.0)                   # without a table every length is 0
    assert p.warnings == ("p.ngc: no tool table (--tools FILE): every tool length is 0",)


@pytest.mark.parametrize("text,match", [
    ("T1 P1 Z1\nT1 Z2", "tool.tbl:2: tool T1 is listed twice"), ("P1 Z1", "tool.tbl:1: every tool line needs T"),
    ("T1 Z1 K3", "tool.tbl:1: cannot read 'K3'")])
def test_tool_table_errors_name_the_line(text, match):
    with pytest.raises(MotionCardError, match=match):
        parse_tool_table(text, "tool.tbl")


def test_g81_g98_returns_to_the_start_level_and_g99_to_r():
    g98 = ends("G0 Z10\nG98 G81 X5 Y5 Z-2 R1 F100\nX6\nG80")
    assert g98 == [(0.0, 0.0, 10.0), (5.0, 5.0, 10.0), (5.0, 5.0, 1.0), (5.0, 5.0, -2.0), (5.0, 5.0, 10.0),
                   (6.0, 5.0, 10.0), (6.0, 5.0, 1.0), (6.0, 5.0, -2.0), (6.0, 5.0, 10.0)]
    g99 = ends("G0 Z10\nG99 G81 X5 Y5 Z-2 R1 F100\nX6")
    assert g99[4] == (5.0, 5.0, 1.0) and g99[-1] == (6.0, 5.0, 1.0)
    kinds = [m.kind for m in moves("G0 Z10\nG98 G81 X5 Y5 Z-2 R1 F100")]
    assert kinds == [MoveKind.RAPID, MoveKind.RAPID, MoveKind.RAPID, MoveKind.FEED, MoveKind.RAPID]


def test_g82_dwells_at_the_bottom_and_g83_pecks():
    blocks = interpret("G0 Z5\nG82 X1 Z-1 R1 P0.5 F60", MILL).blocks
    dwell = [b for b in blocks if isinstance(b, Dwell)]
    assert dwell == [Dwell(0.5, 2)] and blocks[blocks.index(dwell[0]) - 1].end[2] == -1.0
    z = [e[2] for e in ends("G0 Z5\nG83 X1 Z-7 R1 Q3 F60")]
    # G0 Z5, over the hole at 5, rapid to R, feed 1 -> -2, back to R, down to -2 + 0.254, feed to -5, back, down, feed to -7, back to 5
    assert z == pytest.approx([5.0, 5.0, 1.0, -2.0, 1.0, -1.746, -5.0, 1.0, -4.746, -7.0, 5.0])


def test_incremental_cycle_repeats_with_l():
    # LinuxCNC's example: from (1, 2, 3), G91 G98 G81 X4 Y5 Z-0.6 R1.8 L3: R at 4.8, bottom 4.2, holes 4, 5 apart
    holes = [m.end for m in moves("G0 X1 Y2 Z3\nG91 G98 G81 X4 Y5 Z-0.6 R1.8 L3 F100")
             if m.kind is MoveKind.FEED]
    assert [tuple(round(v, 9) for v in h) for h in holes] == [(5.0, 7.0, 4.2), (9.0, 12.0, 4.2), (13.0, 17.0, 4.2)]


@pytest.mark.parametrize("text,match", [
    ("G81 X1 Z1 R0 F100", "the R level .* is below the bottom"), ("G83 X1 Z-1 R1 F100", "G83 needs Q"),
    ("G81 X1 F100", "G81 needs Z and R")])
def test_cycle_errors(text, match):
    with pytest.raises(MotionCardError, match=match):
        moves(text)


def test_path_control_and_pauses_and_events():
    p = interpret("%\nO1000 (a program number)\nN10 G61 G1 X1 F60\nN20 G64 P0.02 Q0.01 X2\nG61.1 X3\n"
                  "M1\nS2000 M3\nG1 X4 ; cut\nM0\nM30\nG1 X99\n%\nG1 X100", MILL, "p.ngc")
    ms = p.moves
    assert [m.blending.mode for m in ms] == [PathMode.EXACT_PATH, PathMode.BLEND, PathMode.EXACT_STOP,
                                            PathMode.EXACT_STOP]
    assert ms[1].blending.tolerance_mm == 0.02 and ms[1].blending.naive_cam_mm == 0.01
    assert [b for b in p.blocks if isinstance(b, Pause)] == [Pause("M1", 6), Pause("M0", 9)]
    assert [(e.line, e.word) for e in p.events] == [(7, "S"), (7, "M3")]
    assert p.end_line == 10 and ends("G1 X1 F60\nM2\nG1 X5") == [(1.0, 0.0, 0.0)]


@pytest.mark.parametrize("text,match", [
    ("G1 X1 F100\nO100 sub", r"p.ngc:2: O-word control flow 'O100 sub' is not supported"),
    ("G1 X[1+2] F100", r"p.ngc:1: expressions \(\[...\]\) are not supported"),
    ("#1=5\nG1 X#1 F100", r"p.ngc:1: parameters \(#\) are not supported"),
    ("G41 D1\nG1 X1 F100", r"p.ngc:1: G41: cutter radius compensation \(G41/G42\) is not supported"),
    ("G33 Z-1 K1", "p.ngc:1: G33: spindle-synchronized motion needs a spindle"),
    ("G76 P1 Z-1", "p.ngc:1: G76: threading cycles need a spindle"),
    ("G5 X1 Y1 I1 J1 P1 Q1", r"p.ngc:1: G5: cubic splines"),
    ("G7\n", "p.ngc:1: G7: lathe diameter mode"),
    ("G1 X1 F100\nM100", "p.ngc:2: M100 is not supported; supported: M0 M1 M2 M30"),
    ("G1 X1 A2 F100", "p.ngc:1: word A2: the axes are X Y Z"),
    ("/G1 X1 F100", "p.ngc:1: block delete"),
    ("G1 X1 (open comment", "p.ngc:1: comment '\\(' not closed"),
    ("G12 X1", "p.ngc:1: G12 is not supported; supported: G0 G1"),
    ("G1 X1", "p.ngc:1: G1 before any feed F"), ("X1", "axis words without a motion mode"),
    ("G92 G1 X1 F10", "G92 and G1 both use the axis words"),
    ("G1 X1 I5 F10", r"p.ngc:1: I5 with nothing on its line to use it"),
    ("G0 X1 H2", "H2 with nothing on its line to use it"), ("G1 X1 F10 P2", "P2 with nothing")])
def test_refusals_name_file_line_and_word(text, match):
    with pytest.raises(MotionCardError, match=match):
        interpret(text, MILL, "p.ngc")


def test_a_two_axis_machine_refuses_z_and_its_cycles():
    two = InterpreterSettings(axes=2, machine_name="machine 'dyna1007'")
    with pytest.raises(MotionCardError, match="p.ngc:2: Z-1: machine 'dyna1007' has 2 axes"):
        interpret("G1 X1 F100\nG1 Z-1", two, "p.ngc")
    assert [type(m) for m in interpret("G1 X1 F100\nG3 X0 Y1 I-1", two).moves] == [LinearMove, ArcMove]


def test_same_text_same_moves():
    text = "G0 X1 Y1\nG2 X3 Y1 R1 Z-1 F300\nG83 X5 Z-4 R1 Q1.5\n"
    assert interpret(text, MILL) == interpret(text, MILL)
