"""``motioncard report``: contouring metrics, ISO 230-4 circular-test figures and timing, from logs."""

from __future__ import annotations

import argparse
import json
import sys

HELP = "report contour/tracking errors, ISO 230-4 circular-test figures, diagnostics and timing of runs"

EPILOG = """\
Several logs are shown side by side (for example the six of a table1 run). Circle runs get the
circular deviation G (LSQ centre), radial deviation F max/min (nominal centre), and diagnostics fitted
as harmonics of the radial error: servo mismatch (ms), squareness (um/m), scaling mismatch (ppm) and
reversal spikes at the quadrant points (um); logs of one test in both directions also get the
bidirectional G(b) and the hysteresis H. --plot writes the magnified polar plot of the contour error
(x100 like the paper's Fig. 6), errors, D/A commands and disturbance estimates over time, and a
lateness histogram.

examples:
  motioncard report logs/20261213-120000-table1/*.mcap --plot out/
  motioncard report logs/run.mcap --json
"""


def add_parser(sub) -> None:
    """Add ``motioncard report`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("report", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="+", metavar="LOG", help="MCAP recordings")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--plot", metavar="DIR", help="write PNG figures to DIR")
    p.add_argument("--magnification", type=float, default=100.0, help="radial magnification of the polar plot (100)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard report`` with its parsed ``args``; the exit status."""
    from driver.analysis.report import build_report, public, text
    from driver.recording.runlog import RunLog
    from machine.errors import MotionCardError

    if not args.magnification > 0:
        raise MotionCardError(f"--magnification {args.magnification:g}: must be > 0")
    logs = [RunLog.open(p) for p in args.logs]
    report = build_report(logs)
    if args.json:
        print(json.dumps(public(report), default=float))
    else:
        print(text(report))
    if args.plot:
        from driver.analysis.plots import write_report_plots
        for path in write_report_plots(logs, args.plot, args.magnification):
            print(f"wrote {path}", file=sys.stderr)
    return 0
