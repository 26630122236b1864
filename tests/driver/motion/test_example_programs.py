"""The example part programs (examples/gcode): each plans on the three-axis machine within every
axis's limits and its tolerance, and near the time-optimal bound."""

from pathlib import Path

import numpy as np
import pytest

from driver.analysis.plan_analysis import analyse_plan
from driver.motion.gcode import interpret_for, planner_limits
from driver.motion.planner import plan_program
from driver.motion.tool_table import parse_tool_table
from machine.model import load_machine

EXAMPLES = Path(__file__).resolve().parents[3] / "examples" / "gcode"
MILL = load_machine("dyna1007-xyz")
TOOLS = parse_tool_table((EXAMPLES / "tools.tbl").read_text(), "tools.tbl")


@pytest.mark.parametrize("name", sorted(p.name for p in EXAMPLES.glob("*.ngc")))
def test_example_plans_within_its_limits_and_tolerance(name):
    program = interpret_for(MILL, (EXAMPLES / name).read_text(), name, TOOLS)
    limits = planner_limits(MILL)
    plan = plan_program(program, limits)
    out = analyse_plan(program, plan, limits)
    for axis, peak in out["peaks"].items():
        for what, limit in (("velocity_mm_s", "velocity_limit_mm_s"), ("acceleration_mm_s2", "acceleration_limit_mm_s2"),
                            ("jerk_mm_s3", "jerk_limit_mm_s3")):
            assert peak[what] <= peak[limit] * (1 + 1e-6), (axis, what)
    tolerances = [m.blending.tolerance_mm or MILL.path_tolerance_mm for m in plan.moves]
    assert out["path_deviation_max_mm"] <= max(tolerances) * (1 + 1e-6)
    # the measure of the planner: within 1.15x of the bound (figures in the closing note)
    assert out["time_optimal_bound_s"] <= out["cycle_time_s"] <= 1.15 * out["time_optimal_bound_s"]
    assert out["cycle_time_s"] <= out["exact_stop_cycle_time_s"]
    assert np.isfinite(out["cycle_time_s"])


def test_the_two_axis_example_runs_on_the_papers_machine():
    paper = load_machine()
    program = interpret_for(paper, (EXAMPLES / "square_xy.ngc").read_text(), "square_xy.ngc")
    assert len(program.moves) == 8
