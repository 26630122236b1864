"""``motioncard emulate``: the emulated servo packs as a separate process on a bus."""

from __future__ import annotations

import argparse
import signal
import sys

from machine.model import PROFILES, Profile

from .common import add_machine_arg, load_machine_arg

HELP = "run the emulated servo packs (one CANopen-style node per axis) on a bus until Ctrl-C/SIGTERM"

EPILOG = """\
Each axis of the machine file becomes node <index + 1>, a CANopen device with an SDO server and
the object dictionary of its profile (`motioncard eds`). The nodes boot (boot-up message), wait in
PRE-OPERATIONAL for an NMT start, and then answer every SYNC with their feedback, per the timing
contract of design/timing.py. Card frames are documented in driver/protocol/codec.py and in the
DBC file driver/protocol/data/motioncard.dbc; a cia402 node maps CiA 402 objects (default RPDO1
0x6040 + 0x60FF, TPDO1 0x6041 + 0x6064) and can be remapped by SDO in PRE-OPERATIONAL.

The machine around each axis is emulated too: the limit switches, home switch and encoder index
of [axes.<n>.emulator] (card: status word bits 8-10 and 0x2015; cia402: 0x60FD, and the drive
stops itself at a limit switch, EMCY 0x8612), and one E-stop input for the whole machine:
SIGUSR1 presses it, SIGUSR2 releases it (card: status word bit 11, 0x2015 bit 3; cia402: 0x60FD
bit 16, the drive quick-stops, sends EMCY 0x9000 and will not switch on while it is pressed).

examples:
  motioncard emulate                       # default bus: vcan0 if present, else the local bus
  motioncard emulate -i local -c mc0 --ideal
  motioncard emulate -i local -c mc0 --profile cia402
  motioncard emulate -i socketcan -c vcan0 --seed 7
  kill -USR1 <pid of motioncard emulate>   # press the E-stop (kill -USR2: release it)
"""


