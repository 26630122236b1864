"""Instructions per control tick (valgrind callgrind): the scheduler over the pure simulation, lockstep.

Counts instructions, not seconds, so the figure does not depend on what else the host is doing. Two
trajectory lengths (0.1 and 1.5 turns) are run and differenced, which cancels start-up (imports,
design; the same hash seed in both, and 15 000 ticks between them, so that what start-up scatters
stays below a percent of the difference); a first, shorter run before them fills numba's cache,
so neither of the two compiles the kernels. With
``--baseline-tree DIR`` the same is measured for an older checkout of this repository (for example
``git worktree add /tmp/base <commit>``, which must have the same layout) and the two are printed
side by side. Needs valgrind.

    .venv/bin/python bench/tick_instructions.py [--machine dyna1007-xyz]
    git worktree add /tmp/base ebc7ab9
    .venv/bin/python bench/tick_instructions.py --baseline-tree /tmp/base --flat-layout
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

SCRIPT = r'''
import sys, time
sys.path.insert(0, sys.argv[2])
from design.document import build_document
from design.machine_design import design_machine
from driver.card.motion_card import MotionCard
from driver.card.stepped_backend import SteppedBackend
from driver.control.cases import Case
from driver.control.controller import Controller
from driver.control.scheduler import Mode, Scheduler, SchedulerConfig
from driver.motion.trajectory import circle_test
from emulator.direct import DirectAxes
from machine.model import load_machine


class NullSink:
    def tick(self, record): pass
    def event(self, *args): pass


m = load_machine(sys.argv[3])
doc = build_document(design_machine(m))
axes = DirectAxes(m)
card = MotionCard(SteppedBackend(axes, axes.node_ids, time.perf_counter), m)
traj = circle_test(m, 30.0, 5000.0, turns=float(sys.argv[1]))
r = Scheduler(card, Controller(m, doc, Case.C), traj, SchedulerConfig(mode=Mode.LOCKSTEP, disable_gc=False),
              sink=NullSink()).run()
print("TICKS", r.ticks)
'''


# the same run in the flat layout before the layered packages (commit ebc7ab9 and older)
FLAT_LAYOUT_SCRIPT = r'''
import sys, time
sys.path.insert(0, sys.argv[2])
from design.document import build_document
from design.machine_design import design_machine
from driver.card import MotionCard
from driver.controller import Case, Controller
from driver.scheduler import Mode, Scheduler, SchedulerConfig
from driver.trajectory import circle_test
from emulator.direct import DirectBackend
from motioncard.machine import load_machine


class NullSink:
    handoff = 0.0
    def tick(self, k, sched): pass
    def event(self, *args): pass


m = load_machine()
doc = build_document(design_machine(m))
card = MotionCard(DirectBackend(m, time.perf_counter), m)
traj = circle_test(m, 30.0, 5000.0, turns=float(sys.argv[1]))
r = Scheduler(card, Controller(m, doc, Case.C), traj, SchedulerConfig(mode=Mode.LOCKSTEP, disable_gc=False),
              sink=NullSink()).run()
print("TICKS", r.ticks)
'''


def count(tree: Path, turns: float, script: str = SCRIPT, machine: str = "dyna1007") -> tuple[int, int]:
    env = {**os.environ, "PYTHONHASHSEED": "0"}   # the same start-up in every run (set and dict orders)
    out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, "-c",
                          script, str(turns), str(tree), machine], capture_output=True, text=True, cwd="/tmp", env=env)
    if out.returncode:
        raise SystemExit(out.stderr[-2000:])
    return int(re.search(r"TICKS (\d+)", out.stdout).group(1)), int(re.search(r"Collected : (\d+)", out.stderr).group(1))


def per_tick(tree: Path, script: str = SCRIPT, machine: str = "dyna1007") -> float:
    count(tree, 0.05, script, machine)      # compiles the kernels for valgrind's CPU into numba's cache: not counted
    t1, i1 = count(tree, 0.1, script, machine)
    t2, i2 = count(tree, 1.5, script, machine)  # 15 000 ticks more: start-up's scatter (~1e8) is < 1 % of them
    return (i2 - i1) / (t2 - t1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline-tree", type=Path, help="an older checkout to measure the same way")
    p.add_argument("--flat-layout", action="store_true",
                   help="the baseline has the flat layout from before the layered packages (ebc7ab9 and older)")
    p.add_argument("--machine", default="dyna1007",
                   help="packaged machine to run (dyna1007: 2 axes, the default; dyna1007-xyz: 3 axes)")
    args = p.parse_args()
    here = Path(__file__).resolve().parents[1]
    print(f"this tree: {per_tick(here, machine=args.machine):.0f} instructions per tick ({args.machine})")
    if args.baseline_tree:
        script = FLAT_LAYOUT_SCRIPT if args.flat_layout else SCRIPT
        print(f"baseline:  {per_tick(args.baseline_tree, script, args.machine):.0f} instructions per tick")


if __name__ == "__main__":
    main()
