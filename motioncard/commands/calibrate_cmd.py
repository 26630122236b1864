"""``motioncard calibrate``: fit the emulator's unknowns to the paper's Table I; write the twin's machine file."""

from __future__ import annotations

import argparse
import json
import sys

from .common import add_machine_arg

HELP = "calibrate a digital twin: fit friction, offsets, mismatch and encoder to the paper's Table I"

EPILOG = """\
Fits, per axis, Coulomb and static friction, Stribeck velocity, the analog command offset, the plant's
gain and pole mismatch and the encoder noise, and for both axes the encoder resolution and how steeply
friction reverses, so that the lockstep Table I (cases A, B, C at 5000 and 600 mm/min, RMS contour and
tracking errors) matches the paper's 12 figures. Every parameter has bounds a machine-tool engineer
would call plausible; the output file gives each value with its bounds and their reason. The search is
scipy's differential evolution over batch simulations (one numpy step per tick for the whole
population), then a compass search from its best; seeded: the same settings give the same file
(about 25 minutes on 2 cores with the defaults).

Then it checks the fit: each cell twin / paper / ratio, the same table at radius x 0.7 and x 1.3 (the
paper does not give its radius), and the quadrant spikes of the paper's Fig. 6 (cases A and B spike
where an axis reverses; in case C no spike dominates).

The packaged twin (--machine dyna1007-twin) was written by `motioncard calibrate` with the defaults.
--check NAME|FILE runs only the checks on an existing machine file.

examples:
  motioncard calibrate -o dyna1007-twin.toml
  motioncard calibrate --json -o /tmp/twin.toml
  motioncard calibrate --check dyna1007-twin
"""


