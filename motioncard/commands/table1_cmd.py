"""``motioncard table1``: the paper's circular tests, both feeds x cases A, B, C, next to Table I."""

from __future__ import annotations

import argparse
import json
import sys
import time

from .common import load_machine_arg
from .run_common import (
    DEFAULT_LOG_DIR,
    add_run_args,
    explicit_channel,
    live_spec,
    load_design,
    positions_by_sdo,
    realtime_settings,
    run_bus,
    stamp,
)

HELP = "reproduce the paper's Table I: circular tests at 5000 and 600 mm/min for cases A, B and C (--cases)"

EPILOG = """\
Runs a circular test per feed and case (six for the paper's A, B, C; --cases picks them), each with
its own emulator process, so every run starts from rest at the origin; writes one MCAP file per
run under logs/<time>-table1/, and prints the RMS contour and
tracking errors next to the paper's Table I (Yeh & Sun 2013). The paper does not give the circle
radius; --radius sets it (default 30 mm).

With --attach every case starts where the table started: before each case after the first, the
axes move back there (a straight move at half the velocity limits, logged as
return-<case>-<feed>.mcap), as a circle ends away from its start and the machine would otherwise
walk out of its soft limits; after the last case they return too.

A shared or virtualised host may stall a process for tens of ms now and then, whatever its
priority. A real-time run whose nodes tripped their SYNC timeout during such a stall (the run says
so) is run again, up to --stall-retries times; one whose SYNC gap was just under the timeout
(within 30 %: the nodes, on their own clock and after their own delivery delay, can see it past)
once. A trip that followed no
stall, or a fault that is not a watchdog trip (EMCY 0x8250), is never run again. The stalled run's
log is kept under logs/<time>-table1/stalled/ and the table says which runs were repeated.

examples:
  motioncard table1
  motioncard table1 --mode lockstep --json
  motioncard table1 --mode lockstep --cases C --profile cia402
"""

FEEDS = (5000.0, 600.0)
RETURN_TOLERANCE_MM = 0.01    # --attach: closer than this to the table's start, no return move
RETURN_FEED_FRACTION = 0.5    # the return move's speed: this fraction of the slowest axis's velocity limit


