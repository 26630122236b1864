"""Instructions per control tick (valgrind callgrind): the scheduler over the pure simulation, lockstep.

Counts instructions, not seconds, so the figure does not depend on what else the host is doing.
Only the run is counted: the script flips callgrind's collection on before ``Scheduler.run`` and off
after it, through a two-line C helper built here with valgrind's header (``--collect-atstart=no``).
Two trajectory lengths (0.1 and 1.5 turns, about 3 200 ticks apart) are run and differenced, which
cancels what a run costs once (its start). Without a C compiler whole processes are counted, and
their start-up (imports, design: it scatters by about 1e8 instructions between processes, the
same hash seed in both) stays in the difference. A first, shorter run fills numba's cache, so
neither of the two compiles the kernels. With
``--baseline-tree DIR`` the same is measured for an older checkout of this repository (for example
``git worktree add /tmp/base <commit>``, which must have the same layout) and the two are printed
side by side. Needs valgrind.

    .venv/bin/python bench/benchmarks/tick_instructions.py [--machine dyna1007-xyz]
    git worktree add /tmp/base ebc7ab9
    .venv/bin/python bench/benchmarks/tick_instructions.py --baseline-tree /tmp/base --flat-layout
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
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
sched = Scheduler(card, Controller(m, doc, Case.C), traj, SchedulerConfig(mode=Mode.LOCKSTEP, disable_gc=False),
                  sink=NullSink())
toggle = TOGGLE()                         # callgrind counts from here ...
r = sched.run()
toggle()                                  # ... to here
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
sched = Scheduler(card, Controller(m, doc, Case.C), traj, SchedulerConfig(mode=Mode.LOCKSTEP, disable_gc=False),
                  sink=NullSink())
toggle = TOGGLE()                         # callgrind counts from here ...
r = sched.run()
toggle()                                  # ... to here
print("TICKS", r.ticks)
'''


# flips callgrind's collection: what the scripts call around the run, so that only the run is counted
TOGGLE_C = """#include <valgrind/callgrind.h>
void motioncard_cg_toggle(void) { CALLGRIND_TOGGLE_COLLECT; }
"""
TOGGLE_PY = r'''
import ctypes, os
def TOGGLE():
    """Turn callgrind's collection on; the function returned turns it off (nothing without the helper)."""
    path = os.environ.get("MOTIONCARD_CG_TOGGLE")
    if not path:
        return lambda: None
    flip = ctypes.CDLL(path).motioncard_cg_toggle
    flip()
    return flip
'''


def toggle_helper() -> str | None:
    """The shared library with ``motioncard_cg_toggle``, built with the C compiler and valgrind's header,
    or None where either is missing (then whole processes are counted and differenced)."""
    d = Path(tempfile.mkdtemp(prefix="motioncard-cg-"))
    (d / "toggle.c").write_text(TOGGLE_C)
    done = subprocess.run(["cc", "-shared", "-fPIC", "-O1", "-o", str(d / "toggle.so"), str(d / "toggle.c")],
                          capture_output=True, text=True)
    return str(d / "toggle.so") if done.returncode == 0 else None


HELPER = None


def count(tree: Path, turns: float, script: str = SCRIPT, machine: str = "dyna1007") -> tuple[int, int]:
    env = {**os.environ, "PYTHONHASHSEED": "0"}   # the same start-up in every run (set and dict orders)
    flags = []
    if HELPER:
        env["MOTIONCARD_CG_TOGGLE"] = HELPER
        flags = ["--collect-atstart=no"]          # only between the script's two toggles: the run
    out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", *flags, sys.executable,
                          "-c", TOGGLE_PY + script, str(turns), str(tree), machine], capture_output=True, text=True,
                         cwd="/tmp", env=env)
    if out.returncode:
        raise SystemExit(out.stderr[-2000:])
    return int(re.search(r"TICKS (\d+)", out.stdout).group(1)), int(re.search(r"Collected : (\d+)", out.stderr).group(1))


def per_tick(tree: Path, script: str = SCRIPT, machine: str = "dyna1007") -> float:
    count(tree, 0.05, script, machine)      # compiles the kernels for valgrind's CPU into numba's cache: not counted
    t1, i1 = count(tree, 0.1, script, machine)
    t2, i2 = count(tree, 1.5, script, machine)  # about 3 200 ticks more
    return (i2 - i1) / (t2 - t1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline-tree", type=Path, help="an older checkout to measure the same way")
    p.add_argument("--flat-layout", action="store_true",
                   help="the baseline has the flat layout from before the layered packages (ebc7ab9 and older)")
    p.add_argument("--machine", default="dyna1007",
                   help="packaged machine to run (dyna1007: 2 axes, the default; dyna1007-xyz: 3 axes)")
    args = p.parse_args()
    global HELPER
    HELPER = toggle_helper()
    print("counting " + ("the run only (callgrind toggled around Scheduler.run)" if HELPER else
                         "whole processes, differenced (no C compiler or valgrind header for the toggle)"))
    here = Path(__file__).resolve().parents[2]
    print(f"this tree: {per_tick(here, machine=args.machine):.0f} instructions per tick ({args.machine})")
    if args.baseline_tree:
        script = FLAT_LAYOUT_SCRIPT if args.flat_layout else SCRIPT
        print(f"baseline:  {per_tick(args.baseline_tree, script, args.machine):.0f} instructions per tick")


if __name__ == "__main__":
    main()
