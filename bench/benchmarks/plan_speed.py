"""Planning speed of part programs: interpret and plan programs of many short blocks, medians of runs.

    .venv/bin/python bench/benchmarks/plan_speed.py [--blocks 10000] [--runs 3] [--json]

The program is the common planner test: blocks of 25 um along a gentle curve (F1500), on the
packaged three-axis dyna1007-xyz, planned twice: every block as written (G64 P0.01 Q0: the
planner's own speed), and with G64 Q's naive-CAM detector joining the blocks (G64 P0.01, Q = P). Each run is a fresh process (its peak resident memory is
the run's), so the figures are per program, not warmed up. Target: 10 000 blocks in <= 2 s on one
core, <= 200 MB.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = """
import json, resource, sys, time
from driver.motion.gcode import interpret_for, planner_limits
from driver.motion.planner import plan_program, time_optimal_bound_s
from machine.model import load_machine
machine = load_machine("dyna1007-xyz")
text = open(sys.argv[1]).read()
t0 = time.perf_counter()
program = interpret_for(machine, text, sys.argv[1])
t1 = time.perf_counter()
plan = plan_program(program, planner_limits(machine))
t2 = time.perf_counter()
bound = time_optimal_bound_s(program, planner_limits(machine))
print(json.dumps({"interpret_s": t1 - t0, "plan_s": t2 - t1, "total_s": t2 - t0, "moves": len(plan.moves),
                  "cycle_time_s": plan.ticks * machine.period_s, "bound_s": bound, "passes": plan.passes,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


VARIANTS = {"as written": "G64 P0.01 Q0", "naive CAM": "G64 P0.01"}


def program(blocks: int, path_control: str = VARIANTS["as written"]) -> str:
    lines = ["G21 G90 " + path_control, "G0 X0 Y0 Z0", "F1500"]
    for k in range(1, blocks + 1):
        x = 0.025 * k
        lines.append(f"G1 X{x:.4f} Y{2.0 * math.sin(x / 3.0):.4f}")
    return "\n".join(lines + ["M2"]) + "\n"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--blocks", type=int, default=10_000)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    root = Path(__file__).resolve().parents[2]
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, path_control in VARIANTS.items():
            path = Path(tmp) / f"blocks-{args.blocks}.ngc"
            path.write_text(program(args.blocks, path_control))
            runs = [json.loads(subprocess.run([sys.executable, "-c", CHILD, str(path)], capture_output=True, text=True,
                                              check=True, cwd=root).stdout) for _ in range(args.runs)]
            med = {k: statistics.median(r[k] for r in runs) for k in ("interpret_s", "plan_s", "total_s", "peak_rss_mb")}
            results[name] = {"path_control": path_control, "median": med, "moves": runs[0]["moves"],
                             "cycle_time_s": runs[0]["cycle_time_s"], "bound_s": runs[0]["bound_s"],
                             "ratio": runs[0]["cycle_time_s"] / runs[0]["bound_s"], "each": runs}
    out = {"blocks": args.blocks, "runs": args.runs, "variants": results}
    if args.json:
        print(json.dumps(out))
    else:
        for name, r in results.items():
            med = r["median"]
            print(f"{args.blocks} blocks, {name} ({r['path_control']}: {r['moves']} moves), median of {args.runs}: "
                  f"interpret {med['interpret_s']:.2f} s, plan {med['plan_s']:.2f} s, total {med['total_s']:.2f} s, "
                  f"peak {med['peak_rss_mb']:.0f} MB; cycle {r['cycle_time_s']:.2f} s vs bound {r['bound_s']:.2f} s "
                  f"(x{r['ratio']:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