def add_parser(sub) -> None:
    """Add ``motioncard table1`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("table1", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--log-dir", metavar="DIR", help="where the six MCAP files go (default logs/<time>-table1)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--cases", default="A,B,C", metavar="LIST",
                   help="the cases to run, comma-separated (default A,B,C, the paper's; beyond it CCC, CFF, CCF, "
                        "CCFT, which need their settings in the machine file, and installed case plug-ins (motioncard cases); "
                        "all: every case the machine can run)")
    p.add_argument("--stall-retries", type=int, default=4, metavar="N",
                   help="run a case again when a host stall tripped the nodes' SYNC timeout, up to N times (default 4)")
    add_run_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard table1`` with its parsed ``args``; the exit status."""
    from pathlib import Path

    from driver.bus.config import choose_bus
    from driver.control.scheduler import Mode
    from driver.motion.trajectory import circle_test
    from machine.errors import MotionCardError
    from motioncard.run.runner import StopFlag

    if not 0 <= args.stall_retries <= 10:
        raise MotionCardError(f"--stall-retries {args.stall_retries}: must be in [0, 10]")
    from driver.control.cases import Case
    every = args.cases.strip().lower() == "all"
    cases = Case.parse_list(args.cases)
    if every:
        for line in Case.problems():                  # a broken plug-in is left out of "all": say so
            print(f"motioncard: warning: {line}", file=sys.stderr)
    machine = load_machine_arg(args)
    mode = Mode.parse(args.mode)
    doc = load_design(machine, args.design)
    cases = [c.value for c in _runnable(machine, doc, cases, every)]
    log_dir = Path(args.log_dir) if args.log_dir else DEFAULT_LOG_DIR / f"{stamp()}-table1"
    live = live_spec(args, machine.period_s)
    plugin = args.backend != "can"                    # a backend plug-in: no bus (run_bus says why not --attach)
    base_choice = None if plugin else choose_bus(args)
    if plugin and args.attach:
        run_bus(args)
    if not args.json:
        from design import jit
        print(jit.describe(), file=sys.stderr)
    if not args.json and base_choice is not None:
        print(base_choice.describe(), file=sys.stderr)
    realtime, emulator_cpu = realtime_settings(args)
    results, outcomes = [], []
    t_start = time.monotonic()
    total = len(FEEDS) * len(cases)
    home = positions_by_sdo(base_choice, machine) if args.attach else None
    with StopFlag() as stop:
        for feed in FEEDS:
            traj = circle_test(machine, args.radius, feed, args.direction, turns=args.turns)
            for case_name in cases:
                if home is not None and outcomes and not _return_to(args, machine, doc, mode, base_choice, home,
                                                                    log_dir, case_name, feed, stop):
                    break
                label = f"[{len(outcomes) + 1}/{total}] case {case_name} {feed:g} mm/min"
                if not args.json:
                    print(f"{label}: {traj.duration_s:.1f} s of trajectory ...", file=sys.stderr, flush=True)
                outcome, attempt = _run_retrying_stalls(
                    args, machine, doc, mode, base_choice, traj, case_name, log_dir / f"{case_name}-{feed:g}.mcap",
                    label, realtime, emulator_cpu, stop, live)
                outcomes.append(outcome)
                results.append(_result_row(case_name, feed, outcome, attempt))
                if stop():
                    break
            if stop():
                break
        if home is not None and outcomes and not stop():              # leave the machine where it was found
            _return_to(args, machine, doc, mode, base_choice, home, log_dir, "end", 0.0, stop)
    elapsed = time.monotonic() - t_start
    if args.json:
        print(json.dumps({"results": results, "radius_mm": args.radius, "mode": mode.value,
                          "elapsed_s": elapsed, "log_dir": str(log_dir)}))
    else:
        _print_table(results, args.radius, mode.value, elapsed, log_dir)
    if stop():
        return 130
    return 0 if all(o.ok for o in outcomes) and len(outcomes) == total else 1


def _return_to(args, machine, doc, mode, choice, home, log_dir, case_name, feed, stop) -> bool:
    """With --attach, before every case but the first and after the last: the axes back to where the
    table started (a circle ends away from its start, and the next would start there), as a straight
    rest-to-rest move at half the velocity limits, logged as return-<case>-<feed>.mcap (after the
    last: return-end-0.mcap). True when they are there."""
    from driver.control.cases import Case
    from driver.motion.jog import linear_move
    from motioncard.run.runner import RunSpec, run_case
    here = positions_by_sdo(choice, machine)
    if max(abs(a - b) for a, b in zip(here, home)) <= RETURN_TOLERANCE_MM:
        return True
    feed_mm_min = RETURN_FEED_FRACTION * min(a.limits.max_velocity_mm_s for a in machine.axes) * 60.0
    traj = linear_move(machine, here, home, feed_mm_min, "return to the table's start", params={"kind": "return"})
    spec = RunSpec(case=Case.A, trajectory=traj, mode=mode, log_path=log_dir / f"return-{case_name}-{feed:g}.mcap",
                   attach=True, label=traj.description, emulator_args=args.emulator_arg)
    outcome = run_case(spec, machine, doc, choice, stop, {"label": spec.label})
    if not outcome.ok:
        print(f"table1: returning to the start before case {case_name} {feed:g} mm/min: "
              f"{outcome.result.status.value} ({outcome.result.message}); the table stops here", file=sys.stderr)
    return outcome.ok


def _runnable(machine, doc, cases, every: bool):
    """The cases to run, checked before the first run: a named case the machine cannot run (a case beyond
    the paper without its settings) is an error now, not after the runs before it; ``all`` leaves such
    cases out and says which and why."""
    from driver.control.controller import Controller
    from machine.errors import MotionCardError
    out = []
    for case in cases:
        try:
            Controller(machine, doc, case)
        except MotionCardError as exc:
            if not every:
                raise
            print(f"table1: --cases all: leaving out case {case.value}: {exc}", file=sys.stderr)
            continue
        out.append(case)
    return out


