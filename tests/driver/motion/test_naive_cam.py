"""G64 Q, the naive-CAM detector: known answers of LinuxCNC's rule, where a chain ends, and properties
of random programs (every programmed point within Q of its merged move, the path's ends kept)."""

import math

import numpy as np
import pytest

from driver.motion.interpreter import InterpreterSettings, interpret
from driver.motion.moves import LinearMove, MoveKind
from driver.motion.naive_cam import MAX_CHAIN, merge_collinear

MILL = InterpreterSettings(axes=3, machine_name="machine 'mill'")


def merged(text):
    return merge_collinear(interpret(text, MILL, "p.ngc"))


def test_collinear_blocks_become_one_move_with_the_last_line_and_the_chains_feed():
    p = merged("G21 G90 G64 P0.01\nG1 X1 F600\nX2\nX3\nX4\nX5\nM2")
    assert len(p.moves) == 1
    m = p.moves[0]
    assert (m.start, m.end, m.line, m.feed_mm_s) == ((0.0, 0.0, 0.0), (5.0, 0.0, 0.0), 6, 10.0)
    assert (p.naive_cam.chains, p.naive_cam.moves_joined, p.naive_cam.moves_removed) == (1, 5, 4)
    assert p.naive_cam.deviation_max_mm == 0.0


def test_q_defaults_to_p_and_g64_alone_or_q0_joins_nothing():
    zigzag = "".join(f"G1 X{k} Y{0.004 * (k % 2):.3f}\n" for k in range(1, 9))     # 4 um off the line
    assert len(merged("G64 P0.01\nF600\n" + zigzag).moves) == 1                   # Q = P = 10 um
    assert len(merged("G64 P0.01 Q0\nF600\n" + zigzag).moves) == 8
    assert len(merged("G64\nF600\n" + zigzag).moves) == 8
    assert len(merged("G64 P0.01 Q0.003\nF600\n" + zigzag).moves) == 8           # 4 um > Q
    p = merged("G64 P0.001 Q0.005\nF600\n" + zigzag)
    assert len(p.moves) == 1 and 0.0039 < p.naive_cam.deviation_max_mm <= 0.005


def test_q_is_read_in_the_programs_units():
    zigzag = "".join(f"G1 X{k * 0.04:.3f} Y{0.0002 * (k % 2):.4f}\n" for k in range(1, 9))   # 5 um off, inch
    assert len(merged("G20 G64 P0.0001 Q0.0003\nF20\n" + zigzag).moves) == 1             # Q 7.6 um
    assert len(merged("G20 G64 P0.0001 Q0.0001\nF20\n" + zigzag).moves) == 8             # Q 2.5 um


def test_a_point_off_the_line_by_more_than_q_ends_the_chain_there():
    p = merged("G64 P0.01\nG1 X1 F600\nX2\nX3 Y0.05\nX4 Y0.1\nX5 Y0.15\nM2")
    assert [m.end for m in p.moves] == [(2.0, 0.0, 0.0), (5.0, 0.15, 0.0)]
    assert [m.start for m in p.moves] == [(0.0, 0.0, 0.0), (2.0, 0.0, 0.0)]
    assert p.naive_cam.chains == 2 and p.naive_cam.moves_joined == 5


@pytest.mark.parametrize("between,moves", [
    ("G1 X3 F300\n", 2),          # a change of feed: X3 X6 X7 at F300 join
    ("G1 X3 M8\n", 2),            # coolant acts where it is written: X3 starts a chain
    ("G0 X3\n", 3),               # a rapid
    ("G2 X3 I0.5 J0\n", 3),       # an arc
    ("G61\nG1 X3\nG64 P0.01\n", 3),    # exact path, then blending again
    ("G4 P0.1\nG1 X3\n", 2),      # a dwell
])
def test_a_chain_ends_at_anything_but_the_same_straight_feed(between, moves):
    p = merged("G64 P0.01\nG1 X1 F600\nX2\n" + between + "G1 X6\nX7\nM2")
    assert len(p.moves) == moves, [m.line for m in p.moves]
    assert p.moves[0].line == 3 and p.moves[0].end == (2.0, 0.0, 0.0)    # X1 X2 joined before it


