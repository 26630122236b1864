"""G-code programs as trajectories: the RS274/NGC interpreter's moves planned for a machine.

The program is read by ``driver.motion.interpreter`` (units, distance modes, planes, offsets, arcs,
helices, drilling cycles, dwells, equipment words as events, every refusal with its line) and
planned by ``driver.motion.planner`` (look-ahead, corners blended inside the G64 P tolerance,
jerk-limited) over the machine's first three axes, after G64 Q's naive-CAM detector
(``driver.motion.naive_cam``) has joined the runs of short collinear blocks: together the planner
``PLANNER``. Its reference is the
nominal path: the contour error is the distance to it. M0 / M1 end the run there (the reference
stands at the pause) and say so. A run follows its program from where the axes stand (the start is the
program's origin), unless the program addresses machine coordinates (G53, G28 / G30 to the machine
file's ``g28_mm`` / ``g30_mm``): then it is planned from the axes' machine positions (``start_mm``,
read from homed nodes), in machine coordinates throughout (G54 = machine zero until G10 moves it, as in
LinuxCNC), and marked ``absolute`` so that it is not shifted.

Logs written before the look-ahead planner recorded no planner: they are rebuilt with the planar
exact-stop planner of that time (``EXACT_STOP``: lines and arcs in X/Y rest-to-rest, G4 as holds),
so that ``replay --check`` of those logs still holds bit for bit. Logs written before the naive-CAM
detector name ``LOOKAHEAD``: they are rebuilt without it (and with Q as they read it: unused).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from driver.motion.interpreter import InterpreterSettings, interpret
from driver.motion.naive_cam import merge_collinear
from driver.motion.moves import ArcMove, Dwell, LinearMove, MoveKind, Pause, Plane, Program
from driver.motion.paths import Arc, Line, Segment
from driver.motion.planner import Plan, PlannerLimits, plan_program
from driver.motion.trajectory import Trajectory, path_trajectory
from machine.errors import MotionCardError
from machine.files import read_text
from machine.model import Machine


PLANNER = "lookahead-naive-cam"     # G64 Q joins collinear blocks, then the look-ahead planner
LOOKAHEAD = "lookahead"             # the look-ahead planner alone (logs of before G64 Q)
EXACT_STOP = "exact-stop"           # the planar rest-to-rest planner (logs of before the look-ahead)
PLANNERS = (PLANNER, LOOKAHEAD, EXACT_STOP)
SETTLE_S = 0.3                  # the reference holds the end this long: the axes settle in the metrics


def planner_limits(machine: Machine) -> PlannerLimits:
    """The planner's limits of ``machine``'s first three axes (a two-axis machine's z never moves:
    it gets y's limits, which nothing uses)."""
    axes = list(machine.axes[:3])
    while len(axes) < 3:
        axes.append(axes[-1])
    return PlannerLimits(machine.period_s,
                         tuple(a.limits.max_velocity_mm_s for a in axes),
                         tuple(a.limits.max_acceleration_mm_s2 for a in axes),
                         tuple(a.limits.max_jerk_mm_s3 for a in axes),
                         default_tolerance_mm=machine.path_tolerance_mm)


def interpreter_settings(machine: Machine, tools=None, start_mm=None) -> InterpreterSettings:
    """The interpreter's view of ``machine``: its first three axes, their G28 / G30 positions, starting
    at ``start_mm`` (machine coordinates; default the origin)."""
    axes = machine.axes[:3]

    def three(values):
        return tuple(list(values) + [None] * (3 - len(values)))
    start = tuple(float(v) for v in (list(start_mm or [])[:3] + [0.0] * 3)[:3])
    return InterpreterSettings(axes=min(3, len(machine.axes)), machine_name=f"machine {machine.name!r}",
                               start_mm=start, g28_mm=three([a.g28_mm for a in axes]),
                               g30_mm=three([a.g30_mm for a in axes]), tools=tools)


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


def gcode_trajectory(machine: Machine, path: str | Path, tools=None, start_mm=None) -> Trajectory:
    """The reference for ``machine`` of the RS274/NGC program in ``path``: interpreted, planned with
    look-ahead, sampled every period (``tools``: a tool table; ``start_mm``: where the axes are).
    """
    return gcode_text_trajectory(machine, read_text(path, "G-code"), str(path), tools=tools, start_mm=start_mm)


def uses_machine_coordinates(machine: Machine, text: str, source: str = "<gcode>", tools=None) -> bool:
    """Whether the program addresses machine coordinates (G53, G28, G30): a run then needs where the
    homed axes stand before it is planned."""
    return interpret(text, interpreter_settings(machine, tools), source).machine_coordinates


def interpret_for(machine: Machine, text: str, source: str = "<gcode>", tools=None, start_mm=None,
                  naive_cam: bool = True) -> Program:
    """The program as ``machine`` runs it (its axes, its tool table, its G28 / G30 positions), with its
    G64 Q chains joined unless ``naive_cam`` is False (the planner ``LOOKAHEAD`` of older logs). A
    program in machine coordinates needs ``start_mm``, the axes' machine positions (mm)."""
    program = interpret(text, interpreter_settings(machine, tools, start_mm), source)
    if naive_cam:
        program = merge_collinear(program)
    if program.machine_coordinates and start_mm is None:
        raise MotionCardError(f"{source}: G53/G28/G30 address machine coordinates: the run needs where the axes "
                              "stand, from homed nodes (motioncard home, then run --attach)")
    return program


def gcode_text_trajectory(machine: Machine, text: str, source: str = "<gcode>", planner: str = PLANNER,
                          tools=None, start_mm=None) -> Trajectory:
    """The trajectory of a program's text, planned by ``planner`` (``PLANNER``; ``LOOKAHEAD`` or
    ``EXACT_STOP`` to rebuild a log of before G64 Q or before the look-ahead planner); ``start_mm`` as
    ``interpret_for``."""
    if planner == EXACT_STOP:
        return _exact_stop_trajectory(machine, text, source)
    if planner not in PLANNERS:
        raise MotionCardError(f"planner {planner!r}: known are {', '.join(map(repr, PLANNERS))}")
    program = interpret_for(machine, text, source, tools, start_mm, naive_cam=planner == PLANNER)
    traj = planned_trajectory(machine, program, plan_program(program, planner_limits(machine)), text, planner)
    if tools is not None:                        # what the run read: a replay rebuilds it with the same lengths
        traj.params["tools"] = [[t.number, t.pocket, t.length_mm, t.diameter_mm, t.comment] for t in tools.values()]
    if program.machine_coordinates:              # planned where the axes stood: not shifted (driver/control/scheduler.py)
        traj.params.update(absolute=True, start_mm=[float(v) for v in start_mm])
        traj.ref_mm[:, 3:] = np.asarray(start_mm, float)[3:]     # axes beyond z stay where they stand
    return traj


def planned_trajectory(machine: Machine, program: Program, plan: Plan, text: str, planner: str = PLANNER) -> Trajectory:
    """A plan as a run's trajectory: the reference in the machine's axes, ending at the first pause;
    ``planner`` is the name a replay rebuilds it with."""
    ticks = plan.ticks
    paused = plan.pauses[0] if plan.pauses else None
    if paused is not None:
        ticks = paused[0] + 1
    n = len(machine.axes)
    ref = np.zeros((ticks + int(round(SETTLE_S / machine.period_s)), n))
    used = min(3, n)
    ref[:ticks, :used] = plan.ref_mm[:ticks, :used]
    ref[ticks:, :used] = plan.ref_mm[ticks - 1, :used]
    block = np.concatenate([plan.block[:ticks], np.full(ref.shape[0] - ticks, plan.block[ticks - 1])])
    description = f"G-code {Path(program.source).name}, {len(plan.moves)} moves"
    params = {"kind": "gcode", "planner": planner, "source": program.source, "text": text}
    if program.warnings:
        params["warnings"] = list(program.warnings)
    if program.events:
        params["program_events"] = [[e.line, e.word, e.text] for e in program.events]
    if paused is not None:
        line = _pause_line(program, paused[1])
        params["paused"] = {"code": paused[1], "line": line}
        description += f", paused at {paused[1]} (line {line})"
    return Trajectory(machine.period_s, ref, np.ones(ref.shape[0], bool), tuple(plan.moves), block, None,
                      description, params, list(plan.lines), path_is_reference=True)


def _pause_line(program: Program, code: str) -> int:
    return next(b.line for b in program.blocks if isinstance(b, Pause) and b.code == code)


def _exact_stop_trajectory(machine: Machine, text: str, source: str) -> Trajectory:
    program = interpret(text, interpreter_settings(machine), source)
    moves, holds = _plane_moves(program, machine)
    traj = path_trajectory(machine, [(seg, feed) for seg, feed, _ in moves], f"G-code {Path(source).name}, {len(moves)} moves",
                           holds_s=holds if any(holds) else None)
    if program.warnings:
        traj.params["warnings"] = list(program.warnings)
    traj.params.update(kind="gcode", source=source, text=text)       # enough to rebuild it (replay check)
    traj.lines.extend(line for _, _, line in moves)
    return traj
