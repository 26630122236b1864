"""Our planner against the field's: TOPP-RA on the example programs, Ruckig on rest-to-rest moves.

    .venv/bin/python bench/studies/reference_planners.py [--grid-mm 0.05] [--json]

Needs toppra and ruckig (in the test extra: pip install -e '.[test]').

* Examples (examples/gcode on dyna1007-xyz): our cycle time, our time-optimal bound (any path
  within the tolerance, jerk unbounded), TOPP-RA's time-optimal time on our plan's own path (jerk
  unbounded), and the seconds each took to compute. bound <= TOPP-RA <= ours must hold; ours /
  TOPP-RA is what jerk limiting and the FIR profile cost on that path.
* Single moves (G61.1, at the axes' limits, along x, the xy diagonal and the xyz diagonal, 0.1 to
  100 mm): the plan's moving time against Ruckig's time-optimal jerk-limited time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from driver.analysis.reference_planners import ruckig_time_s, toppra_time_s  # noqa: E402
from driver.motion.gcode import interpret_for, planner_limits  # noqa: E402
from driver.motion.planner import plan_program, time_optimal_bound_s  # noqa: E402
from driver.motion.tool_table import parse_tool_table  # noqa: E402
from machine.model import load_machine  # noqa: E402

EXAMPLES = ("square_xy", "pocket", "drill", "planes_inch")
DIRECTIONS = {"x": (1, 0, 0), "xy": (1, 1, 0), "xyz": (1, 1, 1)}
LENGTHS_MM = (0.1, 1.0, 10.0, 100.0)


def examples(machine, limits, grid_mm: float) -> list[dict]:
    tools = parse_tool_table((ROOT / "examples/gcode/tools.tbl").read_text())
    rows = []
    for name in EXAMPLES:
        program = interpret_for(machine, (ROOT / f"examples/gcode/{name}.ngc").read_text(), name, tools)
        t0 = time.perf_counter()
        plan = plan_program(program, limits)
        t1 = time.perf_counter()
        topp = toppra_time_s(program, plan, limits, grid_mm)
        t2 = time.perf_counter()
        cycle = plan.ticks * limits.period_s
        rows.append({"program": name, "cycle_s": cycle, "bound_s": time_optimal_bound_s(program, limits),
                     "toppra_s": topp.time_s, "ratio_to_toppra": cycle / topp.time_s,
                     "plan_compute_s": t1 - t0, "toppra_compute_s": t2 - t1, "toppra_runs": topp.runs})
    return rows


def single_moves(machine, limits) -> list[dict]:
    rows = []
    feed = 2 * 60 * max(limits.max_velocity_mm_s)          # above every axis: the axes limit
    for name, d in DIRECTIONS.items():
        d = np.asarray(d, float) / np.linalg.norm(d)
        for length in LENGTHS_MM:
            end = d * length
            text = f"G21 G90 G61.1\nG1 X{end[0]:.6f} Y{end[1]:.6f} Z{end[2]:.6f} F{feed:.0f}\nM2\n"
            plan = plan_program(interpret_for(machine, text, "move.ngc"), limits)
            step = np.linalg.norm(np.diff(plan.ref_mm, axis=0), axis=1)
            moving = np.flatnonzero(step > 1e-9)
            ours = (moving[-1] - moving[0] + 1) * limits.period_s
            theirs = ruckig_time_s((0, 0, 0), end, limits)
            rows.append({"direction": name, "length_mm": length, "moving_s": ours,
                         "cycle_s": plan.ticks * limits.period_s, "ruckig_s": theirs, "ratio": ours / theirs})
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grid-mm", type=float, default=0.05, help="TOPP-RA's grid spacing along the path (mm)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    machine = load_machine("dyna1007-xyz")
    limits = planner_limits(machine)
    out = {"grid_mm": args.grid_mm, "examples": examples(machine, limits, args.grid_mm),
           "single_moves": single_moves(machine, limits)}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"examples on {machine.name} (TOPP-RA grid {args.grid_mm:g} mm):")
    print("  program       ours (s)  bound (s)  TOPP-RA (s)  ours/TOPP-RA   compute: ours  TOPP-RA (s)")
    for r in out["examples"]:
        print(f"  {r['program']:12} {r['cycle_s']:9.3f} {r['bound_s']:10.3f} {r['toppra_s']:12.3f} {r['ratio_to_toppra']:13.3f}"
              f" {r['plan_compute_s']:14.3f} {r['toppra_compute_s']:8.3f}")
    print("single G61.1 moves at the axes' limits: moving time, ours against Ruckig's (jerk-limited optimum):")
    for r in out["single_moves"]:
        print(f"  {r['direction']:4} {r['length_mm']:6.1f} mm: ours {r['moving_s']:.3f} s (cycle {r['cycle_s']:.3f} s), "
              f"Ruckig {r['ruckig_s']:.4f} s, x{r['ratio']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
