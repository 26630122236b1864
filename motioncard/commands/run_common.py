"""What ``motioncard run`` and ``motioncard table1`` share: arguments, design loading, log paths."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .common import add_machine_arg, add_profile_arg

DEFAULT_RADIUS_MM = 30.0
DEFAULT_LOG_DIR = Path("logs")


def add_run_args(p: argparse.ArgumentParser, circle: bool = True) -> None:
    """The arguments of a run: machine, profile, design, mode, (the circle's,) attach, emulator, real
    time, live view and bus."""
    from driver.bus.config import add_bus_args
    add_machine_arg(p)
    add_profile_arg(p)
    p.add_argument("--design", metavar="FILE", help="design document from `motioncard design --json` "
                                                    "(default: designed now from the machine file)")
    p.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime",
                   help="realtime: SYNC on an absolute 1 ms grid; lockstep: next SYNC as soon as a cycle is "
                        "done (deterministic, faster than real time). Default realtime")
    if circle:
        p.add_argument("--radius", type=float, default=DEFAULT_RADIUS_MM, metavar="MM",
                       help=f"circle radius in mm (the paper does not give it; default {DEFAULT_RADIUS_MM:g})")
        p.add_argument("--direction", choices=("ccw", "cw"), default="ccw", help="circle direction (default ccw)")
        p.add_argument("--turns", type=float, default=1.0, help="measured turns of the circle (default 1)")
    p.add_argument("--attach", action="store_true",
                   help="use the emulator (or the real nodes) already running on the given bus instead of starting one")
    p.add_argument("--emulator-arg", action="append", default=[], metavar="ARG",
                   help="extra argument for the emulator process, repeatable (e.g. --emulator-arg=--ideal)")
    p.add_argument("--no-rt", action="store_true",
                   help="realtime mode without SCHED_FIFO, CPU affinity and mlockall (timer slack and gc stay)")
    p.add_argument("--backend", default="can", metavar="NAME",
                   help="the card: can (default: the CANopen nodes on the bus, the run's own emulator or real "
                        "ones) or an installed backend plug-in (`motioncard backends` lists them; the bus flags "
                        "and --attach are then unused)")
    add_live_args(p)
    add_bus_args(p)


def add_live_args(p: argparse.ArgumentParser, exclusive=None) -> None:
    """``--live [HOST:]PORT``, ``--live-rate``, ``--live-can``, ``--live-wait``: the run served to
    Foxglove viewers (``exclusive``: a mutually exclusive group that ``--live`` joins)."""
    g = p.add_argument_group("live view (Foxglove WebSocket protocol; the manual: Watching a run live)")
    (exclusive or g).add_argument("--live", metavar="[HOST:]PORT",
                   help="serve the run live on ws://HOST:PORT (HOST default 127.0.0.1; any other host needs to be "
                        "given and prints a warning; PORT 0: any free port): the log's topics, and /polar")
    g.add_argument("--live-rate", type=float, default=100.0, metavar="HZ",
                   help="--live: messages per second per topic (default 100; /events always at full rate)")
    g.add_argument("--live-can", action="store_true", help="--live: also serve /can, every frame (off by default: its rate)")
    g.add_argument("--live-wait", type=float, default=0.0, metavar="S",
                   help="--live: before the run starts, wait up to S seconds for a viewer to subscribe (default 0)")


def live_spec(args, period_s: float):
    """The LiveSpec of ``--live`` (None without it), its port checked now: bad input is one line
    before anything starts; a non-loopback host prints its warning."""
    import sys

    from driver.recording.live_spec import check_port, parse_live
    if not getattr(args, "live", None):
        return None
    spec = parse_live(args.live, args.live_rate, args.live_can, period_s, args.live_wait)
    check_port(spec)
    if spec.warning():
        print(spec.warning(), file=sys.stderr)
    return spec


def load_design(machine, path: str | None) -> dict:
    """The design document of ``path``, or one computed now for ``machine`` when ``path`` is None."""
    from design import document
    from design.machine_design import design_machine
    if path:
        return document.load_document(path)
    return document.build_document(design_machine(machine))


def realtime_settings(args):
    """(controller's RealtimeSettings, the emulator's CPU for its --rt) of a real-time run."""
    from driver.card.realtime import RealtimeSettings, cpu_split
    if args.no_rt:
        return RealtimeSettings(), None
    ctl_cpu, emu_cpu = cpu_split()
    return RealtimeSettings.controller(ctl_cpu), emu_cpu


def stamp() -> str:
    """The local time as a log name's stamp (YYYYmmdd-HHMMSS)."""
    return time.strftime("%Y%m%d-%H%M%S")


def explicit_channel(args) -> bool:
    """The command line named a channel itself (``-c``), as ``args`` says."""
    return "channel" in args


def run_bus(args):
    """The bus of a run from the bus flags (python-can's conventions): a private local channel for
    the run's own emulator unless ``--attach`` or a channel was given; said on stderr unless ``--json``.
    None on a backend plug-in (``--backend``), which has no bus; with ``--attach`` that is an error."""
    import sys

    from driver.bus.config import choose_bus
    from machine.errors import MotionCardError
    from motioncard.run.runner import private_channel
    from design import jit
    if not getattr(args, "json", False):
        print(jit.describe(), file=sys.stderr)       # how the controller's laws run: compiled or interpreted
    backend = getattr(args, "backend", "can")
    if backend != "can":
        if args.attach:
            raise MotionCardError(f"--backend {backend}: --attach is for the CAN card (nodes already on a bus)")
        return None
    choice = choose_bus(args)
    if not args.attach:
        choice = private_channel(choice, explicit_channel(args))
    if not args.json:
        print(choice.describe(), file=sys.stderr)
    return choice


def positions_by_sdo(choice, machine) -> list[float]:
    """Where the axes of the nodes on the bus stand (mm, machine coordinates), read by SDO."""
    from driver.bus.config import open_bus
    from driver.card.can_backend import CanBackend
    from driver.card.configuration import read_position_counts
    bus = open_bus(choice)
    try:
        backend = CanBackend(bus, [a.node_id for a in machine.axes])
        return [read_position_counts(backend, i, a.profile) / a.counts_per_mm for i, a in enumerate(machine.axes)]
    finally:
        bus.shutdown()
