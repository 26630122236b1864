"""Evidence that a calibration is no accident.

* Other radii: the paper does not give its circle's radius (30 mm is assumed); the twin's Table I at
  radius x 0.7 and x 1.3 tells whether the fit rests on that assumption.
* Quadrant spikes, the paper's Fig. 6 (the 5000 mm/min circles, contour error x 100): spikes where an
  axis reverses in cases A and B, none dominant in case C. Measured as ``motioncard report`` does
  (``driver.analysis.circletest``: the reversal spike is the peak of the radial error's residual, after
  its harmonic fit, within 12 degrees after each quadrant point), over the contour RMS of the turn. A
  spike is "dominant" when it reaches the contour RMS (ratio >= 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from driver.analysis import circletest
from driver.control.cases import Case
from driver.control.scheduler import RunStatus
from driver.motion.trajectory import circle_test
from machine.errors import MotionCardError
from machine.model import Machine
from motioncard.simulation.batch import BatchSimulator
from motioncard.calibrate.table import Circle, table_of
from motioncard.sweep.runs import design_document

RADIUS_FACTORS = (0.7, 1.3)
DOMINANT = 1.0


@dataclass(frozen=True)
class Spikes:
    """The largest reversal spike of a circle run against its RMS contour error."""
    case: str
    contour_rms_mm: float
    spike_mm: float                # the largest reversal spike (its size)
    angle_deg: float               # at which quadrant point

    @property
    def ratio(self) -> float:
        """The spike over the RMS contour error."""
        return self.spike_mm / self.contour_rms_mm if self.contour_rms_mm > 0 else float("inf")

    @property
    def dominant(self) -> bool:
        """The spike dominates the error (ratio >= DOMINANT)."""
        return self.ratio >= DOMINANT

    def as_dict(self) -> dict[str, Any]:
        """The figures for JSON."""
        return {"case": self.case, "contour_rms_mm": self.contour_rms_mm, "spike_mm": self.spike_mm,
                "angle_deg": self.angle_deg, "ratio": self.ratio, "dominant": self.dominant}


def quadrant_spikes(points_mm: np.ndarray, center, radius_mm: float, direction: str, case: str) -> Spikes:
    """The spike measure of one measured turn (see the module docstring)."""
    r = circletest.analyze_direction(points_mm, center, radius_mm, direction)
    angle, spike = max(r.reversal_spikes_um.items(), key=lambda kv: abs(kv[1]))
    return Spikes(case, float(np.sqrt(np.mean(r.radial_error_mm ** 2))), abs(spike) * 1e-3, float(angle))


def fig6_spikes(machine: Machine, circle: Circle = Circle(), feed_mm_min: float = 5000.0) -> list[Spikes]:
    """Cases A, B, C on the circle at ``feed_mm_min`` (the paper's Fig. 6 is at 5000 mm/min)."""
    traj = circle_test(machine, circle.radius_mm, feed_mm_min, circle.direction, turns=circle.turns)
    doc = design_document(machine)
    center = np.array(traj.params["center_mm"])
    out = []
    for case in ("A", "B", "C"):
        res = BatchSimulator([(machine, doc)], Case(case), traj).run()
        if res.status[0] is not RunStatus.COMPLETED:
            raise MotionCardError(f"case {case}: {res.messages[0]}")
        pos = res.positions_mm[0]
        offset = res.references_mm(0)[0] - traj.ref_mm[0]
        p = (pos - offset)[traj.measured[: pos.shape[0]], :2]
        out.append(quadrant_spikes(p, center, circle.radius_mm, circle.direction, case))
    return out


def radius_table(base: Machine, overrides: Mapping[str, Any], circle: Circle = Circle()) -> dict[float, np.ndarray]:
    """The twin's Table I at radius x 0.7 and x 1.3, by factor."""
    return {f: table_of(base, [overrides], Circle(circle.radius_mm * f, circle.direction, circle.turns))[0]
            for f in RADIUS_FACTORS}
