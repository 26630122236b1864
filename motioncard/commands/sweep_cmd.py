"""``motioncard sweep``: many simulated runs over a grid and random samples, on Dask."""

from __future__ import annotations

import argparse
import json
import sys

from .common import add_machine_arg, load_machine_arg

HELP = "run a study of many simulated runs (grid x random samples of machine and run values) on Dask"

EPILOG = """\
The spec is TOML: [run] fixes the run settings (case, feed, radius, direction, turns); [grid] lists
values of dotted machine-file fields (design.dob.lpf_cutoff_hz, axes.x.emulator.mismatch_gain, ...)
or run settings, and every combination is run; [random] draws n seeded samples ({ uniform = [lo, hi] },
{ normal = [mean, sd] }, { choice = [...] }) combined with every grid point. Every key and value is
checked against the machine file before anything runs. Each run is designed from its own machine
values and simulated in the batch simulator (the pure lockstep simulation, no bus).

Results go to DIR: results.parquet and results.csv (a row per run: swept values, metrics, status),
summary.json and plots (*.png). An interrupted sweep resumes: run it again with the same spec and DIR.
The work runs on an embedded Dask LocalCluster (one worker per core, --workers N) or on a cluster
started elsewhere (--scheduler tcp://HOST:8786; start it with `dask scheduler` and `dask worker
tcp://HOST:8786` on machines that have motioncard installed).

examples:
  motioncard sweep --example robustness > robustness.toml
  motioncard sweep robustness.toml --out sweeps/robustness
  motioncard sweep robustness.toml --out sweeps/robustness --workers 2 --json
"""


def add_parser(sub) -> None:
    """Add ``motioncard sweep`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("sweep", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", nargs="?", metavar="SPEC.toml", help="the sweep specification")
    p.add_argument("--out", metavar="DIR", help="where results, summary and plots go (required with a spec)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes of the embedded cluster (default: cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--batch-runs", type=int, default=250, metavar="N", help="runs per task (default 250)")
    p.add_argument("--example", metavar="NAME", help="print an example spec: robustness, dob-cutoff or dpf")
    p.add_argument("--no-plots", action="store_true", help="write no figures")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_machine_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard sweep`` with its parsed ``args``; the exit status."""
    from machine.errors import MotionCardError
    from motioncard.sweep.examples import EXAMPLES
    if args.example is not None:
        if args.example not in EXAMPLES:
            raise MotionCardError(f"--example {args.example!r}: must be one of {', '.join(EXAMPLES)}")
        sys.stdout.write(EXAMPLES[args.example])
        return 0
    if not args.spec or not args.out:
        raise MotionCardError("give a SPEC.toml and --out DIR (or --example NAME)")
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise MotionCardError(f"--workers {args.workers}: must be in [1, 256]")
    if not 1 <= args.batch_runs <= 100_000:
        raise MotionCardError(f"--batch-runs {args.batch_runs}: must be in [1, 100000]")
    from motioncard.sweep.engine import run_sweep, summary
    from motioncard.sweep.spec import load_spec
    machine = load_machine_arg(args)
    spec = load_spec(args.spec, machine)
    total = len(spec.runs())
    show = not args.json and sys.stderr.isatty()

    def progress(done: int, of: int) -> None:
        if show:
            bar = "#" * int(30 * done / max(of, 1))
            sys.stderr.write(f"\rsweep [{bar:<30s}] {done}/{of} runs")
            sys.stderr.flush()
    if not args.json:
        print(f"{spec.source}: {total} runs", file=sys.stderr)
    outcome = run_sweep(spec, machine, args.out, workers=args.workers, scheduler_address=args.scheduler,
                        batch_runs=args.batch_runs, progress=progress)
    if show:
        sys.stderr.write("\n")
    s = summary(outcome, spec)
    from pathlib import Path
    (Path(args.out) / "summary.json").write_text(json.dumps(s, indent=2) + "\n", encoding="utf-8")
    if not args.no_plots:
        from motioncard.sweep.plots import write_sweep_plots
        plots = write_sweep_plots(outcome.rows, spec, args.out)
    else:
        plots = []
    if args.json:
        print(json.dumps(s))
    else:
        print(f"{s['runs']} runs ({s['ran']} now, {s['resumed']} resumed), {s['failed']} not completed, "
              f"{s['seconds']:.1f} s, {s['runs_per_s']:.1f} runs/s, {s['axis_ticks_per_s'] / 1e6:.2f} M axis-ticks/s "
              f"on {s['workers']} worker(s)")
        if s["best"]:
            print("best (lowest contour RMS): " + ", ".join(f"{k} = {v}" for k, v in s["best"].items()))
        print(f"results: {args.out}/results.parquet, results.csv, summary.json" + (f", {len(plots)} plots" if plots else ""))
    return 0
