"""``motioncard jog``: move one axis by hand, through the same scheduler, limits and logs as a run."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .common import load_machine_arg
from .run_common import DEFAULT_LOG_DIR, add_run_args, load_design, positions_by_sdo, realtime_settings, run_bus, stamp

HELP = "move one axis by a distance, to a position, or at a velocity for a time (within the soft limits)"

EPILOG = """\
The jog is a rest-to-rest move of one axis with continuous acceleration (raised-cosine ramps, peak at
the axis's max_acceleration_mm_s2), the other axes held where they are, run by the 1 ms scheduler
with the controller of --case and logged to MCAP like a run (default logs/<time>-jog-<axis>.mcap).

--by is relative; --to is a position in machine coordinates (the power-on position until the axis
is homed): with --attach the axes' positions are read by SDO first, and the move is refused if they
stand elsewhere when it starts. --velocity with --seconds runs at that velocity (its sign is the
direction) for that long, plus the ramps. Every jog is checked against the soft limits before it
moves; an axis on a limit switch may only be jogged off it (away from the switch); nothing moves
while the E-stop is pressed. Ctrl-C stops it in a controlled way.

A jog of the run's own emulator moves an emulator that ends with it: to move a machine that stays,
start `motioncard emulate` (or use real nodes) and jog with --attach.

Exit status as `motioncard run`: 0 done, 2 refused (limits, a switch, the E-stop, bad input), 3 soft
limit, 4 limit switch, 5 E-stop, 130 signal, 1 any other fault.

examples:
  motioncard jog x --by 5 --attach -i local -c mc0
  motioncard jog y --to -20 --feed 600 --attach -i local -c mc0
  motioncard jog x --velocity -300 --seconds 2 --attach -i local -c mc0 --json
"""


def add_parser(sub) -> None:
    """Add ``motioncard jog`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("jog", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("axis", metavar="AXIS", help="the axis to move (a name of the machine file: x, y, ...)")
    how = p.add_mutually_exclusive_group(required=True)
    how.add_argument("--by", type=float, metavar="MM", help="move by this distance (mm, signed)")
    how.add_argument("--to", type=float, metavar="MM", help="move to this position (mm, machine coordinates)")
    how.add_argument("--velocity", type=float, metavar="MM_PER_MIN",
                     help="move at this velocity (mm/min, signed) for --seconds")
    p.add_argument("--seconds", type=float, metavar="S", help="with --velocity: how long (s)")
    p.add_argument("--feed", type=float, metavar="MM_PER_MIN",
                   help="speed of --by and --to (default a tenth of the axis's velocity limit)")
    p.add_argument("--case", default="C", help="controller (as `motioncard run --case`; default C)")
    p.add_argument("--log", metavar="PATH", help="MCAP file to write")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_run_args(p, circle=False)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard jog`` with its parsed ``args``; the exit status."""
    from motioncard.run.runner import StopFlag
    with StopFlag() as stop:
        return _jog(args, stop)


def _jog(args: argparse.Namespace, stop) -> int:
    from driver.control.cases import Case
    from driver.control.scheduler import Mode, RunStatus
    from driver.motion.jog import jog_trajectory
    from motioncard.run.runner import RunSpec, exit_code_for, run_case

    machine = load_machine_arg(args)
    case = Case.parse(args.case)
    mode = Mode.parse(args.mode)
    start = [0.0] * len(machine.axes)                 # a fresh emulator of its own powers on at zero
    choice = run_bus(args)
    if args.to is not None and args.attach:
        start = positions_by_sdo(choice, machine)
    traj = jog_trajectory(machine, args.axis, start, by_mm=args.by, to_mm=args.to, velocity_mm_min=args.velocity,
                          seconds=args.seconds, feed_mm_min=args.feed)
    doc = load_design(machine, args.design)
    log = Path(args.log) if args.log else DEFAULT_LOG_DIR / f"{stamp()}-jog-{args.axis}.mcap"
    realtime, emulator_cpu = realtime_settings(args)
    spec = RunSpec(case=case, trajectory=traj, mode=mode, log_path=log, attach=args.attach, label=traj.description,
                   realtime=realtime, emulator_cpu=emulator_cpu, emulator_args=args.emulator_arg,
                   needs_homing=args.to is not None)       # require_homing: --by and --velocity also before homing
    outcome = run_case(spec, machine, doc, choice, stop, {"label": spec.label})
    r = outcome.result
    end = r.positions_mm[-1].tolist() if r.ticks else []
    s = {**outcome.summary(), "axis": args.axis, "positions_mm": dict(zip(machine.axis_names, end))}
    if args.json:
        print(json.dumps(s))
    elif r.status is RunStatus.REFUSED:
        print(f"motioncard: error: {r.message} (log: {outcome.log_path})", file=sys.stderr)
    else:
        where = ", ".join(f"{n} {p:.4f} mm" for n, p in s["positions_mm"].items())
        print(f"{traj.description}, {mode.value}: {r.status.value}" + ("" if outcome.ok else f" ({r.message})"))
        print(f"  now at {where}")
        print(f"  log: {outcome.log_path}")
    return exit_code_for(r.status)
