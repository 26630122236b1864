"""``motioncard layout``: the Foxglove (or Lichtblick) layout that shows a log or a live run at once."""

from __future__ import annotations

import argparse

from .common import add_machine_arg, load_machine_arg, write_text_output

HELP = "print the viewer layout (Foxglove or Lichtblick) that shows the paper's signals of a log or a live run"

EPILOG = """\
The layout has plots of contour and tracking error (/path), positions against references, D/A
volts and disturbance estimates (/axis/<name>), tick lateness (/timing), the polar contour error of
a live run (/polar, a 3D panel looking down on the x/y plane) and the event log (/events).

--format foxglove (default): Foxglove's layout format; in the Foxglove app, Layouts, Import from
file. --format lichtblick: the Foxglove Studio 1.x format, which Lichtblick imports (Layouts,
Import layout). The default machine's axes (x, y) give the shipped file as it is; --machine gives
the plots of that machine's axes.

examples:
  motioncard layout > motioncard.json
  motioncard layout --format lichtblick --out motioncard-lichtblick.json
"""


def add_parser(sub) -> None:
    """Add ``motioncard layout`` and its options to ``sub`` (the subparsers)."""
    from motioncard.viewer.layouts import FORMATS
    p = sub.add_parser("layout", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_machine_arg(p)
    p.add_argument("--format", choices=FORMATS, default="foxglove", help="layout format (default foxglove)")
    p.add_argument("--out", metavar="FILE", help="write here (default standard output)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard layout`` with its parsed ``args``; the exit status."""
    from motioncard.viewer.layouts import DEFAULT_AXES, layout_text, shipped_path
    axes = tuple(load_machine_arg(args).axis_names)
    text = shipped_path(args.format).read_text(encoding="utf-8") if axes == DEFAULT_AXES else layout_text(args.format, axes)
    write_text_output(text, args.out)
    return 0
