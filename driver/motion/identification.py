"""The reference of an identification run: each axis in turn follows its excitation plan, the others hold.

Axis by axis (machine order, the axes asked for), with ``SETTLE_S`` at rest before each part and at
the end. The reference is the integral of the commanded velocity (``design.identification.excitation``),
r_{k+1} = r_k + T v_k, so the identification controller's velocity feedforward (r_{k+1} - r_k) / T
is exactly that velocity. The nominal path of each part is the line the axis moves on (its contour
error is how far the other axes strayed); ``parts`` says which ticks belong to which axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from design.identification.excitation import ExcitationPlan, Leg, legs_and_velocity
from driver.motion.paths import Line
from driver.motion.trajectory import Trajectory
from machine.errors import MotionCardError
from machine.model import Machine

SETTLE_S = 0.5


@dataclass(frozen=True)
class AxisPart:
    """The part of an identification trajectory that moves one axis: its legs and the plan they follow."""
    axis: str
    index: int                    # the axis's index in the machine
    start: int                    # first tick of the part in the trajectory
    legs: tuple[Leg, ...]         # ticks relative to ``start``
    plan: ExcitationPlan


def identification_parts(machine: Machine, plans: dict[str, ExcitationPlan]) -> tuple[list[AxisPart], np.ndarray]:
    """The parts and the (ticks, axes) reference of an identification run of ``plans`` (axis name -> plan)."""
    names = list(machine.axis_names)
    unknown = [a for a in plans if a not in names]
    if unknown or not plans:
        raise MotionCardError(f"identify axes {unknown or '(none)'}: the machine has {', '.join(names)}")
    settle = int(round(SETTLE_S / machine.period_s))
    columns, parts, k = [], [], settle
    for name in names:                               # machine order
        if name not in plans:
            continue
        legs, velocity = legs_and_velocity(plans[name])
        parts.append(AxisPart(name, names.index(name), k, tuple(legs), plans[name]))
        columns.append((names.index(name), k, velocity))
        k += len(velocity) + settle
    ref = np.zeros((k + 1, len(names)))
    for j, k0, velocity in columns:
        r = np.concatenate([[0.0], np.cumsum(velocity) * machine.period_s])
        ref[k0:k0 + len(r), j] = r
        ref[k0 + len(r):, j] = r[-1]
    return parts, ref


def identification_trajectory(machine: Machine, plans: dict[str, ExcitationPlan]) -> Trajectory:
    """The identification run's reference for ``machine``: each axis of ``plans`` in turn, the others
    at rest; refused when an axis would leave half its travel.
    """
    parts, ref = identification_parts(machine, plans)
    for part in parts:
        travel = machine.axes[part.index].limits.travel_mm
        reach = float(np.max(np.abs(ref[:, part.index])))
        if travel is not None and reach > travel / 2:
            raise MotionCardError(f"identify: axis {part.axis} would move {reach:.1f} mm from its start, outside "
                                  f"its travel +-{travel / 2:g} mm; lower the speeds or the amplitude")
    segments, index = [], np.zeros(ref.shape[0], dtype=int)
    for j, part in enumerate(parts):
        a = np.zeros(2)
        b = np.zeros(2)
        if part.index < 2:
            a[part.index], b[part.index] = ref[:, part.index].min(), ref[:, part.index].max()
        segments.append(Line(tuple(a), tuple(b)))
        index[part.start:] = j
    return Trajectory(machine.period_s, ref, np.ones(ref.shape[0], bool), tuple(segments), index, None,
                      f"identification of axis {', '.join(p.axis for p in parts)}",
                      {"kind": "identify", "plans": {p.axis: p.plan.to_params() for p in parts}})


def plans_from_params(params: dict) -> dict[str, ExcitationPlan]:
    """The excitation plans a log's trajectory ``params`` recorded, by axis."""
    return {name: ExcitationPlan.from_params(p) for name, p in params.get("plans", {}).items()}
