"""``motioncard cases``: the control cases a run can use: the built-in ones and installed plug-ins."""

from __future__ import annotations

import argparse
import json
import sys

HELP = "list the control cases: the paper's A, B, C, those beyond it, and installed case plug-ins"

EPILOG = """\
A case plug-in is a package that declares an entry point in the group "motioncard.cases" naming a
ControlCase (driver/control/cases.py): which built-in blocks it runs (observer, feedforward, CCC,
friction feedforward) and a design(machine, design_doc) function giving each axis's feedforward.
`motioncard run --case NAME`, `table1 --cases NAME`, a sweep's case, `design --case NAME` and
`replay --check` then use it like a built-in case. examples/zpetc_case is one (Tomizuka's ZPETC):
pip install -e examples/zpetc_case.

examples:
  motioncard cases
  motioncard cases --json
"""


def add_parser(sub) -> None:
    """Add ``motioncard cases`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("cases", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print the list as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard cases`` with its parsed ``args``; the exit status."""
    from driver.control.cases import Case
    from machine.version import __version__
    rows = []
    for c in Case:
        origin = c.plugin.metadata() if c.plugin else {"distribution": "motioncard", "version": __version__}
        rows.append({"name": c.name, "kind": "plug-in" if c.plugin else "built-in", "summary": c.summary,
                     "paper": c.paper, **c.laws(), **origin})
    for line in Case.problems():
        print(f"motioncard: warning: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(rows))
        return 0
    for r in rows:
        print(f"{r['name']:8} {r['kind']:9} {r['summary']}  ({r['distribution']} {r['version']})")
    return 0
