"""``motioncard plan``: read and plan a part program without moving anything."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .common import load_machine_arg, load_tools_arg

HELP = "read and plan a G-code part program without moving anything: cycle time, limits, what slows it"

EPILOG = """\
The program is read as `motioncard run --gcode` reads it (LinuxCNC's RS274/NGC without its
programming language: G0-G3 with helices, planes, units, distance modes, offsets, tool lengths,
G81-G83, G61 / G61.1 / G64 P, dwells, pauses) and planned by the same look-ahead planner: corners
blended inside the G64 P tolerance (G64 without P: the machine file's [planner]
default_tolerance_mm; G61 / G61.1: 1 um), each axis within its velocity, acceleration and jerk
limits from [axes.<n>.limits], the feed as the path speed limit. Anything the card cannot run is
refused with the file, the line and the word, exit 2.

It prints the cycle time against a time-optimal bound (the axes' velocity and acceleration limits,
jerk unbounded, every blended corner on the largest circle inside its tolerance) and against the
exact-stop plan of the same program, each axis's peaks against its limits, how far the planned
reference leaves the programmed path, and what limits the feed where it is below the programmed
one (feed, an axis's velocity, centripetal acceleration, a corner's tolerance or acceleration, the
per-tick checks). --plot DIR writes the feed over time, each axis against its limits and the path
coloured by its deviation (PNG).

examples:
  motioncard plan examples/gcode/pocket.ngc --machine dyna1007-xyz
  motioncard plan part.ngc --machine my-mill.toml --tools tool.tbl --json
  motioncard plan part.ngc --machine dyna1007-xyz --plot plots/
  motioncard plan g28.ngc --machine dyna1007-xyz --start-mm 20,-35,40

A program that addresses machine coordinates (G53, G28, G30) depends on where the axes stand:
a run reads that from the homed nodes; plan starts it at --start-mm (machine coordinates, one value
per axis in the machine file's order, inside the soft limits), or at machine zero and says so.
"""


def add_parser(sub) -> None:
    """Add ``motioncard plan`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("plan", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("program", metavar="FILE.ngc", help="the part program")
    p.add_argument("--machine", metavar="FILE|NAME", help="machine file or packaged machine (default: dyna1007)")
    p.add_argument("--tools", metavar="FILE", help="a LinuxCNC tool table for G43 (default: none, every length 0)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--plot", metavar="DIR", help="write the plan's figures (PNG) into this directory")
    p.add_argument("--start-mm", type=_numbers, metavar="X,Y[,Z]",
                   help="where the axes stand, machine coordinates in mm, one per axis: the start of a program "
                        "that uses G53/G28/G30 (default: machine zero)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard plan`` with its parsed ``args``; the exit status."""
    import sys

    from driver.analysis.plan_analysis import analyse_plan, exact_stop_program
    from driver.motion.gcode import interpret_for, planner_limits, uses_machine_coordinates
    from driver.motion.planner import plan_program
    from machine.files import read_text

    machine = load_machine_arg(args)
    text, tools = read_text(args.program, "G-code"), load_tools_arg(args)
    start = None if args.start_mm is None else start_positions(machine, args.start_mm)
    if not uses_machine_coordinates(machine, text, args.program, tools):
        if start is not None:
            print(f"motioncard: note: {args.program} does not address machine coordinates: --start-mm changes "
                  "nothing", file=sys.stderr)
        start = None
    elif start is None:
        start = [0.0] * len(machine.axes)
        print(f"motioncard: note: {args.program} addresses machine coordinates (G53/G28/G30): planned from machine "
              "zero (--start-mm gives where the axes stand); a run plans it from where the homed axes stand",
              file=sys.stderr)
    program = interpret_for(machine, text, args.program, tools, start)
    limits = planner_limits(machine)
    plan = plan_program(program, limits)
    exact = plan_program(exact_stop_program(program), limits)
    axes = min(3, len(machine.axes))
    out = analyse_plan(program, plan, limits, axes, exact)
    out["machine"] = machine.name
    if args.plot:
        from driver.analysis.plan_plots import plan_figures
        out["plots"] = [str(p) for p in plan_figures(plan, exact, limits, Path(args.plot), Path(args.program).stem, axes)]
    for warning in program.warnings:
        print(f"motioncard: warning: {warning}", file=sys.stderr)
    if args.json:
        print(json.dumps(out))
        return 0
    _print(out)
    return 0


def _numbers(text: str) -> list[float]:
    """argparse type for 'X,Y[,Z]' (mm)."""
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected numbers separated by commas, mm "
                                         "(for example 20,-35,40)") from None


def start_positions(machine, values: list[float]) -> list[float]:
    """``values`` (mm) as the machine's start positions: one per axis, each inside its soft limits."""
    from machine.errors import MotionCardError
    names = ", ".join(a.name for a in machine.axes)
    if len(values) != len(machine.axes):
        raise MotionCardError(f"--start-mm: {len(values)} value(s) for {len(machine.axes)} axes ({names}): "
                              "give one per axis, in that order")
    for axis, v in zip(machine.axes, values):
        lim = axis.limits
        if not lim.min_mm <= v <= lim.max_mm:
            raise MotionCardError(f"--start-mm: axis {axis.name} at {v:g} mm is outside its soft limits "
                                  f"[{lim.min_mm:g}, {lim.max_mm:g}] mm")
    return list(values)


def _print(out: dict) -> None:
    ratio = out["ratio_to_bound"]
    print(f"{out['source']} on {out['machine']}: {out['moves']} moves from {out['lines']} lines")
    print(f"  cycle time {out['cycle_time_s']:.3f} s   time-optimal bound {out['time_optimal_bound_s']:.3f} s"
          + (f" (x{ratio:.3f})" if ratio else "") + f"   exact stop {out['exact_stop_cycle_time_s']:.3f} s")
    print(f"  corners: {out['corners']['blended']} blended, {out['corners']['exact_stops']} exact stops; "
          f"path deviation max {out['path_deviation_max_mm'] * 1e3:.2f} um (G64 default "
          f"{out['tolerance_mm'] * 1e3:g} um)")
    merged = out.get("naive_cam")
    if merged and merged["chains"]:
        print(f"  G64 Q: {merged['moves_joined']} short collinear moves joined into {merged['chains']}, the programmed "
              f"points within {merged['deviation_max_mm'] * 1e3:.2f} um of them")
    print("  axis   velocity mm/s (limit)   acceleration mm/s^2 (limit)   jerk mm/s^3 (limit)")
    for name, p in out["peaks"].items():
        print(f"  {name:4} {p['velocity_mm_s']:9.1f} ({p['velocity_limit_mm_s']:g}) {p['acceleration_mm_s2']:14.0f} "
              f"({p['acceleration_limit_mm_s2']:g}) {p['jerk_mm_s3']:18.0f} ({p['jerk_limit_mm_s3']:g})")
    print("  speed limited by: " + ", ".join(f"{k} {v}" for k, v in sorted(out["limited_by"].items())))
    for s in out["slowest"]:
        print(f"    line {s['line']}: {s['planned_mm_min']:.0f} of {s['programmed_mm_min']:.0f} mm/min ({s['limited_by']})")
    for p in out["pauses"]:
        print(f"  {p['code']}: a run stops there")
    for p in out.get("plots", []):
        print(f"  plot: {p}")