def add_parser(sub) -> None:
    """Add ``motioncard calibrate`` and its options to ``sub`` (the subparsers)."""
    from motioncard.calibrate.settings import FitSettings
    d = FitSettings()
    p = sub.add_parser("calibrate", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_machine_arg(p)
    p.add_argument("-o", "--output", metavar="FILE", default="dyna1007-twin.toml",
                   help="where the calibrated machine file goes (default dyna1007-twin.toml)")
    p.add_argument("--name", default="DYNA 1007 twin", help="the twin's name in the file (default 'DYNA 1007 twin')")
    p.add_argument("--generations", type=int, default=d.generations, metavar="N",
                   help=f"generations of differential evolution (default {d.generations})")
    p.add_argument("--population", type=int, default=d.population, metavar="N",
                   help=f"population per parameter (default {d.population})")
    p.add_argument("--polish", type=int, default=d.polish, metavar="N",
                   help=f"iterations of the compass search that refines the best candidate (default {d.polish})")
    p.add_argument("--seed", type=int, default=d.seed, help=f"the search's seed (default {d.seed})")
    p.add_argument("--radius", type=float, default=d.circle.radius_mm, metavar="MM",
                   help=f"circle radius of the fitted tests (default {d.circle.radius_mm:g})")
    p.add_argument("--check", metavar="NAME|FILE", help="only check this machine file (no fit)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard calibrate`` with its parsed ``args``; the exit status."""
    from pathlib import Path

    from machine.errors import MotionCardError
    from machine.model import load_machine
    from motioncard.calibrate import parameters as par
    from motioncard.calibrate.fit import FitSettings, calibrate
    from motioncard.calibrate.table import Circle, table_of
    from motioncard.calibrate.twin_file import twin_text

    if not args.radius > 0:
        raise MotionCardError(f"--radius {args.radius!r}: must be > 0 mm")
    circle = Circle(radius_mm=args.radius)
    if args.check:
        twin = load_machine(args.check)
        cells = table_of(twin, [{}], circle)[0]
        report = _report(twin, {}, cells, circle)
        report["machine"] = twin.source
        _emit(args, report)
        return 0
    base = load_machine(args.machine)
    settings = FitSettings(seed=args.seed, generations=args.generations, population=args.population,
                           polish=args.polish, circle=circle)
    settings.check()
    show = not args.json

    def progress(done: int, of: int, best: float) -> None:
        if show:
            bar = "#" * int(30 * done / max(of, 1))
            sys.stderr.write(f"\rcalibrate [{bar:<30s}] generation {done}/{of}, best cost {best:.4g}")
            sys.stderr.flush()
    if show:
        n = len(par.parameters([a.name for a in base.axes]))
        print(f"calibrating {base.name} ({base.source}): {settings.population * n} candidates per generation, "
              f"{settings.generations} generations, then {settings.polish} compass-search steps of up to {2 * n}",
              file=sys.stderr)
    result = calibrate(base, settings, progress)
    if show:
        sys.stderr.write("\n")
    d = FitSettings()
    flags = [("--machine", args.machine, None), ("--generations", settings.generations, d.generations),
             ("--population", settings.population, d.population), ("--polish", settings.polish, d.polish),
             ("--seed", settings.seed, d.seed),
             ("--radius", circle.radius_mm, d.circle.radius_mm)]
    command = " ".join(["motioncard calibrate"] + [f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}"
                                                   for k, v, default in flags if v != default])
    text = twin_text(base, result.x, result.cells_mm, args.name, command, result.cost)
    out = Path(args.output)
    out.write_text(text)
    twin = load_machine(out)
    report = _report(twin, {}, result.cells_mm, circle)
    report.update({"file": str(out), "cost": result.cost, "generations": result.generations,
                   "evaluations": result.evaluations, "seconds": result.seconds, "history": result.history,
                   "parameters": par.overrides([a.name for a in base.axes], result.x)})
    _emit(args, report)
    return 0


def _report(twin, overrides, cells, circle) -> dict:
    from motioncard.calibrate.checks import fig6_spikes, radius_table
    from motioncard.calibrate.table import CELLS, PAPER_MM

    def rows(values):
        return [{"case": c, "feed_mm_min": f, "metric": m, "twin_mm": float(v), "paper_mm": float(p),
                 "ratio": float(v / p)} for (f, c, m), v, p in zip(CELLS, values, PAPER_MM)]
    radii = radius_table(twin, overrides, circle)
    return {"radius_mm": circle.radius_mm, "cells": rows(cells),
            "within_25_percent": int(sum(abs(v / p - 1) <= 0.25 for v, p in zip(cells, PAPER_MM))),
            "other_radii": {f"{circle.radius_mm * f:g}": {"cells": rows(v), "within_25_percent":
                                                           int(sum(abs(x / p - 1) <= 0.25 for x, p in zip(v, PAPER_MM)))}
                            for f, v in radii.items()},
            "fig6_spikes": [s.as_dict() for s in fig6_spikes(twin, circle)]}


def _emit(args, report: dict) -> None:
    if args.json:
        print(json.dumps(report))
        return
    if "file" in report:
        print(f"wrote {report['file']} (cost {report['cost']:.4g}, {report['generations']} generations, "
              f"{report['evaluations']} simulated candidates, {report['seconds']:.0f} s)")
    radii = list(report["other_radii"])
    print(f"Table I on the twin, radius {report['radius_mm']:g} mm, lockstep: RMS errors in mm, twin / paper = ratio"
          f"; ratios at radius {' and '.join(radii)} mm")
    for i, row in enumerate(report["cells"]):
        others = "  ".join(f"{report['other_radii'][r]['cells'][i]['ratio']:5.2f}" for r in radii)
        mark = "" if abs(row["ratio"] - 1) <= 0.25 else "  (outside +-25 %)"
        print(f"  case {row['case']} {row['feed_mm_min']:>5g} mm/min {row['metric']:<9s} {row['twin_mm']:9.5f} / "
              f"{row['paper_mm']:7.4f} = {row['ratio']:5.2f}   {others}{mark}")
    print(f"within +-25 %: {report['within_25_percent']} of 12 (radius "
          + ", ".join(f"{r} mm: {report['other_radii'][r]['within_25_percent']}" for r in radii) + ")")
    print("quadrant spikes at 5000 mm/min (Fig. 6), largest spike / contour RMS:")
    for s in report["fig6_spikes"]:
        print(f"  case {s['case']}: {s['spike_mm'] * 1e3:.2f} um at {s['angle_deg']:.0f} deg / {s['contour_rms_mm'] * 1e3:.2f} um "
              f"= {s['ratio']:.2f}{' (dominant)' if s['dominant'] else ''}")
