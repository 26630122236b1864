"""Arguments and helpers shared by several subcommands."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from machine.errors import MotionCardError


def add_machine_arg(parser: argparse.ArgumentParser) -> None:
    """Add ``--machine FILE|NAME`` to ``parser``."""
    parser.add_argument("--machine", metavar="FILE|NAME", default=None,
                        help="machine description (TOML file), or the name of a packaged machine "
                             "(machine/data/<name>.toml: dyna1007); default: the packaged DYNA 1007")


def add_profile_arg(parser: argparse.ArgumentParser) -> None:
    """Add ``--profile card|cia402`` to ``parser``."""
    from machine.model import PROFILES, Profile
    parser.add_argument("--profile", choices=PROFILES, type=Profile,
                        help="device profile of every axis's node, overriding the machine file's `profile`: "
                             "card (D/A code + encoder count PDOs) or cia402 (CiA 402 drives in cyclic "
                             "synchronous velocity mode, configured by SDO before the run)")


def load_machine_arg(args: argparse.Namespace):
    """The machine of ``--machine`` (default the packaged one), with ``--profile`` when the command has it."""
    from machine.model import load_machine
    machine = load_machine(args.machine)
    profile = getattr(args, "profile", None)
    if profile:
        from machine.overrides import with_overrides
        machine = with_overrides(machine, {f"axes.{a.name}.profile": profile for a in machine.axes},
                                 source=f"--profile {profile}")
    return machine


def load_tools_arg(args: argparse.Namespace):
    """The tool table of ``--tools`` (LinuxCNC's format), or None without one."""
    if not getattr(args, "tools", None):
        return None
    from driver.motion.tool_table import parse_tool_table
    from machine.files import read_text
    return parse_tool_table(read_text(args.tools, "tool table"), args.tools)


def write_text_output(text: str, path: str | None) -> None:
    """Write ``text`` to ``path`` (or stdout when None)."""
    if path is None:
        sys.stdout.write(text)
        return
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MotionCardError(f"{path}: cannot write: {exc.strerror or exc}") from None


def float_pair(text: str) -> tuple[float, float]:
    """argparse type for 'LO,HI'."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected two numbers LO,HI (for example 0,150)") from None
