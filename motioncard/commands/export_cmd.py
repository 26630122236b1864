"""``motioncard export``: a recording as CSV files or as a candump log."""

from __future__ import annotations

import argparse
import sys

HELP = "export a recording: signals as CSV (one file per channel), raw frames as a candump -L log"

EPILOG = """\
The candump log replays with can-utils (canplayer -I FILE vcan0=vcan0) and decodes with
`cantools decode driver/data/motioncard.dbc < FILE`. Unfinished recordings export what was recovered.

examples:
  motioncard export logs/run.mcap --csv out/run
  motioncard export logs/run.mcap --candump run.log --interface can0
"""


def add_parser(sub) -> None:
    """Add ``motioncard export`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("export", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", metavar="LOG", help="MCAP recording")
    p.add_argument("--csv", metavar="DIR", help="write one CSV per channel to DIR")
    p.add_argument("--candump", metavar="FILE", help="write the raw frames as a candump -L log")
    p.add_argument("--interface", default="vcan0", help="interface name in the candump log (default vcan0)")
    p.add_argument("--direction", choices=("rx", "tx", "both"), default="both",
                   help="which frames go to the candump log (default both)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard export`` with its parsed ``args``; the exit status."""
    from driver.analysis.export import export_candump, export_csv
    from driver.recording.reader import read_log
    from machine.errors import MotionCardError

    if not args.csv and not args.candump:
        raise MotionCardError("nothing to do: give --csv DIR and/or --candump FILE")
    contents = read_log(args.log)
    if not contents.recovery.complete:
        print(f"{args.log}: {contents.recovery.describe()}", file=sys.stderr)
    if args.csv:
        for path in export_csv(contents, args.csv):
            print(f"wrote {path}")
    if args.candump:
        dirs = ("rx", "tx") if args.direction == "both" else (args.direction,)
        n = export_candump(contents, args.candump, args.interface, dirs)
        print(f"wrote {n} frames to {args.candump}")
    return 0