def add_parser(sub) -> None:
    """Add ``motioncard emulate`` and its options to ``sub`` (the subparsers)."""
    from driver.bus.config import add_bus_args
    p = sub.add_parser("emulate", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_machine_arg(p)
    add_bus_args(p)
    p.add_argument("--profile", choices=PROFILES, type=Profile,
                   help="device profile of every node: card (D/A code + encoder count PDOs) or cia402 "
                        "(a CiA 402 servo drive: PP, PV, homing, IP, CSP, CSV; `motioncard eds --profile "
                        "cia402` writes its EDS); default: each axis's `profile` in the machine file")
    g = p.add_argument_group("emulated effects (default: as in the machine file)")
    g.add_argument("--ideal", action="store_true",
                   help="switch every effect off: no friction, disturbance, noise, mismatch, encoder quantization")
    for name in ("friction", "disturbance", "noise", "mismatch"):
        g.add_argument(f"--no-{name}", action="store_true", help=f"switch {name} off")
    g.add_argument("--no-quantization", action="store_true",
                   help="exact encoder positions (also sent as float64 mm, TPDO2)")
    g.add_argument("--seed", type=int, help="seed of the measurement noise")
    g.add_argument("--watchdog-misses", type=int, metavar="N", help="consecutive missed commands that trip a node")
    g.add_argument("--sync-timeout-ms", type=float, metavar="MS",
                   help="trip when no SYNC arrives this long while a command is held (0: never)")
    r = p.add_argument_group("real-time measures")
    r.add_argument("--rt", action="store_true",
                   help="timer slack 1 ns, SCHED_FIFO and mlockall where permitted (said at start-up)")
    r.add_argument("--cpu", type=int, default=None, metavar="N", help="with --rt: pin the emulator to CPU N")
    r.add_argument("--anticipate-us", type=float, default=None, metavar="US",
                   help="poll instead of sleeping from this long before the next SYNC is due "
                        "(default: 250 with --rt, else 0)")
    r.add_argument("--idle-poll-us", type=float, default=0.0, metavar="US",
                   help="after any frame, poll this long before sleeping (for lockstep pacing; default 0)")
    r.add_argument("--command-window-us", type=float, default=None, metavar="US",
                   help="after a SYNC, poll up to this long for the cycle's commands before sleeping "
                        "(default: 500 with --rt, else 0)")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def emulator_settings_from_args(machine, args: argparse.Namespace):
    """The machine with the command-line overrides of its emulator settings, validated like the file."""
    from machine.overrides import with_overrides
    switches = {}
    if args.ideal:
        switches.update(friction=False, disturbance=False, noise=False, mismatch=False, encoder_quantization=False)
    for name in ("friction", "disturbance", "noise", "mismatch"):
        if getattr(args, f"no_{name}"):
            switches[name] = False
    if args.no_quantization:
        switches["encoder_quantization"] = False
    machine = with_overrides(machine, {f"emulator.{k}": v for k, v in switches.items()}, source="emulator switches")
    if getattr(args, "profile", None):
        machine = with_overrides(machine, {f"axes.{a.name}.profile": args.profile for a in machine.axes},
                                 source=f"--profile {args.profile}")
    for flag, path, value, shown in (
            ("--seed", "emulator.seed", args.seed, args.seed),
            ("--watchdog-misses", "emulator.watchdog_misses", args.watchdog_misses, args.watchdog_misses),
            ("--sync-timeout-ms", "emulator.sync_timeout_s",
             None if args.sync_timeout_ms is None else args.sync_timeout_ms / 1e3, args.sync_timeout_ms)):
        if value is not None:
            machine = with_overrides(machine, {path: value}, source=f"{flag} {shown:g}")
    return machine


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard emulate`` with its parsed ``args``; the exit status."""
    from driver.bus.config import choose_bus, open_bus
    from driver.protocol.busload import bus_load, check_bus_load
    from emulator.server import Emulator
    from machine.errors import MotionCardError

    machine = emulator_settings_from_args(load_machine_arg(args), args)
    load = bus_load(len(machine.axes), machine.period_s, machine.bitrate_bps,
                    high_resolution_position=not machine.emulator.encoder_quantization,
                    heartbeat_period_s=machine.emulator.heartbeat_period_s,
                    profile="io" if all(a.profile == "cia406" for a in machine.axes) else
                    "cia402" if all(a.profile == "cia402" for a in machine.axes) else "card")
    warning = check_bus_load(load)
    from driver.card import realtime as rt
    anticipate = args.anticipate_us if args.anticipate_us is not None else (250.0 if args.rt else 0.0)
    window = args.command_window_us if args.command_window_us is not None else (500.0 if args.rt else 0.0)
    for flag, value in (("--anticipate-us", anticipate), ("--command-window-us", window),
                        ("--idle-poll-us", args.idle_poll_us)):
        if not 0 <= value <= 1e6:
            raise MotionCardError(f"{flag} {value:g}: must be in [0, 1000000]")
    choice = choose_bus(args)
    bus = open_bus(choice)
    in_effect = rt.apply(rt.RealtimeSettings.emulator(args.cpu)) if args.rt else {}
    stop = {"flag": False}

    def _stop(signum, frame):
        stop["flag"] = True
    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    emu = Emulator(bus, machine)

    def _estop(signum, frame):
        pressed = signum == signal.SIGUSR1
        emu.set_estop(pressed)
        if not args.quiet:
            print(f"E-stop {'pressed' if pressed else 'released'} ({signal.Signals(signum).name})", file=sys.stderr, flush=True)
    signal.signal(signal.SIGUSR1, _estop)
    signal.signal(signal.SIGUSR2, _estop)
    if not args.quiet:
        print(choice.describe(), file=sys.stderr)
        print(f"emulating {machine.name}: " + ", ".join(
            (f"axis {n.spec.name} = node {n.node_id} ({n.profile})" if hasattr(n, "spec") else
             f"I/O module = node {n.node_id} ({n.profile})") for n in emu.nodes)
              + f"; {load.describe()}", file=sys.stderr)
        if warning:
            print(warning, file=sys.stderr)
        if in_effect:
            print("real-time measures: " + ", ".join(f"{k} {v}" for k, v in in_effect.items()), file=sys.stderr)
        print("ready (Ctrl-C to stop)", file=sys.stderr, flush=True)
    try:
        emu.run(lambda: stop["flag"], anticipate_s=anticipate * 1e-6, command_window_s=window * 1e-6,
                idle_poll_s=args.idle_poll_us * 1e-6)
    finally:
        bus.shutdown()
    if not args.quiet:
        c = emu.counters()
        print("stopped: " + ", ".join(f"{k} {v}" for k, v in c.items()), file=sys.stderr)
    return 0
