"""``motioncard run``: one control case against the emulated servo packs, logged to MCAP."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .common import load_machine_arg, load_tools_arg
from .run_common import (DEFAULT_LOG_DIR, add_run_args, live_spec, load_design, positions_by_sdo, realtime_settings,
                         run_bus, stamp)

HELP = "run one control case (circular test or G-code) against the emulator over the bus, log to MCAP"

EPILOG = """\
Starts `motioncard emulate` as a separate process on the bus (default: vcan0 if present, else a
private channel of the local bus), runs the trajectory through the 1 ms scheduler, prints contour
and tracking error (RMS and max, mm) over the measured part, and writes every signal, the timing and
every raw CAN frame to an MCAP file (default logs/<time>-<case>-<feed>.mcap).

Soft limits ([axes.<n>.limits] min_mm / max_mm, machine coordinates): the whole trajectory, started
where the axes stand, is checked once the nodes have reported their positions and before any command
moves an axis; one outside is refused (exit 2). During the run the reference is clamped at them as a
last line of defence, and the run ends in a controlled stop (exit 3). Ctrl-C or SIGTERM: a controlled
stop (the axes slow down along the path within their acceleration limits, then the drives are
disabled; exit 130); a second Ctrl-C disables at once.

A limit switch or the E-stop that a node reports stops every axis the same controlled way; a run
does not start while the E-stop is pressed or an axis stands on a limit switch, nor, on a machine
file with require_homing = true, while a node does not say it was homed since it booted.

