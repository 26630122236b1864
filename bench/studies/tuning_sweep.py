"""Case CCFT's observer and pre-filter: the DOB low-pass and the DPF band found by a sweep on the twin.

Case CCFT is case CCF with its own ``[design.tuned]`` (DOB low-pass order and cutoff, DPF band). This
script writes a sweep spec for the twin: every combination of the grid below, at both feeds of Table
I, each with the same N seeded plants of the twin +-10 % (``motioncard.sweep.examples.plant_variation_lines``: velocity-loop
gain and friction x [0.9, 1.1], pole radii x [0.99, 1.01] per axis; the friction feedforward's model does
not follow them). It runs it with ``motioncard sweep`` on an embedded Dask LocalCluster and ranks the
settings by their robust figure: the geometric mean, over the two feeds, of the worst contour RMS over
the plants divided by the target for it (0.75 x the paper's case C: 0.0031 mm at 5000 mm/min,
0.0012 mm at 600); a figure below 1 meets both targets on average, and each feed's ratio is printed. (A
minimax over the feeds would let the 600 mm/min noise floor, which every setting misses by 20 % or
more, choose a setting twice as bad at 5000 mm/min for 2 % at 600.) A setting whose loop
has a smaller delay margin or upper gain margin than case C's (``motioncard design``) is ranked but not
chosen. It prints the ranking and the chosen ``[design.tuned]`` block.

    .venv/bin/python bench/studies/tuning_sweep.py [--n 30] [--machine dyna1007-twin] [--out sweeps/tuning]
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

from motioncard.sweep.examples import plant_variation_lines

from driver.control.cases import Case
from machine.model import load_machine
from machine.paper import PaperCase, table_i
from motioncard.sweep.runs import case_margins, design_document

GRID = {"design.tuned.lpf_cutoff_hz": [20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 79.5775, 100.0, 120.0],
        "design.tuned.lpf_order": [1, 2, 3, 5],
        "design.tuned.dpf_band_hz": [[0.0, 100.0], [0.0, 150.0], [0.0, 250.0]]}
FEEDS = (5000.0, 600.0)


def _toml(v) -> str:
    return "[" + ", ".join(_toml(x) for x in v) + "]" if isinstance(v, list) else f"{v:g}" if isinstance(v, float) else str(v)


def spec_text(machine: str, n: int, seed: int) -> str:
    lines = ["# written by bench/studies/tuning_sweep.py: case CCFT's [design.tuned] over the twin's plant +-10 %",
             "[run]", 'case = "CCFT"', "radius = 30", "turns = 1", "", "[grid]", "feed = [5000, 600]"]
    lines += [f'"{k}" = {_toml(v)}' for k, v in GRID.items()]
    lines += ["", "[random]", f"n = {n}", f"seed = {seed}"]
    return "\n".join(lines + plant_variation_lines(load_machine(machine))) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=30, help="random plants per setting and feed (default 30)")
    ap.add_argument("--seed", type=int, default=14)
    ap.add_argument("--machine", default="dyna1007-twin", help="a machine with a [design.tuned] table to sweep")
    ap.add_argument("--out", default="sweeps/tuning", help="the sweep's directory")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    base = load_machine(args.machine)
    if base.design.tuned is None:
        print(f"tuning_sweep: {args.machine} has no [design.tuned] table to sweep", file=sys.stderr)
        return 2
    ref = case_margins(design_document(base), Case.C)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    spec = out / "spec.toml"
    spec.write_text(spec_text(args.machine, args.n, args.seed))
    subprocess.run([sys.executable, "-m", "motioncard.cli", "sweep", str(spec), "--machine", args.machine,
                    "--out", str(out), "--workers", str(args.workers), "--no-plots", "--json"],
                   check=True, stdout=subprocess.DEVNULL)
    keys = list(GRID)
    contour: dict[tuple, dict[float, list[float]]] = defaultdict(lambda: defaultdict(list))
    failed: dict[tuple, int] = defaultdict(int)
    delay: dict[tuple, int] = {}
    gain_high: dict[tuple, float] = {}
    with open(out / "results.csv", newline="") as f:
        for row in csv.DictReader(f):
            setting = tuple(row[k] for k in keys)
            if row["status"] == "completed":
                contour[setting][float(row["feed"])].append(float(row["contour_rms_mm"]))
                delay[setting] = int(float(row["margin_delay_samples"]))
                gain_high[setting] = float(row["margin_gain_high"])
            else:
                failed[setting] += 1
    target = {feed: 0.75 * table_i(feed, PaperCase.C).contour_rms_mm for feed in FEEDS}
    ranked = []
    for setting, by_feed in contour.items():
        if failed[setting] or any(len(by_feed[feed]) != args.n for feed in FEEDS):
            continue
        score = math.prod(max(by_feed[feed]) / target[feed] for feed in FEEDS) ** (1 / len(FEEDS))
        ranked.append((score, setting))
    ranked.sort()
    print(f"case CCFT over {args.n} plants (twin +-10 %) per setting and feed; contour RMS um median / worst; "
          f"robust figure = geometric mean over feeds of worst / (0.75 x paper C); case C's loop: delay margin "
          f"{ref['margin_delay_samples']} samples, upper gain margin {ref['margin_gain_high']:.3f}")
    print("  " + "  ".join(f"{k.rsplit('.', 1)[1]:>13s}" for k in keys)
          + "   5000 med/worst (/target)   600 med/worst (/target)  figure  delay  gain_high")
    for score, setting in ranked:
        by_feed = contour[setting]
        cells = "  ".join(f"{statistics.median(by_feed[f]) * 1e3:6.3f}/{max(by_feed[f]) * 1e3:6.3f}"
                          f" ({max(by_feed[f]) / target[f]:.2f})" for f in FEEDS)
        print("  " + "  ".join(f"{v:>13s}" for v in setting) + f"   {cells}  {score:6.3f}  {delay[setting]:5d}"
              f"  {gain_high[setting]:9.3f}")
    ranked_settings = {st for _, st in ranked}
    unranked = [s for s in set(contour) | set(failed) if s not in ranked_settings]
    if unranked:
        print(f"  {len(unranked)} settings had failed runs and are not ranked")
    keep = [(s, st) for s, st in ranked if delay[st] >= ref["margin_delay_samples"]
            and gain_high[st] >= ref["margin_gain_high"]]
    if not keep:
        print("no setting keeps case C's margins")
        return 1
    score, best = keep[0]
    print(f"\nchosen (the best robust figure, {score:.3f}, of the settings that keep case C's margins):\n[design.tuned]")
    for k, v in zip(keys, best):
        name = k.rsplit(".", 1)[1]
        print(f"{name} = [{v}]" if "," in v else f"{name} = {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