def _run_retrying_stalls(args, machine, doc, mode, base_choice, traj, case_name: str, log_path, label: str,
                         realtime, emulator_cpu, stop, live=None):
    """Run one case; run it again (up to --stall-retries times) while a host stall tripped the nodes'
    SYNC timeout, keeping each stalled log under stalled/. Returns (outcome, retries made)."""
    from driver.control.cases import Case
    from motioncard.run.runner import RunSpec, private_channel, retry_host_stalls, run_case

    def once():
        choice = base_choice if args.attach or base_choice is None else private_channel(base_choice,
                                                                                         explicit_channel(args))
        spec = RunSpec(case=Case(case_name), trajectory=traj, mode=mode, log_path=log_path,
                       attach=args.attach, label=label, realtime=realtime, emulator_cpu=emulator_cpu,
                       emulator_args=args.emulator_arg, live=live, backend=args.backend)
        return run_case(spec, machine, doc, choice, stop, {"label": label, "table1": "true"})
    return retry_host_stalls(once, log_path, args.stall_retries, stop, label)


def _result_row(case_name: str, feed: float, outcome, attempt: int) -> dict:
    """One row of the table: this run's figures beside the paper's."""
    from machine.paper import PaperCase, paper_case, table_i
    s = outcome.summary()
    # a case beyond the paper has no figure of its own: it is set beside the paper's best, case C
    beside = paper_case(case_name) or PaperCase.C
    paper = table_i(feed, beside)
    return {"case": case_name, "feed_mm_min": feed, "contour_rms_mm": s["contour_rms_mm"],
            "tracking_rms_mm": s["tracking_rms_mm"], "contour_max_mm": s["contour_max_mm"],
            "tracking_max_mm": s["tracking_max_mm"], "status": s["status"], "log": s["log"],
            "stall_retries": attempt, "paper_case": str(beside),
            "paper_contour_rms_mm": paper.contour_rms_mm, "paper_tracking_rms_mm": paper.tracking_rms_mm}


def _print_table(results, radius, mode, elapsed, log_dir) -> None:
    print(f"Table I, circular tests, radius {radius:g} mm, {mode} mode ({elapsed:.0f} s); RMS errors in mm, "
          "this run / paper" + ("; a case beyond the paper is set beside the paper's case C (ratio in brackets)"
                                if any(r["paper_case"] != r["case"] for r in results) else ""))
    cases = list(dict.fromkeys(r["case"] for r in results))
    print(f"{'feed':>13} {'metric':<9} " + " ".join(f"{'case ' + c:>19}" for c in cases))
    for feed in FEEDS:
        rows = {r["case"]: r for r in results if r["feed_mm_min"] == feed}
        for metric in ("contour", "tracking"):
            cells = []
            for c in cases:
                r = rows.get(c)
                if r is None:
                    cells.append(f"{'-':>19}")
                elif r["paper_case"] != r["case"]:
                    ratio = r[metric + "_rms_mm"] / r["paper_" + metric + "_rms_mm"]
                    cells.append(f"{r[metric + '_rms_mm']:9.4f} [C x{ratio:4.2f}]")
                else:
                    cells.append(f"{r[metric + '_rms_mm']:9.4f} / {r['paper_' + metric + '_rms_mm']:7.4f}")
            print(f"{feed:>6g} mm/min {metric:<9} " + " ".join(cells))
    bad = [r for r in results if r["status"] != "completed"]
    for r in bad:
        print(f"case {r['case']} at {r['feed_mm_min']:g} mm/min did not complete: {r['status']}")
    for r in results:
        if r["stall_retries"] and r["status"] == "completed":
            print(f"case {r['case']} at {r['feed_mm_min']:g} mm/min was run {r['stall_retries'] + 1} times: "
                  "host stalls tripped the nodes' SYNC timeout before (logs under stalled/)")
    print(f"logs: {log_dir}/")
    if len(results) < len(FEEDS) * len(cases):
        print("(not every feed was run)")
