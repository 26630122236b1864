"""The batch and sweep parts of ``motioncard bench``: how fast the batch simulator steps many runs on one
core against the scalar simulation of the same runs, and how fast the ``robustness`` study runs on
the local Dask cluster with 1 and with 2 workers (the same run, so the ratio is fair)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from driver.card.motion_card import MotionCard
from driver.card.stepped_backend import SteppedBackend
from driver.control.cases import Case
from driver.control.controller import Controller
from driver.control.scheduler import Mode, Scheduler, SchedulerConfig
from emulator.direct import DirectAxes
from machine.model import Machine
from machine.overrides import with_overrides
from motioncard.simulation.batch import BatchSimulator
from motioncard.sweep.engine import run_sweep
from motioncard.sweep.examples import EXAMPLES
from motioncard.sweep.spec import parse_spec


def batch_figures(machine: Machine, doc: dict, case: Case, trajectory, members: int = 1000,
                  scalar_members: int = 10) -> dict[str, Any]:
    """Axis-ticks per second of one batch of ``members`` runs (each with its own plant mismatch), and of
    the scalar lockstep simulation of the first ``scalar_members`` of them, measured one after the other."""
    machines = [with_overrides(machine, {"axes.x.emulator.mismatch_gain": 0.9 + 0.2 * i / max(members - 1, 1)})
                for i in range(members)]
    sim = BatchSimulator([(m, doc) for m in machines], case, trajectory)
    t0 = time.perf_counter()
    sim.run()
    batch_s = time.perf_counter() - t0
    n_axes = len(machine.axes)
    scalar_s = 0.0
    for m in machines[:scalar_members]:
        axes = DirectAxes(m)
        card = MotionCard(SteppedBackend(axes, axes.node_ids, time.perf_counter), m)
        sched = Scheduler(card, Controller(m, doc, case), trajectory, SchedulerConfig(mode=Mode.LOCKSTEP))
        result = sched.run()
        scalar_s += sched.loop_s
    batch_rate = members * trajectory.ticks * n_axes / batch_s
    scalar_rate = scalar_members * result.ticks * n_axes / scalar_s
    return {"members": members, "ticks": trajectory.ticks, "seconds": batch_s, "axis_ticks_per_s": batch_rate,
            "scalar_members": scalar_members, "scalar_axis_ticks_per_s": scalar_rate, "vs_scalar": batch_rate / scalar_rate}


def sweep_figures(machine: Machine, n_random: int = 500) -> dict[str, Any]:
    """The ``robustness`` example (2 feeds x ``n_random`` samples) on an embedded LocalCluster of 1, then
    of 2 workers; each time from an empty directory."""
    text = EXAMPLES["robustness"].replace("n = 500", f"n = {n_random}")
    spec = parse_spec(text, machine, "robustness")
    out: dict[str, Any] = {"runs": len(spec.runs())}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory(prefix="motioncard-sweep-bench-") as d:
            t0 = time.perf_counter()
            outcome = run_sweep(spec, machine, Path(d), workers=workers)
            total = time.perf_counter() - t0
        out[f"workers_{workers}"] = {"seconds": total, "runs_per_s": outcome.ran / total,
                                     "failed": sum(r["status"] != "completed" for r in outcome.rows)}
    out["runs_per_s"] = out["workers_2"]["runs_per_s"]
    out["seconds"] = out["workers_2"]["seconds"]
    out["scaling_2_vs_1"] = out["workers_2"]["runs_per_s"] / out["workers_1"]["runs_per_s"]
    return out
