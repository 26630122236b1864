#!/usr/bin/env python3
"""Benchmark script (CI does not time it): `motioncard bench`, repeated, with the medians.

    .venv/bin/python bench/benchmarks/bench.py --runs 3 --seconds 60 [--axes 3] [--json]

Runs the benchmark of motioncard/bench/realtime.py in fresh processes (``motioncard bench --json``), one after the
other, and prints every run and the median of each figure.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys


def flatten(d: dict, prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[f"{prefix}{k}"] = float(v)
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--axes", type=int, choices=(2, 3), default=2)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    runs = []
    for i in range(args.runs):
        print(f"run {i + 1}/{args.runs} ...", file=sys.stderr, flush=True)
        proc = subprocess.run([sys.executable, "-m", "motioncard.cli", "bench", "--json", "--seconds", str(args.seconds),
                               "--axes", str(args.axes)], capture_output=True, text=True)
        if proc.returncode not in (0, 1) or not proc.stdout.strip():
            print(proc.stderr, file=sys.stderr)
            return 2
        runs.append(json.loads(proc.stdout))
    flat = [flatten(r) for r in runs]
    keys = [k for k in flat[0] if all(k in f for f in flat)]
    medians = {k: statistics.median(f[k] for f in flat) for k in keys}
    if args.json:
        print(json.dumps({"runs": runs, "median": medians}))
    else:
        print(f"{'status':40s} " + " ".join(f"{r.get('status', '?'):>12s}" for r in runs))
        for k in keys:
            print(f"{k:40s} " + " ".join(f"{f[k]:12.6g}" for f in flat) + f"   median {medians[k]:12.6g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
