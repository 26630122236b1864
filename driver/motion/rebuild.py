"""Rebuild a trajectory from the ``params`` it recorded in a log's run metadata (replay, report).

Here, and not in trajectory.py, because it needs every kind of trajectory: the circle test of
trajectory.py, the G-code paths of gcode.py and the identification runs of identification.py, which
build on trajectory.py.
"""

from __future__ import annotations

from driver.motion.gcode import EXACT_STOP, gcode_text_trajectory
from driver.motion.tool_table import Tool
from driver.motion.identification import identification_trajectory, plans_from_params
from driver.motion.trajectory import Trajectory, circle_test
from machine.errors import MotionCardError
from machine.model import Machine


def trajectory_from_params(machine: Machine, params: dict) -> Trajectory:
    """Rebuild a trajectory from the ``params`` it recorded (a log's run metadata)."""
    kind = params.get("kind")
    if kind == "circle":
        return circle_test(machine, params["radius_mm"], params["feed_mm_min"], params["direction"],
                           params.get("start_angle_deg", 0.0), params.get("turns", 1.0), params.get("settle_s", 0.3))
    if kind == "gcode":
        # a log of before the look-ahead planner names none: it ran the exact-stop planner of then
        tools = {t[0]: Tool(*t) for t in params["tools"]} if "tools" in params else None
        return gcode_text_trajectory(machine, params["text"], params.get("source", "<gcode>"),
                                     params.get("planner", EXACT_STOP), tools=tools, start_mm=params.get("start_mm"))
    if kind == "identify":
        return identification_trajectory(machine, plans_from_params(params))
    raise MotionCardError(f"cannot rebuild a trajectory of kind {kind!r} (known: circle, gcode, identify)")
