"""G-code programs as trajectories for the machines of today's path planner: moves in the first two axes.

The program is read by the RS274/NGC interpreter (``driver.motion.interpreter``: units, distance
modes, planes, offsets, arcs, dwells, equipment words as events, and every refusal with its line).
This module turns its moves into the plane segments ``path_trajectory`` plans rest-to-rest (exact
stop) within the axis limits: lines and arcs in X/Y, G4 dwells as holds. What that planner cannot
follow is refused with the line: travel on a third axis, arcs outside G17, M0/M1 pauses, and
machine-coordinate moves (G53/G28/G30: a run follows its program from where the axes stand).
Rapids go at the slower of the first two axes' velocity limits.
"""

from __future__ import annotations

from pathlib import Path

from driver.motion.interpreter import InterpreterSettings, interpret
from driver.motion.moves import ArcMove, Dwell, LinearMove, MoveKind, Pause, Plane, Program
from driver.motion.paths import Arc, Line, Segment
from driver.motion.trajectory import Trajectory, path_trajectory
from machine.errors import MotionCardError
from machine.files import read_text
from machine.model import Machine


def interpreter_settings(machine: Machine, tools=None) -> InterpreterSettings:
    """The interpreter's view of ``machine``: its first three axes, starting at the origin."""
    return InterpreterSettings(axes=min(3, len(machine.axes)), machine_name=f"machine {machine.name!r}", tools=tools)


def parse_gcode(text: str, machine: Machine, source: str = "<gcode>") -> list[tuple[Segment, float]]:
    """The moves of a G-code program: (segment, path speed in mm/s), rapids at the slower axis limit.
    Every error names ``source`` and the line."""
    return [(seg, feed) for seg, feed, _ in parse_gcode_lines(text, machine, source)]


def parse_gcode_lines(text: str, machine: Machine, source: str = "<gcode>") -> list[tuple[Segment, float, int]]:
    """``parse_gcode``'s moves with the line number (1-based) each comes from."""
    moves, _ = _plane_moves(interpret(text, interpreter_settings(machine), source), machine)
    return moves


def _plane_moves(program: Program, machine: Machine) -> tuple[list[tuple[Segment, float, int]], list[float]]:
    """(segment, speed mm/s, line) per move, and the hold (s) before the first and after each move."""
    rapid = min(a.limits.max_velocity_mm_s for a in machine.axes[:2])
    if program.machine_coordinates:
        raise MotionCardError(f"{program.source}: G53/G28/G30 address machine coordinates, which this planner does "
                              "not use (a run follows its program from where the axes stand)")
    moves: list[tuple[Segment, float, int]] = []
    holds = [0.0]
    for block in program.blocks:
        where = f"{program.source}:{block.line}"
        if isinstance(block, Dwell):
            holds[-1] += block.seconds
            continue
        if isinstance(block, Pause):
            raise MotionCardError(f"{where}: {block.code} (pause) is not run by this planner; remove it or split "
                                  "the program there")
        if block.start[2] != block.end[2]:
            raise MotionCardError(f"{where}: travel on z ({block.start[2]:g} -> {block.end[2]:g} mm): this planner "
                                  "moves the first two axes only")
        speed = rapid if block.kind is MoveKind.RAPID else block.feed_mm_s
        if isinstance(block, LinearMove):
            seg: Segment = Line(block.start[:2], block.end[:2])
        elif isinstance(block, ArcMove):
            if block.plane is not Plane.XY:
                raise MotionCardError(f"{where}: an arc in {block.plane.value}: this planner follows G17 (X/Y) arcs only")
            seg = Arc(block.center[:2], block.radius_start_mm, block.start_angle_rad, block.sweep_rad)
        if seg.length > 0:
            moves.append((seg, speed, block.line))
            holds.append(0.0)
    if not moves:
        raise MotionCardError(f"{program.source}: no moves")
    return moves, holds


def gcode_trajectory(machine: Machine, path: str | Path) -> Trajectory:
    return gcode_text_trajectory(machine, read_text(path, "G-code"), str(path))


def gcode_text_trajectory(machine: Machine, text: str, source: str = "<gcode>") -> Trajectory:
    program = interpret(text, interpreter_settings(machine), source)
    moves, holds = _plane_moves(program, machine)
    traj = path_trajectory(machine, [(seg, feed) for seg, feed, _ in moves], f"G-code {Path(source).name}, {len(moves)} moves",
                           holds_s=holds if any(holds) else None)
    if program.warnings:
        traj.params["warnings"] = list(program.warnings)
    traj.params.update(kind="gcode", source=source, text=text)       # enough to rebuild it (replay check)
    traj.lines.extend(line for _, _, line in moves)
    return traj
