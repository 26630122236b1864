"""Our planner bracketed by the field's reference planners, which nobody here wrote: TOPP-RA's
time-optimal traversal of our own planned path lies between our time-optimal bound and our cycle
time, and no rest-to-rest move of ours beats Ruckig's jerk-limited optimum."""

from pathlib import Path

import numpy as np
import pytest

from driver.analysis.reference_planners import _require, ruckig_time_s, toppra_time_s
from driver.motion.gcode import interpret_for, planner_limits
from driver.motion.planner import plan_program, time_optimal_bound_s
from driver.motion.tool_table import parse_tool_table
from machine.errors import MotionCardError
from machine.model import load_machine

EXAMPLES = Path(__file__).resolve().parents[3] / "examples" / "gcode"
MILL = load_machine("dyna1007-xyz")
LIMITS = planner_limits(MILL)
GRID_MARGIN = 0.002      # TOPP-RA holds its constraints at grid points 0.05 mm apart: its time is that close


@pytest.mark.parametrize("name", [pytest.param("drill.ngc", marks=pytest.mark.slow), "planes_inch.ngc"])
def test_toppra_on_our_path_lies_between_our_bound_and_our_cycle_time(name):
    tools = parse_tool_table((EXAMPLES / "tools.tbl").read_text())
    program = interpret_for(MILL, (EXAMPLES / name).read_text(), name, tools)
    plan = plan_program(program, LIMITS)
    theirs = toppra_time_s(program, plan, LIMITS)
    bound, ours = time_optimal_bound_s(program, LIMITS), plan.ticks * LIMITS.period_s
    assert bound <= theirs.time_s * (1 + GRID_MARGIN)
    assert theirs.time_s <= ours
    assert ours <= 1.15 * theirs.time_s                 # what jerk limiting costs on this path, at most


@pytest.mark.parametrize("end", [(0.1, 0, 0), (1, 1, 0), (10, 0, 0), (30, 30, 30), (0, 0, -120)])
def test_no_rest_to_rest_move_of_ours_beats_ruckigs_jerk_limited_optimum(end):
    x, y, z = end
    text = f"G21 G90 G61.1\nG1 X{x} Y{y} Z{z} F24000\nM2\n"
    plan = plan_program(interpret_for(MILL, text, "move.ngc"), LIMITS)
    moving = np.flatnonzero(np.linalg.norm(np.diff(plan.ref_mm, axis=0), axis=1) > 1e-9)
    ours = (moving[-1] - moving[0] + 1) * LIMITS.period_s
    theirs = ruckig_time_s((0, 0, 0), end, LIMITS)
    assert theirs - LIMITS.period_s <= ours <= 1.7 * theirs


def test_a_missing_reference_planner_is_one_line_naming_it():
    with pytest.raises(MotionCardError, match=r"'no_such_planner' is not installed: pip install"):
        _require("no_such_planner")
