"""Robustness of the cases beyond the paper on the twin: the contour error over +-10 % plant mismatch.

Writes a sweep spec for the packaged twin (``--machine dyna1007-twin``): cases C, CCC, CFF, CCF, CCFT at both
feeds of Table I, each with the same N seeded random samples of the plant around the twin's calibrated
values (velocity-loop gain x [0.9, 1.1] and pole radii x [0.99, 1.01] per axis, Coulomb and static
friction x [0.9, 1.1] per axis, which the friction feedforward's model does not follow), runs it with
``motioncard sweep`` on an embedded Dask LocalCluster, and prints per case and feed the median, 95th
percentile and worst contour RMS, against the target for the best new case: worst <= 0.75 x
the paper's case C (0.0031 mm at 5000 mm/min, 0.0012 mm at 600).

    .venv/bin/python bench/studies/contouring_sweep.py [--n 250] [--out sweeps/contouring] [--workers 2]
"""

from __future__ import annotations

import argparse
import csv
import statistics
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

from machine.model import load_machine
from motioncard.sweep.examples import plant_variation_lines
from machine.paper import PaperCase, table_i

CASES = ("C", "CCC", "CFF", "CCF", "CCFT")


def spec_text(n: int, seed: int) -> str:
    twin = load_machine("dyna1007-twin")
    lines = ["# written by bench/studies/contouring_sweep.py: the twin's plant +-10 %, the controller unchanged",
             "[run]", "radius = 30", "turns = 1", "", "[grid]", f"case = {list(CASES)!r}".replace("'", '"'),
             "feed = [5000, 600]", "", "[random]", f"n = {n}", f"seed = {seed}"]
    return "\n".join(lines + plant_variation_lines(twin)) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=250, help="random plants per case and feed (default 250)")
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--out", default="sweeps/contouring", help="the sweep's directory")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    spec = out / "spec.toml"
    spec.write_text(spec_text(args.n, args.seed))
    subprocess.run([sys.executable, "-m", "motioncard.cli", "sweep", str(spec), "--machine", "dyna1007-twin",
                    "--out", str(out), "--workers", str(args.workers), "--no-plots", "--json"],
                   check=True, stdout=subprocess.DEVNULL)
    groups: dict[tuple[str, float], list[float]] = defaultdict(list)
    failed: dict[tuple[str, float], int] = defaultdict(int)
    with open(out / "results.csv", newline="") as f:
        for row in csv.DictReader(f):
            key = (row["case"], float(row["feed"]))
            if row["status"] == "completed":
                groups[key].append(float(row["contour_rms_mm"]))
            else:
                failed[key] += 1
    print(f"contour RMS over {args.n} plants (twin +-10 %), mm: median / p95 / worst; target for the best new case "
          "worst <= 0.75 x paper C")
    for feed in (5000.0, 600.0):
        target = 0.75 * table_i(feed, PaperCase.C).contour_rms_mm
        for case in CASES:
            v = sorted(groups[(case, feed)])
            if not v:
                print(f"  {case:4s} {feed:5g} mm/min: no completed run")
                continue
            p95 = v[min(len(v) - 1, int(0.95 * len(v)))]
            print(f"  {case:4s} {feed:5g} mm/min: {statistics.median(v):.5f} / {p95:.5f} / {v[-1]:.5f}"
                  f"  ({len(v)} runs, {failed[(case, feed)]} failed)  worst / target {v[-1] / target:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
