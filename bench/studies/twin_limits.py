"""What limits the twin's missed calibration targets, as numbers anyone can recompute.

1. Case B's contour at 5000 mm/min. Cases B and C share their feedback (case A's gains and the
   observer); C adds the matched feedforward. The part of B's contour error that C removes is the
   nominal mismatch of the axes' closed loops T_x, T_y at the circle's frequency, which only the design
   sets. The paper's cells need sqrt(B^2 - C^2) = 13.9 um of it. This prints
   * the nominal gap R sqrt(((a_x + a_y)/2)^2 + |T_x - T_y|^2 / 8), a_i = |T_i| - 1, of case A's
     loops for a common velocity gain Kv from either axis's exact-damping Kv up to 80 1/s (the paper's
     tracking errors imply Kv of about 66-71 1/s; the packaged design uses 62.4);
   * sqrt(B^2 - C^2) of lockstep runs of the twin with each of the calibration's unknowns at either
     end of its bounds (``motioncard/calibrate/parameters.py``), the others as calibrated, and at
     the 16 corners of the plant mismatch (gain and pole factor of both axes at their bounds).
2. The 600 mm/min targets. A measured contour contains the measurement's own error: the encoder noise
   n_k and quantization at tick k are independent of the position at tick k, which commands up to k-1
   set (the velocity loop has at least one sample of delay). So for any causal controller the measured
   contour RMS is at least the RMS of the noise's radial part, sqrt((s_x^2 + s_y^2)/2 + q^2/12) over a
   full circle, q = 1 / counts_per_mm. This prints that floor for the packaged twin beside the
   targets (0.0008 mm, and 0.0012 mm for the worst over +-10 % plants).

    .venv/bin/python bench/studies/twin_limits.py [--machine dyna1007-twin]
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys

import numpy as np

from design.position import closed_loop
from design.timing import velocity_model
from driver.analysis.metrics import path_errors
from driver.control.cases import Case
from driver.motion.trajectory import circle_test
from machine.model import load_machine
from machine.overrides import with_overrides
from machine.paper import PaperCase, table_i
from motioncard.simulation.batch import BatchSimulator
from motioncard.calibrate import parameters as par
from motioncard.sweep.runs import design_document

RADIUS_MM = 30.0


def nominal_gap_um(machine, kv: float, feed_mm_min: float) -> float:
    """The contour RMS (um) of the nominal x/y mismatch of case A's loops with common velocity gain kv."""
    f_hz = feed_mm_min / 60.0 / RADIUS_MM / (2 * math.pi)
    h = []
    for a in machine.axes:
        v = velocity_model(a.velocity_num, a.velocity_den, machine.period_s)
        h.append(closed_loop(v, kv / v.dc_gain()).freqresp(np.array([f_hz]))[0])
    ax, ay = abs(h[0]) - 1.0, abs(h[1]) - 1.0
    return 1e3 * RADIUS_MM * math.sqrt(((ax + ay) / 2) ** 2 + abs(h[0] - h[1]) ** 2 / 8)


