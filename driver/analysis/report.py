"""``motioncard report``: what a machine-tool engineer looks at after a circular test, from the logs.

Per log: the paper's Table I quantities (contour and tracking error, RMS and max, over the measured
ticks with fresh feedback), the ISO 230-4 circular-test figures and diagnostics (driver/analysis/circletest.py)
for circle runs, and the run's timing. Logs of the same test in both directions are combined into
the bidirectional figures. For part programs, the contour error per program line
(driver/analysis/block_errors.py) and the lines with the largest.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from driver.analysis import block_errors, circletest
from driver.analysis.statistics import max_abs, percentiles, rms
from driver.recording.runlog import RunLog
from machine.paper import TABLE_I, paper_case


def measured_points(log: RunLog) -> tuple[np.ndarray, np.ndarray]:
    """Positions of the measured ticks with fresh feedback, in the trajectory's own coordinates."""
    pe = log.path_errors
    n = min(log.ticks, len(pe["measured"]))
    fresh = log.fresh()[:n]
    mask = pe["measured"][:n] & fresh
    pos = log.positions()[:n]
    offset = log.references()[0] - log.trajectory.ref_mm[0]
    return (pos - offset)[mask, :2], mask


def log_summary(log: RunLog) -> dict[str, Any]:
    """The figures of one run's ``log``: errors, timing, Table I's published cell beside it, the circle
    test and the worst G-code blocks.
    """
    pe = log.path_errors
    n = min(log.ticks, len(pe["measured"]))
    mask = pe["measured"][:n] & log.fresh()[:n]
    contour = pe["contour_error_mm"][:n][mask]
    tracking = pe["tracking_error_mm"][:n][mask]
    t = log.timing
    late = t["lateness_us"]
    out: dict[str, Any] = {
        "log": log.path, "label": log.label, "case": log.case, "mode": log.mode,
        "recovery": log.contents.recovery.describe(), "ticks": log.ticks,
        "contour_rms_mm": rms(contour), "contour_max_mm": max_abs(contour),
        "tracking_rms_mm": rms(tracking), "tracking_max_mm": max_abs(tracking),
        "samples": int(mask.sum()), "stale_samples": int((pe["measured"][:n] & ~log.fresh()[:n]).sum()),
        "timing": {"lateness_us": percentiles(late, ("p50", "p99", "p999", "max")),
                   "missed_deadlines": int(t["missed_slots"][-1]) if late.size else 0,
                   "stale_ticks": int((t["feedback"] != "fresh").sum()),
                   "rtt_us": percentiles(t["rtt_us"][t["feedback"] == "fresh"])},
    }
    p = log.params
    if p.get("kind") == "circle":
        cell = TABLE_I.get((float(p["feed_mm_min"]), paper_case(log.case)))
        if cell is not None:
            out["paper"] = cell._asdict()
        pts, _ = measured_points(log)
        if circletest.coverage_deg(pts, p["center_mm"]) >= circletest.FULL_TURN_DEG:
            res = circletest.analyze_direction(pts, p["center_mm"], p["radius_mm"], p["direction"])
            out["circle"] = {"radius_mm": p["radius_mm"], "feed_mm_min": p["feed_mm_min"], **res.as_dict()}
            out["_direction_result"] = res
            out["_points"] = pts
        else:
            out["circle_note"] = "circular-test figures need a full measured turn (run with --turns 1 or more)"
    if block_errors.has_blocks(log):
        blocks = block_errors.block_errors(log)
        out["blocks"] = [b.as_dict() for b in blocks]
        out["worst_blocks"] = [b.as_dict() for b in block_errors.worst_blocks(blocks)]
    return out


def build_report(logs: list[RunLog]) -> dict[str, Any]:
    """``motioncard report``'s figures for ``logs``, with each circle test's diagnostics (both
    directions where both were run).
    """
    entries = [log_summary(log) for log in logs]
    # diagnostics per log, with the first log of the same test in the other direction where there is one
    tests: dict[tuple, list[tuple[dict, RunLog]]] = {}
    for e, log in zip(entries, logs):
        if "circle" in e:
            p = log.params
            tests.setdefault((log.case, p["feed_mm_min"], p["radius_mm"]), []).append((e, log))
    for (case, feed, radius), members in tests.items():
        for e, log in members:
            partner = next(((pe, pl) for pe, pl in members if pl.params["direction"] != log.params["direction"]), None)
            results = [e["_direction_result"]] + ([partner[0]["_direction_result"]] if partner else [])
            e["diagnostics"] = asdict(circletest.diagnose(results, radius, feed))
            if partner:
                pe, pl = partner
                ccw, cw = ((e, log), (pe, pl)) if log.params["direction"] == "ccw" else ((pe, pl), (e, log))
                # each run has its own circle centre (it starts at the origin): compare about the centres
                e["bidirectional"] = circletest.bidirectional(
                    ccw[0]["_points"] - np.asarray(ccw[1].params["center_mm"]),
                    cw[0]["_points"] - np.asarray(cw[1].params["center_mm"]), (0.0, 0.0), radius)
    return {"logs": entries}


