"""``motioncard bench``: real-time performance and lockstep throughput, measured in one run."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from .common import add_machine_arg, load_machine_arg

HELP = "measure tick lateness, round trip, compute, log hand-off (against a bare loop) and lockstep throughput"

EPILOG = """\
One run measures: a bare loop (the same absolute-grid waiting, no bus, no work) for --seconds; the
real-time run (case circles, the emulator as a separate process on the local bus, MCAP logging on)
for --seconds; then lockstep throughput over the local bus, over python-can's virtual bus in process,
and for the pure simulation. The machine is shared and noisy: compare medians of repeated runs, and
our lateness against the bare loop's (overhead_ratio). The real-time measures in effect are listed
(SCHED_FIFO and mlockall only where the kernel permits; --no-rt asks for none of them).

--live measures the live view's cost instead (motioncard/bench/live.py): the same real-time run
without a live view, serving with no viewer, serving a viewer that subscribes to everything and
then reads nothing for 10 s, and the same at the full tick rate with /can; --repeats rounds, the
order turned each round; the medians of each variant's lateness, the ratios to the run without,
and whether every tick reached the MCAP file. --seconds is then each run's length (default 15).

examples:
  motioncard bench --seconds 60 --json
  motioncard bench --axes 3 --seconds 20
  motioncard bench --live --repeats 5
