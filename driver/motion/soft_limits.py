"""Soft limits: is a whole trajectory, started where the axes stand, inside every axis's travel?

``[axes.<n>.limits] min_mm / max_mm`` are in machine coordinates (the card's positions: the encoder's
power-on frame until the axis is homed, the machine zero after). A run follows its trajectory from
where the axes stand (the reference is shifted so that it starts there), so the check is made on
that shifted reference, after the nodes have reported their positions and before any command moves
an axis. The answer names the axis, the limit, and where in the trajectory it is crossed: the
G-code line, the circle's extent, or the time into the move. Pure; the scheduler calls it.
"""

from __future__ import annotations

import numpy as np

from driver.motion.trajectory import Trajectory
from machine.model import AxisSpec


def soft_limit_violation(trajectory: Trajectory, start_mm, axes: tuple[AxisSpec, ...] | list[AxisSpec]) -> str | None:
    """One line on the first axis whose reference, started at ``start_mm`` (per axis, mm), leaves
    its soft limits; None when every tick is inside."""
    ref = trajectory.ref_mm - trajectory.ref_mm[0] + np.asarray(start_mm, float)
    for i, axis in enumerate(axes):
        lo, hi = axis.limits.min_mm, axis.limits.max_mm
        column = ref[:, i]
        outside = np.flatnonzero((column < lo) | (column > hi))
        if outside.size == 0:
            continue
        k = int(outside[0])
        below = column[k] < lo
        side, limit = ("min_mm", lo) if below else ("max_mm", hi)
        extreme = float(column.min() if below else column.max())
        return (f"axis {axis.name}: {_where(trajectory, k, i, ref)} reaches {extreme:.3f} mm, beyond "
                f"limits.{side} = {limit:g} mm (the axis stands at {float(start_mm[i]):.3f} mm); nothing moved")
    return None


def _where(trajectory: Trajectory, k: int, axis: int, ref: np.ndarray) -> str:
    """Where tick ``k`` is, as a user would name it."""
    if trajectory.lines:
        segment = int(trajectory.segment_index[k])
        source = trajectory.params.get("source", "the program")
        return f"{source}:{trajectory.lines[segment]} (move {segment + 1})"
    if trajectory.circle is not None:
        column = ref[:, axis]
        return (f"the circle ({trajectory.description}), which spans {column.min():.3f} .. {column.max():.3f} mm "
                "on this axis,")
    return f"{trajectory.description or 'the trajectory'} at {k * trajectory.dt_s:.3f} s"
