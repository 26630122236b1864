"""What one task of a sweep does: design every run of a batch from its own machine values, simulate
them together in the batch simulator, and turn each into a result row.

A run whose values the machine file refuses, whose design fails or whose loop is unstable is a row
with that status and the reason; it is not simulated. Every row has the same columns.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any, Sequence

import numpy as np

from design.document import build_document
from design.machine_design import design_machine
from driver.analysis import circletest
from driver.analysis.metrics import path_errors
from driver.control.cases import Case, case_document
from driver.control.controller import axis_document
from driver.motion.trajectory import circle_test
from machine.errors import MachineError, MotionCardError
from machine.model import Machine
from machine.overrides import with_overrides
from motioncard.simulation.batch import BatchSimulator
from motioncard.sweep.spec import Run

METRICS = ("contour_rms_mm", "contour_max_mm", "tracking_rms_mm", "tracking_max_mm", "iso_G_um",
           "dac_saturation_share", "margin_gain_low", "margin_gain_high", "margin_delay_samples")
STATUS_OK = "completed"


def _row(run: Run, status: str, message: str, **metrics: Any) -> dict[str, Any]:
    row = {"run_id": run.run_id, "index": run.index, **{k: _cell(v) for k, v in run.values.items()},
           **run.settings, "status": status, "message": message}
    for k in METRICS:
        row[k] = float(metrics.get(k, math.nan))
    row["preview"] = int(metrics.get("preview", -1))
    row["margin_stable"] = bool(metrics.get("margin_stable", False))
    return row


def _cell(v: Any) -> Any:
    """A swept value as a table cell: lists (a band) as their TOML-like text."""
    return ",".join(f"{x:g}" for x in v) if isinstance(v, (list, tuple)) else v


def case_margins(doc: dict, case: Case) -> dict[str, Any]:
    """The loop margins ``case`` runs with, the worst over the axes (case A's, the observer's, or the CCC's
    with the observer; case CCFT's with its own observer)."""
    axes = [axis_document(doc, name, case) for name in doc["axes"]]
    ms = [ax["margins_case_a"] if not case.observer else
          ax["ccc"]["margins"] if case.coupled and ax.get("ccc") else ax["dob"]["margins"] for ax in axes]
    return {"margin_stable": all(m["stable"] for m in ms), "margin_gain_low": max(m["gain_low"] for m in ms),
            "margin_gain_high": min(m["gain_high"] for m in ms),
            "margin_delay_samples": min(m["delay_samples"] for m in ms)}


_DESIGNS: dict[Any, dict] = {}          # this worker's designs by their inputs (see design_document)
_DESIGN_CACHE_SIZE = 256


def design_document(m: Machine) -> dict:
    """The design document of ``m``. Designing is a pure function of the period, the design settings and
    each axis without its emulator section (the plant truth the emulator adds); runs that differ only
    there (a robustness study) share one design, computed once per worker."""
    key = (m.period_s, m.design, tuple(replace(a, emulation=None) for a in m.axes))
    doc = _DESIGNS.get(key)
    if doc is None:
        doc = build_document(design_machine(m))
        if len(_DESIGNS) >= _DESIGN_CACHE_SIZE:
            _DESIGNS.pop(next(iter(_DESIGNS)))
        _DESIGNS[key] = doc
    return doc


def run_batch(base: Machine, runs: Sequence[Run]) -> dict[str, Any]:
    """Rows of ``runs``, which share their run settings (one trajectory); and what it took."""
    t0 = time.perf_counter()
    settings = runs[0].settings
    if any(r.settings != settings for r in runs):
        raise MotionCardError("a sweep batch must share its run settings")
    case = Case(settings["case"])
    traj = circle_test(base, settings["radius"], settings["feed"], settings["direction"], turns=settings["turns"])
    rows: dict[int, dict[str, Any]] = {}
    members, member_runs, extra = [], [], []
    for run in runs:
        try:
            m = with_overrides(base, run.overrides, source=f"run {run.index}")
        except MachineError as exc:                  # a random sample outside the field's range
            rows[run.index] = _row(run, "invalid", str(exc))
            continue
        try:
            doc = case_document(m, design_document(m), case)          # a plug-in case's own design too
        except MotionCardError as exc:
            rows[run.index] = _row(run, "design_failed", str(exc))
            continue
        marg = case_margins(doc, case)
        preview = (max(axis_document(doc, name, case)["feedforward"]["preview"] for name in doc["axes"])
                   if case.feedforward else 0)
        if not marg["margin_stable"]:
            rows[run.index] = _row(run, "unstable", "the designed loop is unstable", preview=preview, **marg)
            continue
        members.append((m, doc))
        member_runs.append(run)
        extra.append({"preview": preview, **marg})
    axis_ticks = 0
    if members:
        res = BatchSimulator(members, case, traj).run()
        for i, run in enumerate(member_runs):
            n = int(res.ticks[i])
            pos, ref = res.positions_mm[i, :n], res.references_mm(i)[:n]
            e = path_errors(traj, pos, ref)
            metrics = {"contour_rms_mm": e.contour_rms_mm, "contour_max_mm": e.contour_max_mm,
                       "tracking_rms_mm": e.tracking_rms_mm, "tracking_max_mm": e.tracking_max_mm,
                       "iso_G_um": _iso_g_um(traj, pos, ref), "dac_saturation_share": float(res.saturated_share[i].max()),
                       **extra[i]}
            status = res.status[i].value
            rows[run.index] = _row(run, status, res.messages[i], **metrics)
            axis_ticks += n * res.positions_mm.shape[2]
    return {"rows": [rows[r.index] for r in runs], "seconds": time.perf_counter() - t0, "axis_ticks": axis_ticks}


def _iso_g_um(traj, pos: np.ndarray, ref: np.ndarray) -> float:
    """ISO 230-4 circular deviation G of the measured part, or NaN when it is less than a full turn."""
    p = traj.params
    n = pos.shape[0]
    offset = ref[0] - traj.ref_mm[0]
    pts = (pos - offset)[traj.measured[:n], :2]
    if circletest.coverage_deg(pts, p["center_mm"]) < circletest.FULL_TURN_DEG:
        return math.nan
    return circletest.analyze_direction(pts, p["center_mm"], p["radius_mm"], p["direction"]).circular_deviation_G_um