"""


def add_parser(sub) -> None:
    """Add ``motioncard bench`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("bench", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_machine_arg(p)
    p.add_argument("--seconds", type=float, default=None,
                   help="length of the bare and real-time parts (default 60; with --live, of each run: default 15)")
    p.add_argument("--axes", type=int, choices=(2, 3), default=2, help="axes (3 adds a z axis that holds still)")
    p.add_argument("--case", default="C", help="control case (default C)")
    p.add_argument("--lockstep-seconds", type=float, default=5.0, help="trajectory length of each lockstep part")
    p.add_argument("--sync-timeout-ms", type=float, default=1000.0, metavar="MS",
                   help="the emulated nodes' SYNC timeout during the real-time part (default 1000: a host stall is "
                        "measured as lateness, not ended by the watchdog; the machine file's value applies to runs)")
    p.add_argument("--no-rt", action="store_true", help="no SCHED_FIFO / mlockall (timer slack and gc stay)")
    p.add_argument("--batch-members", type=int, default=1000, metavar="N",
                   help="runs in the batch-simulator part (default 1000; 0: leave it out)")
    p.add_argument("--sweep-samples", type=int, default=500, metavar="N",
                   help="random samples per feed of the robustness sweep part (default 500, i.e. 1000 runs; 0: leave it out)")
    p.add_argument("--live", action="store_true",
                   help="measure the live view instead: off, serving, and serving a viewer that stalls (see below)")
    p.add_argument("--repeats", type=int, default=3, metavar="N", help="--live: rounds of the four variants (default 3)")
    p.add_argument("--stall-seconds", type=float, default=None, metavar="S",
                   help="--live: how long the stalled viewer reads nothing (default 10; --seconds must be at least S + 1)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard bench`` with its parsed ``args``; the exit status."""
    from driver.control.cases import Case
    from machine.errors import MotionCardError
    from motioncard.bench.realtime import run_bench

    if args.live:
        return _live(args)
    args.seconds = 60.0 if args.seconds is None else args.seconds
    if not 0.5 <= args.seconds <= 3600:
        raise MotionCardError(f"--seconds {args.seconds:g}: must be in [0.5, 3600]")
    if not 0.2 <= args.lockstep_seconds <= 600:
        raise MotionCardError(f"--lockstep-seconds {args.lockstep_seconds:g}: must be in [0.2, 600]")
    if not 1 <= args.sync_timeout_ms <= 3_600_000:
        raise MotionCardError(f"--sync-timeout-ms {args.sync_timeout_ms:g}: must be in [1, 3600000]")
    if not 0 <= args.batch_members <= 100_000:
        raise MotionCardError(f"--batch-members {args.batch_members}: must be in [0, 100000]")
    if not 0 <= args.sweep_samples <= 100_000:
        raise MotionCardError(f"--sweep-samples {args.sweep_samples}: must be in [0, 100000]")
    workdir, machine, doc, progress = _prepare(args, "bench")
    r = run_bench(machine, doc, args.seconds, Case.parse(args.case), fifo=not args.no_rt, progress=progress,
                  lockstep_s=args.lockstep_seconds, sync_timeout_s=args.sync_timeout_ms / 1e3, workdir=workdir,
                  batch_members=args.batch_members, sweep_samples=args.sweep_samples)
    if args.json:
        print(json.dumps(r))
        return 0 if r["status"] == "completed" else 1
    lat, bare = r["lateness_us"], r["bare_lateness_us"]
    print(f"{r['axes']} axes, case {r['case']}, {r['seconds']:g} s real time ({r['ticks']} ticks, {r['status']})")
    print(f"  lateness     p50 {lat['p50']:7.1f}  p99 {lat['p99']:7.1f}  p99.9 {lat['p999']:7.1f}  max {lat['max']:8.1f} us")
    print(f"  bare loop    p50 {bare['p50']:7.1f}  p99 {bare['p99']:7.1f}  p99.9 {bare['p999']:7.1f}  max {bare['max']:8.1f} us")
    print(f"  ours / bare  p50 {r['overhead_ratio']['p50']:.2f}x  p99 {r['overhead_ratio']['p99']:.2f}x")
    print(f"  later than 500 us: {100 * r['late_500us_fraction']:.3f} % of ticks; missed deadlines "
          f"{r['missed_deadlines']}, longest run {r['max_consecutive_misses']} "
          f"(bare loop: {100 * r['bare_late_500us_fraction']:.3f} %, longest run {r['bare_max_consecutive_misses']})")
    for name in ("rtt_us", "compute_us", "log_handoff_us"):
        print(f"  {name[:-3]:12s} p50 {r[name]['p50']:7.1f}  p99 {r[name]['p99']:7.1f} us")
    c = r["lockstep_cps"]
    print(f"  lockstep cycles/s: local bus {c['local_bus']:.0f}, in process (virtual) {c['in_process']:.0f}, "
          f"simulation {c['simulation']:.0f}")
    if r["batch"]:
        b = r["batch"]
        print(f"  batch: {b['members']} runs x {b['ticks']} ticks at once, {b['axis_ticks_per_s'] / 1e6:.2f} M axis-ticks/s "
              f"on one core, {b['vs_scalar']:.0f}x the scalar simulation ({b['scalar_axis_ticks_per_s'] / 1e3:.0f} k/s)")
    if r["sweep"]:
        w = r["sweep"]
        print(f"  sweep: robustness, {w['runs']} runs, {w['seconds']:.1f} s on 2 workers ({w['runs_per_s']:.1f} runs/s), "
              f"2 workers / 1 = {w['scaling_2_vs_1']:.2f}x")
    n = r["host_noise"]
    print(f"  host noise: {n['gaps_per_s_over_5us']:.0f} interruptions/s of a busy loop (median {n['median_gap_us']:.0f} us, "
          f"{n['gaps_per_s_over_100us']:.0f}/s over 100 us, max {n['max_gap_us']:.0f} us, {n['time_lost_percent']:.2f} % lost)")
    print("  in effect: " + ", ".join(f"{k} {v}" for k, v in r["in_effect"]["controller"].items()))
    print(f"  emulator SYNC timeout {r['in_effect']['emulator_sync_timeout_ms']:g} ms; logs: {r['logs']}")
    return 0 if r["status"] == "completed" else 1


def _prepare(args: argparse.Namespace, name: str):
    """(work directory, machine with --axes, its design document, the progress printer) of a bench."""
    from design.document import build_document
    from design.machine_design import design_machine
    from motioncard.bench.realtime import with_axes
    workdir = Path(tempfile.mkdtemp(prefix=f"motioncard-{name.replace(' --', '-')}-"))
    machine = with_axes(load_machine_arg(args), args.axes, workdir)

    def progress(text: str) -> None:
        if not args.json:
            print(f"{name}: {text} ...", file=sys.stderr, flush=True)
    return workdir, machine, build_document(design_machine(machine)), progress


def _live(args: argparse.Namespace) -> int:
    from driver.control.cases import Case
    from machine.errors import MotionCardError
    from motioncard.bench.live import STALL_S, VARIANTS, live_bench

    stall_s = STALL_S if args.stall_seconds is None else args.stall_seconds
    if not 0.5 <= stall_s <= 600:
        raise MotionCardError(f"--stall-seconds {stall_s:g}: must be in [0.5, 600]")
    seconds = max(15.0, stall_s + 5) if args.seconds is None else args.seconds
    if not stall_s + 1 <= seconds <= 3600:
        raise MotionCardError(f"--seconds {seconds:g}: with --live must be in [{stall_s + 1:g}, 3600] "
                              f"(the viewer stalls for {stall_s:g} s within the run)")
    if not 1 <= args.repeats <= 100:
        raise MotionCardError(f"--repeats {args.repeats}: must be in [1, 100]")
    if not 1 <= args.sync_timeout_ms <= 3_600_000:
        raise MotionCardError(f"--sync-timeout-ms {args.sync_timeout_ms:g}: must be in [1, 3600000]")
    workdir, machine, doc, progress = _prepare(args, "bench --live")
    r = live_bench(machine, doc, seconds, Case.parse(args.case), fifo=not args.no_rt, repeats=args.repeats,
                   progress=progress, sync_timeout_s=args.sync_timeout_ms / 1e3, workdir=workdir, stall_s=stall_s)
    ok = all(v["log_complete"] and v["status"] == ["completed"] for v in r["variants"].values())
    if args.json:
        print(json.dumps(r))
        return 0 if ok else 1
    print(f"{r['axes']} axes, case {r['case']}, {r['repeats']} rounds of {seconds:g} s real-time runs; "
          f"medians over the rounds, lateness in us")
    for name in VARIANTS:
        v = r["variants"][name]
        lat = v["lateness_us"]
        ratio = "" if name == "off" else ("   / off: " + "  ".join(f"{k} {r['ratio_to_off'][name][k]:.2f}x" for k in ("p99", "p999"))
                                          + "  (paired by round: " + "  ".join(f"{k} {r['paired_ratio_to_off'][name][k]:.2f}x"
                                                                             for k in ("p99", "p999")) + ")")
        print(f"  {name:8s} p50 {lat['p50']:7.1f}  p99 {lat['p99']:7.1f}  p99.9 {lat['p999']:7.1f}  max {lat['max']:8.1f}"
              f"  missed {v['missed_deadlines']}{ratio}")
    for name in VARIANTS:
        v = r["variants"][name]
        print(f"  log, {name:8s}: {'every tick in the MCAP file' if v['log_complete'] else 'TICKS MISSING from the MCAP file'}"
              f"; {v['live_sent']} messages queued for viewers")
    for i, viewer in enumerate(r["viewer"]):
        if viewer:
            print(f"  stalled viewer {i + 1}: subscribed to {viewer['subscribed']} topics, read nothing for "
                  f"{viewer['stalled_s']:.1f} s")
    print(f"  logs: {r['logs']}")
    return 0 if ok else 1
