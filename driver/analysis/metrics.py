"""The paper's Table I quantities: contour and tracking error, RMS and max, over the measured ticks."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from driver.analysis.statistics import max_abs, rms
from driver.motion.trajectory import Trajectory


@dataclass(frozen=True)
class PathErrors:
    """A run's contour and tracking errors (RMS and worst) over its measured ticks, in mm."""
    contour_rms_mm: float
    contour_max_mm: float
    tracking_rms_mm: float
    tracking_max_mm: float
    samples: int                     # measured ticks that had fresh feedback
    stale: int = 0                   # measured ticks left out: no fresh feedback, position unknown

    def as_dict(self) -> dict:
        """The figures for JSON."""
        return asdict(self)


def path_errors(trajectory: Trajectory, positions_mm: np.ndarray, ref_mm: np.ndarray | None = None,
                fresh: np.ndarray | None = None) -> PathErrors:
    """Contour error: distance to the nominal path; tracking error: distance to the reference point.

    ``ref_mm`` is the reference the run actually used (the trajectory offset to the start position);
    the nominal path is offset alike. Ticks without fresh feedback (``fresh`` False) have no
    measured position and are left out (counted in ``stale``).
    """
    n = min(positions_mm.shape[0], trajectory.ticks)     # a controlled stop may run past the trajectory's end
    if n == 0:                                          # refused or never started: nothing measured
        nan = float("nan")
        return PathErrors(nan, nan, nan, nan, samples=0, stale=0)
    positions_mm = positions_mm[:n]
    ref = (ref_mm if ref_mm is not None else trajectory.ref_mm)[:n]
    offset = ref[0] - trajectory.ref_mm[0]
    measured = trajectory.measured[:n]
    mask = measured if fresh is None else measured & np.asarray(fresh[:n], bool)
    contour = trajectory.contour_error_mm(positions_mm - offset)[mask]
    tracking = np.linalg.norm(positions_mm[mask] - ref[mask], axis=-1)
    return PathErrors(contour_rms_mm=rms(contour), contour_max_mm=max_abs(contour),
                      tracking_rms_mm=rms(tracking), tracking_max_mm=max_abs(tracking),
                      samples=int(mask.sum()), stale=int(measured.sum() - mask.sum()))