def probes(twin) -> list[tuple[str, dict]]:
    """("name lo|hi", overrides): each calibrated unknown at either end of its bounds."""
    axes = [a.name for a in twin.axes]
    out = [("as calibrated", {})]
    for ax, p in par.parameters(axes):
        if p.integer or p.name in ("static_to_coulomb", "friction_slope"):
            continue                       # resolution and the friction's shape: below, as their fields
        field = par.vector_name(ax, p)
        for end, v in (("lo", p.lo), ("hi", p.hi)):
            over = {field: v}
            if field.endswith("coulomb_friction_mm_s"):     # the friction's shape kept: Fs/Fc and Fs/v_eps
                e, em = field.rsplit(".", 1)[0], twin.axis(ax).emulation
                fs = v * em.static_friction_mm_s / max(em.coulomb_friction_mm_s, 1e-9)
                slope = em.static_friction_mm_s / em.friction_smoothing_mm_s
                over = {field: v, e + ".static_friction_mm_s": fs,
                        e + ".friction_smoothing_mm_s": max(fs / slope, 0.05)}
            out.append((f"{field.replace('axes.', '').replace('.emulator', '')} {end}", over))
    for cpm in (par.RESOLUTIONS_COUNTS_PER_MM[0], par.RESOLUTIONS_COUNTS_PER_MM[-1]):
        out.append((f"encoder {cpm:g} counts/mm", {f"axes.{a}.encoder.counts_per_mm": cpm for a in axes}))
    # the corners of the plant mismatch: gain and pole factor of both axes at their bounds together
    bound = {p.name.rsplit(".", 1)[1]: (p.lo, p.hi) for p in par.PER_AXIS if "mismatch" in p.name}
    for corner in itertools.product((0, 1), repeat=2 * len(bound)):
        over, tag = {}, []
        for i, (ax, key) in enumerate((ax, key) for ax in axes[:2] for key in bound):
            over[f"axes.{ax}.emulator.{key}"] = bound[key][corner[i]]
            tag.append(f"{ax}{'g' if 'gain' in key else 'p'}{'+-'[1 - corner[i]]}")
        out.append(("mismatch corner " + " ".join(tag), over))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--machine", default="dyna1007-twin")
    args = ap.parse_args()
    twin = load_machine(args.machine)
    b_paper, c_paper = table_i(5000.0, PaperCase.B).contour_rms_mm, table_i(5000.0, PaperCase.C).contour_rms_mm
    need = 1e3 * math.sqrt(b_paper ** 2 - c_paper ** 2)
    print(f"1. case B at 5000 mm/min: the paper's cells need sqrt(B^2 - C^2) = {need:.1f} um")
    doc = design_document(twin)
    # each axis's Kv for exact damping: its exact-damping K_p times V(1) = Kv / K_p of the design
    exact = sorted(ax["exact_gain"] * ax["velocity_gain"] / ax["position_gain"] for ax in doc["axes"].values())
    used = doc["velocity_gain"]
    print(f"   nominal gap of case A's loops for a common Kv (exact damping gives Kv {exact[0]:.1f} and {exact[1]:.1f} 1/s;"
          f" the design uses {used:.2f}):")
    for kv in sorted({round(exact[0], 2), round(used, 2), round(exact[1], 2), 70.0, 75.0, 80.0}):
        print(f"     Kv {kv:6.2f} 1/s: {nominal_gap_um(twin, kv, 5000.0):5.2f} um")
    traj = circle_test(twin, RADIUS_MM, 5000.0, "ccw", turns=1.0)
    rows = probes(twin)
    members = [(m, design_document(m)) for m in (with_overrides(twin, o, source=n) for n, o in rows)]
    cells = {}
    for case in (Case.B, Case.C):
        res = BatchSimulator(members, case, traj).run()
        cells[case] = [path_errors(traj, res.positions_mm[j], res.references_mm(j)).contour_rms_mm
                       for j in range(len(members))]
    print("   lockstep on the twin, each unknown at an end of its bounds, then the mismatch corners: B / C contour um, "
          "sqrt(B^2 - C^2) um")
    gaps = []
    for (name, _), b, c in zip(rows, cells[Case.B], cells[Case.C]):
        gap = 1e3 * math.sqrt(max(b * b - c * c, 0.0))
        gaps.append(gap)
        print(f"     {name:<40s} {1e3 * b:7.2f} / {1e3 * c:6.2f}   {gap:5.2f}")
    print(f"   largest gap over the probes: {max(gaps):.2f} um, against the {need:.1f} um the paper's cells need")
    print("2. 600 mm/min: the floor of a measured contour, any causal controller")
    var = sum(a.emulation.encoder_noise_mm ** 2 for a in twin.axes[:2]) / 2
    q = sum((1.0 / a.counts_per_mm) ** 2 / 12 for a in twin.axes[:2]) / 2
    floor = 1e3 * math.sqrt(var + q)
    print(f"   noise {', '.join(f'{a.name} {1e3 * a.emulation.encoder_noise_mm:.2f} um' for a in twin.axes[:2])}, "
          f"quantization {1e3 / twin.axes[0].counts_per_mm:g} um: floor {floor:.2f} um; "
          f"targets {0.5e3 * table_i(600.0, PaperCase.C).contour_rms_mm:.2f} um (best case) and "
          f"{0.75e3 * table_i(600.0, PaperCase.C).contour_rms_mm:.2f} um (worst over plants)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