A G-code program runs from where the axes stand, which is its origin, unless it addresses machine
coordinates (G53, G28 / G30 to the machine file's [axes.<n>] g28_mm / g30_mm): such a program needs
homed nodes and --attach; the axes' positions are read first and it runs in machine coordinates.

--dry-run runs everything but the motion: the nodes start, the controller follows the trajectory and
its commands go out and are logged, but no command enables a drive, so nothing moves (and no
following error is checked): a program's soft limits, the bus and the log, proved before the first cut.

Exit status: 0 completed, 1 a following-error trip or a lost, rebooted or faulted node, 2 refused
(bad input, a trajectory beyond a soft limit, the E-stop pressed, an axis on a limit switch, an
axis not homed), 3
stopped at a soft limit, 4 by a limit switch, 5 by the E-stop, 130 stopped by a signal.

examples:
  motioncard run --case C --feed 5000
  motioncard run --case A --feed 600 --mode lockstep --json
  motioncard run --case B --gcode part.ngc
  motioncard emulate -i local -c mc0 &  motioncard run --attach -i local -c mc0
"""


def add_parser(sub) -> None:
    """Add ``motioncard run`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("run", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--case", default="C", help="A (position control), B (A + DOB), C (B + matched ZPETC); beyond the "
                   "paper: CCC (C + cross-coupled control), CFF (C + friction feedforward), CCF (both), CCFT; "
                   "an installed case plug-in by its name (motioncard cases lists them); default C")
    p.add_argument("--feed", type=float, default=5000.0, metavar="MM_PER_MIN", help="circle feed (default 5000)")
    p.add_argument("--gcode", metavar="FILE", help="run this G-code program instead of a circle (planned as "
                   "`motioncard plan` plans it)")
    p.add_argument("--tools", metavar="FILE", help="with --gcode: a LinuxCNC tool table for G43 (default: every "
                   "length 0)")
    p.add_argument("--log", metavar="PATH", help="MCAP file to write")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--inject", metavar="SPEC", default="",
                   help="inject bus faults on the driver's side, e.g. drop=0.01,duplicate=0.001,seed=3 or "
                        "outage=2.0:0.02 (START_S:DURATION_S); every injected fault is logged")
    p.add_argument("--dry-run", action="store_true",
                   help="run with the drives disabled: commands computed, sent and logged, nothing moves")
    p.add_argument("--resume-after-reboot", action="store_true",
                   help="when a node reboots mid-run, re-home it where it was and go on (default: stop)")
    add_run_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard run`` with its parsed ``args``; the exit status."""
    from motioncard.run.runner import StopFlag
    with StopFlag() as stop:                  # from the start: a SIGTERM while it designs is handled too
        return _run(args, stop)


def _run(args: argparse.Namespace, stop) -> int:
    from driver.control.cases import Case
    from driver.control.scheduler import Mode, RunStatus
    from driver.motion.gcode import gcode_text_trajectory, uses_machine_coordinates
    from machine.errors import MotionCardError
    from machine.files import read_text
    from driver.motion.trajectory import circle_test
    from motioncard.run.runner import RunSpec, exit_code_for, run_case

    machine = load_machine_arg(args)
    case = Case.parse(args.case)
    mode = Mode.parse(args.mode)
    doc = load_design(machine, args.design)
    choice = None
    machine_coordinates = False
    if args.gcode:
        tools = load_tools_arg(args)
        text = read_text(args.gcode, "G-code")
        start = None
        machine_coordinates = uses_machine_coordinates(machine, text, args.gcode, tools)
        if machine_coordinates:                   # G53 / G28 / G30: planned from where the homed axes stand
            if not args.attach:
                raise MotionCardError(f"{args.gcode}: G53/G28/G30 address machine coordinates, and a run's own "
                                      "emulator powers on un-homed: home the nodes (motioncard home --attach) "
                                      "and run with --attach")
            live_spec(args, machine.period_s)     # a bad --live is one line, before the bus says which it is
            choice = run_bus(args)
            start = positions_by_sdo(choice, machine)
        traj = gcode_text_trajectory(machine, text, args.gcode, tools=tools, start_mm=start)
        tag = Path(args.gcode).stem
        for warning in traj.params.get("warnings", []):
            print(f"motioncard: warning: {warning}", file=sys.stderr)
        if "paused" in traj.params:
            p = traj.params["paused"]
            print(f"motioncard: note: {args.gcode}:{p['line']}: {p['code']} pauses the program: the run ends there",
                  file=sys.stderr)
    else:
        traj = circle_test(machine, args.radius, args.feed, args.direction, turns=args.turns)
        tag = f"{args.feed:g}"
    log = Path(args.log) if args.log else DEFAULT_LOG_DIR / f"{stamp()}-{case.value}-{tag}.mcap"
    live = live_spec(args, machine.period_s)
    if choice is None:
        choice = run_bus(args)
    realtime, emulator_cpu = realtime_settings(args)
    spec = RunSpec(live=live, case=case, trajectory=traj, mode=mode, log_path=log, attach=args.attach,
                   label=f"case {case.value} {traj.description}", realtime=realtime, emulator_cpu=emulator_cpu,
                   emulator_args=args.emulator_arg,
                   inject=args.inject, resume_after_reboot=args.resume_after_reboot, dry_run=args.dry_run,
                   homed_required=machine_coordinates, backend=args.backend)
    outcome = run_case(spec, machine, doc, choice, stop, {"label": spec.label})
    s = outcome.summary()
    if args.json:
        print(json.dumps(s))
    elif outcome.result.status is RunStatus.REFUSED:          # one line: what would leave the travel
        print(f"motioncard: error: {outcome.result.message} (log: {outcome.log_path})", file=sys.stderr)
    else:
        print(f"case {case.value}, {traj.description}, {mode.value}{', dry run (drives disabled)' if args.dry_run else ''}: "
              f"{outcome.result.status.value}"
              + ("" if outcome.ok else f" ({outcome.result.message})"))
        if args.dry_run:
            print("  the axes stood still: no contour or tracking error to report (the commands are in the log)")
        else:
            print(f"  contour error  RMS {s['contour_rms_mm']:.4f} mm   max {s['contour_max_mm']:.4f} mm")
            print(f"  tracking error RMS {s['tracking_rms_mm']:.4f} mm   max {s['tracking_max_mm']:.4f} mm")
        print(f"  log: {outcome.log_path}")
        if s["log_lost_ticks"] or s["log_lost_frames"]:
            print(f"  warning: the log writer fell behind and lost {s['log_lost_ticks']} ticks and "
                  f"{s['log_lost_frames']} frames", file=sys.stderr)
        if s.get("injected_faults"):
            print("  injected faults: " + ", ".join(f"{k} {v}" for k, v in s["injected_faults"].items()))
        if s["stale_samples"]:
            print(f"  note: {s['stale_samples']} of {s['samples'] + s['stale_samples']} measured ticks had no fresh "
                  "feedback (late answers) and are not in the metrics", file=sys.stderr)
    return exit_code_for(outcome.result.status)
