"""``motioncard emulate``: the emulated servo packs as a separate process on a bus."""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys

from .common import add_machine_arg, load_machine_arg

HELP = "run the emulated servo packs (one CANopen-style node per axis) on a bus until Ctrl-C/SIGTERM"

EPILOG = """\
Each axis of the machine file becomes node <index + 1>. The nodes boot (boot-up message), wait in
PRE-OPERATIONAL for an NMT start, and then answer every SYNC with their feedback frame, per the
timing contract of design/timing.py. Frames are documented in driver/protocol.py and in the DBC
file driver/data/motioncard.dbc.

examples:
  motioncard emulate                       # default bus: vcan0 if present, else the local bus
  motioncard emulate -i local -c mc0 --ideal
  motioncard emulate -i socketcan -c vcan0 --seed 7
"""


def add_parser(sub) -> None:
    from driver.busconfig import add_bus_args
    p = sub.add_parser("emulate", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_machine_arg(p)
    add_bus_args(p)
    g = p.add_argument_group("emulated effects (default: as in the machine file)")
    g.add_argument("--ideal", action="store_true",
                   help="switch every effect off: no friction, disturbance, noise, mismatch, encoder quantization")
    for name in ("friction", "disturbance", "noise", "mismatch"):
        g.add_argument(f"--no-{name}", action="store_true", help=f"switch {name} off")
    g.add_argument("--no-quantization", action="store_true",
                   help="exact encoder positions (also sent as float64 mm, TPDO2)")
    g.add_argument("--seed", type=int, help="seed of the measurement noise")
    g.add_argument("--watchdog-misses", type=int, metavar="N", help="consecutive missed commands that trip a node")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def emulator_settings_from_args(machine, args: argparse.Namespace):
    from motioncard.errors import MotionCardError
    em = machine.emulator
    changes = {}
    if args.ideal:
        changes.update(friction=False, disturbance=False, noise=False, mismatch=False, encoder_quantization=False)
    for name in ("friction", "disturbance", "noise", "mismatch"):
        if getattr(args, f"no_{name}"):
            changes[name] = False
    if args.no_quantization:
        changes["encoder_quantization"] = False
    if args.seed is not None:
        if args.seed < 0:
            raise MotionCardError(f"--seed {args.seed}: must be >= 0")
        changes["seed"] = args.seed
    if args.watchdog_misses is not None:
        if not 1 <= args.watchdog_misses <= 1000:
            raise MotionCardError(f"--watchdog-misses {args.watchdog_misses}: must be in [1, 1000]")
        changes["watchdog_misses"] = args.watchdog_misses
    return dataclasses.replace(machine, emulator=dataclasses.replace(em, **changes))


def run(args: argparse.Namespace) -> int:
    from driver.busconfig import choose_bus, open_bus
    from driver.busload import bus_load, check_bus_load
    from emulator.server import Emulator

    machine = emulator_settings_from_args(load_machine_arg(args), args)
    load = bus_load(len(machine.axes), machine.period_s, machine.bitrate_bps,
                    high_resolution_position=not machine.emulator.encoder_quantization,
                    heartbeat_period_s=machine.emulator.heartbeat_period_s)
    warning = check_bus_load(load)
    choice = choose_bus(args)
    bus = open_bus(choice)
    stop = {"flag": False}

    def _stop(signum, frame):
        stop["flag"] = True
    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    emu = Emulator(bus, machine)
    if not args.quiet:
        print(choice.describe(), file=sys.stderr)
        print(f"emulating {machine.name}: " + ", ".join(f"axis {n.spec.name} = node {n.node_id}" for n in emu.nodes)
              + f"; {load.describe()}", file=sys.stderr)
        if warning:
            print(warning, file=sys.stderr)
        print("ready (Ctrl-C to stop)", file=sys.stderr, flush=True)
    try:
        emu.run(lambda: stop["flag"])
    finally:
        bus.shutdown()
    if not args.quiet:
        c = emu.counters()
        print("stopped: " + ", ".join(f"{k} {v}" for k, v in c.items()), file=sys.stderr)
    return 0