def test_a_return_to_the_chains_start_is_not_joined():
    p = merged("G64 P0.01\nG1 X1 F600\nX0\nX1\nM2")
    assert len(p.moves) == 3


def test_a_chain_holds_at_most_max_chain_moves():
    p = merged("G64 P0.01\nF600\n" + "".join(f"G1 X{k * 0.01:.2f}\n" for k in range(1, 251)) + "M2")
    assert [round(m.end[0], 9) for m in p.moves] == [MAX_CHAIN * 0.01, 2 * MAX_CHAIN * 0.01, 2.5]
    assert p.naive_cam.moves_joined == 250


def test_without_q_the_planner_lookahead_of_older_logs_is_what_it_was():
    from driver.motion.gcode import LOOKAHEAD, PLANNER, gcode_text_trajectory
    from driver.motion.rebuild import trajectory_from_params
    from machine.model import load_machine
    mill = load_machine("dyna1007-xyz")
    text = "G21 G64 P0.01\nF1500\n" + "".join(f"G1 X{0.05 * k:.3f} Y{math.sin(0.05 * k / 3):.4f}\n"
                                              for k in range(1, 201)) + "M2\n"
    new = gcode_text_trajectory(mill, text, "c.ngc")
    old = gcode_text_trajectory(mill, text, "c.ngc", planner=LOOKAHEAD)
    assert new.params["planner"] == PLANNER and old.params["planner"] == LOOKAHEAD
    assert len(new.segments) < 20 and len(old.segments) == 200
    assert np.array_equal(trajectory_from_params(mill, old.params).ref_mm, old.ref_mm)
    assert np.array_equal(trajectory_from_params(mill, new.params).ref_mm, new.ref_mm)


def _distance_to_segment(p, a, b):
    p, a, b = (np.asarray(v, float) for v in (p, a, b))
    d = b - a
    t = 0.0 if not d @ d else np.clip((p - a) @ d / (d @ d), 0, 1)
    return float(np.linalg.norm(p - a - t * d))


@pytest.mark.parametrize("seed", range(12))
def test_random_polylines_stay_within_q_of_their_merged_moves(seed):
    rng = np.random.default_rng(seed)
    q = float(rng.choice([0.002, 0.01, 0.05]))
    steps = rng.normal(size=(300, 3)) * rng.choice([0.001, 0.01, 0.1]) + np.array([0.03, 0.0, 0.0])
    points = np.cumsum(steps, axis=0)
    feeds = rng.choice([600, 900], size=300, p=[0.95, 0.05])
    text = f"G21 G90 G64 P0.02 Q{q:g}\n" + "".join(
        f"G1 X{x:.4f} Y{y:.4f} Z{z:.4f} F{f}\n" for (x, y, z), f in zip(points, feeds)) + "M2\n"
    program = interpret(text, MILL, "r.ngc")
    out = merge_collinear(program)
    before, after = program.moves, out.moves
    assert after[0].start == before[0].start and after[-1].end == before[-1].end
    assert out.naive_cam.moves_joined - out.naive_cam.chains == len(before) - len(after)
    for a, b in zip(after, after[1:]):
        assert a.end == b.start                       # still one connected path
    # every programmed end lies within Q of the merged move that covers it
    k = 0
    worst = 0.0
    for m in before:
        while after[k].line < m.line:
            k += 1
        worst = max(worst, _distance_to_segment(m.end, after[k].start, after[k].end))
    assert worst <= q * (1 + 1e-12)
    assert out.naive_cam.deviation_max_mm == pytest.approx(worst, abs=1e-12)
    assert all(isinstance(m, LinearMove) and m.kind is MoveKind.FEED for m in after)
    assert merge_collinear(program) == out          # deterministic
