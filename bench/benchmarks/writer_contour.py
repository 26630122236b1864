"""The writer's contour error per tick: one search per tick against one search per drained batch.

    .venv/bin/python bench/benchmarks/writer_contour.py [--runs 5] [--ticks 4000]

The writer (driver/recording/writer.py) drains the rings every POLL_S (20 ms: 20 ticks at 1 kHz) and
logs each tick's distance to the planned path. This times Trajectory.contour_error_mm on the pocket
program's reference, positions 1 um off it, a tick at a time and in batches of the writer's size;
medians of ``--runs``, in microseconds per tick, and checks that both give the same values.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from driver.motion.gcode import gcode_trajectory  # noqa: E402
from driver.motion.tool_table import parse_tool_table  # noqa: E402
from driver.recording.writer import POLL_S  # noqa: E402
from machine.model import load_machine  # noqa: E402


def per_tick_us(traj, positions, ticks, batch: int) -> tuple[float, np.ndarray]:
    out = []
    t0 = time.perf_counter()
    for s in range(0, len(ticks), batch):
        k = ticks[s:s + batch]
        out.append(traj.contour_error_mm(positions[k], k))
    return (time.perf_counter() - t0) / len(ticks) * 1e6, np.concatenate(out)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--ticks", type=int, default=4000)
    args = p.parse_args()
    machine = load_machine("dyna1007-xyz")
    tools = parse_tool_table((ROOT / "examples/gcode/tools.tbl").read_text())
    traj = gcode_trajectory(machine, ROOT / "examples/gcode/pocket.ngc", tools=tools)
    positions = traj.ref_mm + 0.001
    ticks = np.arange(1000, 1000 + args.ticks)
    batch = int(round(POLL_S / machine.period_s))
    single, batched = [], []
    for _ in range(args.runs):
        us1, v1 = per_tick_us(traj, positions, ticks, 1)
        usb, vb = per_tick_us(traj, positions, ticks, batch)
        single.append(us1)
        batched.append(usb)
        if not np.array_equal(v1, vb):
            print("the batched search gives other values than the per-tick one", file=sys.stderr)
            return 1
    s, b = statistics.median(single), statistics.median(batched)
    print(f"contour error per tick, median of {args.runs}: a tick at a time {s:.1f} us, in batches of {batch} "
          f"{b:.1f} us (x{s / b:.1f}); same values")
    return 0


if __name__ == "__main__":
    sys.exit(main())
