"""``motioncard replay``: a recording's frames onto a bus, or its controller re-run offline."""

from __future__ import annotations

import argparse
import json
import sys

HELP = "replay a recording: frames onto a bus (--to-bus), the controller offline (--check), or to viewers (--live)"

EPILOG = """\
--to-bus re-emits the recorded frames with their original relative timing divided by --rate, like
canplayer; by default the frames the controller sent (NMT, SYNC, commands), which drive an emulator;
--direction both also replays the nodes' answers, for a monitor.

--check re-runs the controller from the log's own metadata (machine, design, case, trajectory)
against the recorded feedback and verifies every recorded D/A code and voltage bit for bit. On a
divergence it names the first tick, the axis, the recorded and recomputed values, and exits 1.
--design FILE checks against another design document instead of the recorded one.

--live [HOST:]PORT serves the recording to Foxglove viewers as the run served it (--live on run):
the log's topics at their recorded pace divided by --rate, decimated to --live-rate per topic,
/events in full, /can with --live-can, and the polar contour error (/polar) rebuilt from the
recorded positions. Bound to 127.0.0.1 unless a host is given.

examples:
  motioncard replay logs/run.mcap --check
  motioncard replay logs/run.mcap --to-bus -i local -c mc0 --rate 0.5
  motioncard replay logs/run.mcap --live 8765 --loop
"""


def add_parser(sub) -> None:
    """Add ``motioncard replay`` and its options to ``sub`` (the subparsers)."""
    from driver.bus.config import add_bus_args

    from .run_common import add_live_args
    p = sub.add_parser("replay", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", metavar="LOG", help="MCAP recording")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--to-bus", action="store_true", help="re-emit the recorded frames onto the bus")
    what.add_argument("--check", action="store_true", help="re-run the controller and compare its commands")
    p.add_argument("--rate", type=float, default=1.0, help="--to-bus, --live: speed factor (2 = twice as fast; default 1)")
    p.add_argument("--loop", action="store_true", help="--to-bus, --live: start again at the end, until Ctrl-C")
    p.add_argument("--direction", choices=("tx", "rx", "both"), default="tx",
                   help="--to-bus: which recorded frames to send (default tx: what the controller sent)")
    p.add_argument("--design", metavar="FILE", help="--check: use this design document instead of the recorded one")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_live_args(p, exclusive=what)
    add_bus_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard replay`` with its parsed ``args``; the exit status."""
    from driver.recording.reader import read_log
    from machine.errors import MotionCardError

    contents = read_log(args.log)
    if not contents.recovery.complete and not args.json:
        print(f"{args.log}: {contents.recovery.describe()}", file=sys.stderr)
    if args.check:
        return _check(args, contents)
    if not args.rate > 0:
        raise MotionCardError(f"--rate {args.rate:g}: must be > 0")
    if args.live:
        return _live(args, contents)
    return _to_bus(args, contents)


def _live(args, contents) -> int:
    from driver.analysis.live_replay import replay_live
    from driver.recording.runlog import RunLog
    from motioncard.run.runner import StopFlag

    from .run_common import live_spec
    spec = live_spec(args, RunLog(contents).machine.period_s)
    with StopFlag() as stop:
        stats = replay_live(contents, spec, args.rate, args.loop, stop,
                            on_serving=lambda url: print(f"live: {url} (replaying {args.log})", file=sys.stderr, flush=True))
    summary = {"served": stats.served, "passes": stats.passes, "max_late_ms": stats.max_late_s * 1e3}
    print(json.dumps(summary) if args.json else
          f"served {stats.served} messages in {stats.passes} pass(es), latest {stats.max_late_s * 1e3:.2f} ms behind its time")
    return 0


def _check(args, contents) -> int:
    from design.document import load_document
    from driver.analysis.replay import check
    from driver.recording.runlog import RunLog

    result = check(RunLog(contents), load_document(args.design) if args.design else None)
    if args.json:
        d = result.divergence
        print(json.dumps({"ok": result.ok, "ticks_checked": result.ticks,
                          "divergence": None if d is None else d.__dict__}))
    elif result.ok:
        print(f"replay check passed: {result.ticks} ticks, every D/A code and voltage reproduced bit for bit")
    else:
        print(f"replay check FAILED: {result.divergence.describe()}")
    return 0 if result.ok else 1


def _to_bus(args, contents) -> int:
    from driver.analysis.replay import recorded_frames, replay_to_bus
    from driver.bus.config import choose_bus, open_bus
    from motioncard.run.runner import StopFlag

    dirs = ("rx", "tx") if args.direction == "both" else (args.direction,)
    frames = recorded_frames(contents, dirs)
    choice = choose_bus(args)
    print(choice.describe(), file=sys.stderr)
    bus = open_bus(choice)
    duration = (frames[-1][0] - frames[0][0]) / 1e9 / args.rate if frames else 0.0
    print(f"replaying {len(frames)} frames ({duration:.1f} s){' in a loop' if args.loop else ''}", file=sys.stderr)
    try:
        with StopFlag() as stop:
            stats = replay_to_bus(frames, bus, args.rate, args.loop, stop)
    finally:
        bus.shutdown()
    # the local bus never waits for a listener that does not read: what it could not hand over is counted
    undelivered = getattr(bus, "stats", {}).get("dropped_full")
    summary = {"sent": stats.sent, "passes": stats.passes, "errors": stats.errors, "max_late_ms": stats.max_late_s * 1e3,
               "undelivered": undelivered}
    print(json.dumps(summary) if args.json else
          f"sent {stats.sent} frames in {stats.passes} pass(es), {stats.errors} send errors, "
          f"latest frame {stats.max_late_s * 1e3:.2f} ms behind its time"
          + (f", {undelivered} deliveries dropped by listeners that did not keep up" if undelivered else ""))
    return 0 if stats.errors == 0 else 1
