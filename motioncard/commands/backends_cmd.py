"""``motioncard backends``: the cards a run can drive: the built-in CAN card and the installed plug-ins."""

from __future__ import annotations

import argparse
import json
import sys

HELP = "list the card backends a run can use: the built-in CAN card and installed backend plug-ins"

EPILOG = """\
A backend plug-in is a package that declares an entry point in the group "motioncard.backends"
naming a factory open_card(machine, *, clock, realtime) that returns a CardBackend
(driver/card/backend.py); `motioncard run --backend NAME` and `motioncard table1 --backend NAME`
then drive it. examples/vendor_card_backend is one: pip install -e examples/vendor_card_backend.

examples:
  motioncard backends
  motioncard backends --json
"""


def add_parser(sub) -> None:
    """Add ``motioncard backends`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("backends", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print the list as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard backends`` with its parsed ``args``; the exit status."""
    from driver.card.plugins import BUILT_IN, backend_plugins, shadowing
    plugins = backend_plugins()
    for line in shadowing():
        print(f"motioncard: warning: {line}", file=sys.stderr)
    rows = [{"name": BUILT_IN, "kind": "built-in", "target": "driver.card.can_backend:CanBackend",
             "distribution": "motioncard", "version": _version()}]
    rows += [{"name": p.name, "kind": "plug-in", **{k: v for k, v in p.metadata().items() if k != "name"}}
             for p in sorted(plugins.values(), key=lambda p: p.name)]
    if args.json:
        print(json.dumps(rows))
        return 0
    for r in rows:
        print(f"{r['name']:20} {r['kind']:9} {r['target']}  ({r['distribution']} {r['version']})")
    return 0


def _version() -> str:
    from machine.version import __version__
    return __version__