def public(report: dict[str, Any]) -> dict[str, Any]:
    """The report without internal fields (for JSON)."""
    return {"logs": [{k: v for k, v in e.items() if not k.startswith("_")} for e in report["logs"]]}


def _f(v, fmt="{:.4f}") -> str:
    return "-" if v is None or (isinstance(v, float) and v != v) else fmt.format(v)


def text(report: dict[str, Any]) -> str:
    """``report`` (from ``build_report``) as the table ``motioncard report`` prints."""
    entries = report["logs"]
    w = 22
    lines = []
    header = f"{'':30s}" + "".join(f"{e['label'][:w]:>{w + 2}s}" for e in entries)
    lines.append(header)

    def row(name, values):
        lines.append(f"{name:30s}" + "".join(f"{v:>{w + 2}s}" for v in values))
    row("contour error RMS / max, mm", [f"{_f(e['contour_rms_mm'])} / {_f(e['contour_max_mm'])}" for e in entries])
    row("tracking error RMS / max, mm", [f"{_f(e['tracking_rms_mm'])} / {_f(e['tracking_max_mm'])}" for e in entries])
    row("  paper Table I RMS c / t", [f"{_f(e['paper']['contour_rms_mm'])} / {_f(e['paper']['tracking_rms_mm'])}"
                                      if "paper" in e else "-" for e in entries])
    c = [e.get("circle") for e in entries]
    row("circular deviation G, um", [_f(x["circular_deviation_G_um"], "{:.2f}") if x else "-" for x in c])
    row("radial deviation F max/min, um", [f"{x['radial_deviation_F_max_um']:.2f} / {x['radial_deviation_F_min_um']:.2f}"
                                           if x else "-" for x in c])
    b = [e.get("bidirectional") for e in entries]
    row("bidirectional G(b), um", [_f(x["circular_deviation_Gb_um"], "{:.2f}") if x else "-" for x in b])
    row("hysteresis H, um", [_f(x["hysteresis_H_um"], "{:.2f}") if x else "-" for x in b])
    d = [e.get("diagnostics") for e in entries]
    row("servo mismatch, ms", [_f(x["servo_mismatch_ms"], "{:.3f}") + ("" if x["separable"] else "*") if x else "-" for x in d])
    row("squareness, um/m", [_f(x["squareness_um_per_m"], "{:.1f}") + ("" if x["separable"] else "*") if x else "-" for x in d])
    row("scaling mismatch, ppm", [_f(x["scaling_mismatch_ppm"], "{:.1f}") if x else "-" for x in d])
    row("reversal spikes max, um", [_f(max(abs(v) for v in x["reversal_spikes_um"].values()), "{:.2f}")
                                    if x and x["reversal_spikes_um"] else "-" for x in d])
    wb = [e.get("worst_blocks") for e in entries]
    if any(wb):
        for rank in range(max(len(x) for x in wb if x)):
            row("worst blocks: line, max um" if rank == 0 else "",
                [f"{x[rank]['line']}: {x[rank]['contour_max_mm'] * 1e3:.1f}" if x and rank < len(x) else "-"
                 for x in wb])
    t = [e["timing"] for e in entries]
    row("lateness p50/p99/p99.9, us", [f"{x['lateness_us']['p50']:.0f}/{x['lateness_us']['p99']:.0f}/{x['lateness_us']['p999']:.0f}"
                                       for x in t])
    row("lateness max, us", [f"{x['lateness_us']['max']:.0f}" for x in t])
    row("missed deadlines / stale", [f"{x['missed_deadlines']} / {x['stale_ticks']}" for x in t])
    row("round trip p50/p99, us", [f"{x['rtt_us']['p50']:.0f}/{x['rtt_us']['p99']:.0f}" for x in t])
    if any(x and not x["separable"] for x in d):
        lines.append("* one direction only: squareness and servo mismatch each assume the other is zero")
    for e in entries:
        if not e["recovery"].startswith("complete"):
            lines.append(f"{e['log']}: {e['recovery']}")
    return "\n".join(lines)
