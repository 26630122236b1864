"""The ``motioncard`` command: one subcommand per job, each in ``motioncard.commands``."""

from __future__ import annotations

import argparse
import importlib
import sys

from machine.errors import MotionCardError

from . import __version__

# subcommand name -> module in motioncard.commands (imported only when used, to keep start-up fast)
COMMANDS = {
    "design": "design_cmd",
    "emulate": "emulate_cmd",
    "probe": "probe_cmd",
    "run": "run_cmd",
    "home": "home_cmd",
    "jog": "jog_cmd",
    "plan": "plan_cmd",
    "table1": "table1_cmd",
    "report": "report_cmd",
    "replay": "replay_cmd",
    "export": "export_cmd",
    "bench": "bench_cmd",
    "sweep": "sweep_cmd",
    "identify": "identify_cmd",
    "calibrate": "calibrate_cmd",
    "eds": "eds_cmd",
    "layout": "layout_cmd",
    "backends": "backends_cmd",
    "cases": "cases_cmd",
}

DESCRIPTION = """\
Hardware-in-the-loop motion card emulator and driver for CNC feed drives.

Designs the axis controllers of Yeh & Sun (2013) from identified velocity-loop models, proves them
against emulated servo packs over a CAN bus, and records every signal to MCAP.
"""


def build_parser() -> argparse.ArgumentParser:
    """The ``motioncard`` command line: every subcommand's parser (imports no numerics)."""
    parser = argparse.ArgumentParser(prog="motioncard", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"motioncard {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, module in COMMANDS.items():
        mod = importlib.import_module(f"motioncard.commands.{module}")
        mod.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``motioncard`` with ``argv`` (None: the process's); the exit status (2 for an expected
    error, printed in one line).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        from design import jit                   # here, not at the top: building the parser imports no numerics
        jit.check()
        return int(args.func(args) or 0)
    except MotionCardError as exc:
        print(f"motioncard: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("motioncard: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
