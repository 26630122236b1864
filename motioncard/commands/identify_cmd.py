"""``motioncard identify``: measure the velocity loops over the bus and write the machine file."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .common import float_pair, load_machine_arg
from .run_common import DEFAULT_LOG_DIR, add_live_args, live_spec, realtime_settings, run_bus, stamp

HELP = "identify the axes' velocity loops over the bus (excitation, fit, check) and write the machine file"

EPILOG = """\
Each axis in turn (the others hold) moves in legs that alternate direction inside +- travel/2 of
where it stands (axes.<name>.limits.travel_mm), at two mean speeds per direction, with a PRBS on
its velocity command; a 1 Hz position loop holds it on that path. The run is an ordinary one over
the bus (own emulator, or --attach to nodes already on it), logged to MCAP with run.kind =
"identify". From the log: ARX then output-error fit of V(z) with the timing contract's z^-1
(--orders NB,NA, default the paper's 3,3), friction and command offset per direction, a Welch
frequency response with coherence, and a validation fit on a held-out leg. --out gets the machine
file with velocity_num / velocity_den replaced, unless a model is unstable or fits badly: held-out
fit below --min-fit, or a median departure from the measured frequency response above
--max-deviation where the coherence is high (then nothing is written and the exit status is 1); --report the JSON figures (default OUT.identify.json),
--plot DIR the Bode plots. --from LOG.mcap estimates again from a recorded run, without the bus.

examples:
  motioncard identify --mode lockstep --out my-mill.toml --plot plots/
  motioncard identify --machine my-mill.toml --axes x --seconds 25 --out my-mill-x.toml
  motioncard emulate -i local -c mc0 &  motioncard identify --attach -i local -c mc0 --out id.toml
  motioncard identify --from logs/20261216-identify.mcap --orders 2,2 --out id.toml --json
"""


def add_parser(sub) -> None:
    """Add ``motioncard identify`` and its options to ``sub`` (the subparsers)."""
    from driver.bus.config import add_bus_args
    from motioncard.identify.defaults import DEFAULT_MAX_FRF_DEVIATION, DEFAULT_MIN_FIT_PERCENT, DEFAULT_SECONDS
    p = sub.add_parser("identify", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    from .common import add_machine_arg, add_profile_arg
    add_machine_arg(p)
    add_profile_arg(p)
    p.add_argument("--out", metavar="FILE", required=True, help="the machine file to write (TOML)")
    p.add_argument("--from", dest="from_log", metavar="LOG.mcap", help="estimate from this identify log, run nothing")
    p.add_argument("--axes", metavar="X,Y", help="axes to identify, comma-separated (default all)")
    p.add_argument("--seconds", type=float, default=DEFAULT_SECONDS,
                   help=f"experiment length per axis in s (default {DEFAULT_SECONDS:g})")
    p.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime",
                   help="realtime: SYNC on the 1 ms grid; lockstep: as fast as the cycle allows (default realtime)")
    p.add_argument("--orders", type=_orders, default=(3, 3), metavar="NB,NA",
                   help="numerator and denominator coefficients after the leading 1 / z^-1 (default 3,3)")
    p.add_argument("--band-hz", type=float, metavar="HZ", help="upper edge of the PRBS band (default 0.2 / T)")
    p.add_argument("--amplitude", type=float, metavar="MM_S",
                   help="PRBS amplitude in mm/s (default from the acceleration limit and the nominal model)")
    p.add_argument("--speeds", type=float_pair, metavar="LO,HI",
                   help="mean leg speeds in mm/s (default 15 %% and 30 %% of the velocity limit)")
    p.add_argument("--loop-hz", type=float, default=1.0, help="bandwidth of the holding position loop (default 1)")
    p.add_argument("--min-fit", type=float, default=DEFAULT_MIN_FIT_PERCENT, metavar="PERCENT",
                   help=f"least validation fit to write the file (default {DEFAULT_MIN_FIT_PERCENT:g})")
    p.add_argument("--max-deviation", type=float, default=100 * DEFAULT_MAX_FRF_DEVIATION, metavar="PERCENT",
                   help="largest median departure of the model from the measured frequency response where the "
                        f"coherence is >= 0.97, to write the file (default {100 * DEFAULT_MAX_FRF_DEVIATION:g})")
    p.add_argument("--log", metavar="PATH", help="MCAP file of the experiment (default logs/<time>-identify.mcap)")
    p.add_argument("--report", metavar="FILE", help="JSON report (default OUT with .identify.json)")
    p.add_argument("--plot", metavar="DIR", help="write the Bode plots (PNG) here")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--attach", action="store_true",
                   help="use the emulator (or the real nodes) already on the bus instead of starting one")
    p.add_argument("--emulator-arg", action="append", default=[], metavar="ARG",
                   help="extra argument for the emulator process, repeatable")
    p.add_argument("--no-rt", action="store_true", help="realtime mode without SCHED_FIFO, CPU affinity and mlockall")
    p.add_argument("--stall-retries", type=int, default=4, metavar="N",
                   help="run the experiment again when a host stall tripped the nodes' SYNC timeout, up to N times "
                        "(default 4)")
    add_live_args(p)
    add_bus_args(p)
    p.set_defaults(func=run)


def _orders(text: str) -> tuple[int, int]:
    try:
        nb, na = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected two integers NB,NA (for example 3,3)") from None
    return nb, na


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard identify`` with its parsed ``args``; the exit status."""
    from driver.recording.runlog import RunLog
    from machine.errors import MotionCardError
    from motioncard.identify.estimate import identify_from_log
    from motioncard.identify.output import bode_plots, problems, report, report_text, write_machine_file, write_report

    if args.from_log:
        log_path = Path(args.from_log)
        if not log_path.is_file():
            raise MotionCardError(f"{log_path}: no such log")
    else:
        log_path = _experiment(args)
        if log_path is None:
            return 1
    ident = identify_from_log(RunLog.open(log_path), args.orders)
    found = problems(ident, args.min_fit, args.max_deviation / 100)
    written = None
    if not found:
        written = write_machine_file(ident, args.out, args.min_fit, args.max_deviation / 100)
    rep = report(ident)
    rep["machine_file"] = str(written) if written else None
    rep["problems"] = found
    report_path = Path(args.report) if args.report else Path(args.out).with_suffix(".identify.json")
    write_report(ident, report_path)
    if args.plot:
        rep["plots"] = [str(p) for p in bode_plots(ident, args.plot)]
    if args.json:
        print(json.dumps(rep, default=float))
    else:
        sys.stdout.write(report_text(ident))
        print(f"machine file: {written}" if written else f"machine file NOT written: {'; '.join(found)}")
        print(f"report: {report_path}")
    if found:
        print(f"motioncard: error: identify: not writing {args.out}: {'; '.join(found)}", file=sys.stderr)
        return 1
    return 0


def _experiment(args) -> Path | None:
    from driver.control.scheduler import Mode
    from machine.errors import MotionCardError
    from motioncard.identify.experiment import plans_for, run_identification
    from motioncard.run.runner import StopFlag, retry_host_stalls

    machine = load_machine_arg(args)
    axes = [a.strip() for a in args.axes.split(",")] if args.axes else None
    plans = plans_for(machine, axes, args.seconds, args.band_hz, args.amplitude, args.speeds)
    log = Path(args.log) if args.log else DEFAULT_LOG_DIR / f"{stamp()}-identify.mcap"
    live = live_spec(args, machine.period_s)
    choice = run_bus(args)
    if not args.json:
        for name, plan in plans.items():
            print(f"axis {name}: {plan.seconds:g} s, legs at {plan.speeds_mm_s[0]:.3g} / {plan.speeds_mm_s[1]:.3g} mm/s "
                  f"within +-{plan.excursion_mm / 2:.4g} mm, PRBS +-{plan.amplitude_mm_s:.3g} mm/s, bit "
                  f"{plan.bit_ticks} ticks", file=sys.stderr)
    mode = Mode.parse(args.mode)
    realtime, emulator_cpu = realtime_settings(args) if mode is Mode.REALTIME else (None, None)
    kw = {"realtime": realtime, "emulator_cpu": emulator_cpu} if realtime is not None else {}
    if not 0 <= args.stall_retries <= 10:
        raise MotionCardError(f"--stall-retries {args.stall_retries}: must be in [0, 10]")
    with StopFlag() as stop:
        outcome, _ = retry_host_stalls(
            lambda: run_identification(machine, plans, choice, mode, log, stop, attach=args.attach,
                                       loop_hz=args.loop_hz, emulator_args=args.emulator_arg, live=live, **kw),
            log, args.stall_retries, stop, "identify")
    if not outcome.ok:
        r = outcome.result
        hint = (" (an axis that does not follow its command, e.g. no gain or a disabled drive, cannot be identified)"
                if r.status.value == "following_error" else "")
        print(f"motioncard: error: identify: the experiment stopped: {r.status.value}: {r.message}{hint}; "
              f"log: {log}; nothing written", file=sys.stderr)
        return None
    return log
