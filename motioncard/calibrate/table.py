"""Table I of many candidate machines at once: per candidate, the RMS contour and tracking errors of the
circular tests at both feeds for cases A, B and C, as ``motioncard table1 --mode lockstep`` measures
them (the batch simulator follows that run bit for bit; ``tests/motioncard/simulation/test_batch.py``)."""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from driver.analysis.metrics import path_errors
from driver.control.cases import Case
from driver.control.scheduler import RunStatus
from driver.motion.trajectory import circle_test
from machine.errors import MachineError, MotionCardError
from machine.model import Machine
from machine.overrides import with_overrides
from machine.paper import FEEDS_MM_MIN, PaperCase, table_i
from motioncard.simulation.batch import BatchSimulator
from motioncard.calibrate.settings import Circle
from motioncard.sweep.runs import design_document

CASES = tuple(PaperCase)
METRICS = ("contour", "tracking")
# the 12 cells, in the order of the vectors below: (feed, case, metric)
CELLS = tuple((feed, case, metric) for feed in FEEDS_MM_MIN for case in CASES for metric in METRICS)
PAPER_MM = np.array([getattr(table_i(feed, case), f"{metric}_rms_mm") for feed, case, metric in CELLS])


def cell_label(cell: tuple[float, str, str]) -> str:
    """A Table I cell (feed, case, metric) in words, e.g. "C 5000 contour"."""
    feed, case, metric = cell
    return f"{case} {feed:g} {metric}"


def table_of(base: Machine, candidates: Sequence[Mapping[str, Any]], circle: Circle = Circle(),
             cases: Sequence[str] = CASES) -> np.ndarray:
    """(candidates, 12): each candidate's Table I in CELLS order, mm. A candidate whose values the machine
    file refuses, or whose run trips its following-error limit, has NaN in the cells it could not give."""
    out = np.full((len(candidates), len(CELLS)), math.nan)
    members, where = [], []
    for i, ov in enumerate(candidates):
        try:
            m = with_overrides(base, ov, source=f"candidate {i}")
            doc = design_document(m)
        except (MachineError, MotionCardError):
            continue
        members.append((m, doc))
        where.append(i)
    if not members:
        return out
    for feed in FEEDS_MM_MIN:
        traj = circle_test(base, circle.radius_mm, feed, circle.direction, turns=circle.turns)
        for case in cases:
            res = BatchSimulator(members, Case(case), traj).run()
            col = CELLS.index((feed, case, "contour"))
            for j, i in enumerate(where):
                if res.status[j] is not RunStatus.COMPLETED:
                    continue
                e = path_errors(traj, res.positions_mm[j], res.references_mm(j))
                out[i, col] = e.contour_rms_mm
                out[i, col + 1] = e.tracking_rms_mm
    return out


def ratios(cells_mm: np.ndarray) -> np.ndarray:
    """twin / paper, cell by cell."""
    return cells_mm / PAPER_MM
