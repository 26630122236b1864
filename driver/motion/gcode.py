"""A small G-code subset for the first two axes: G0, G1, G2, G3, F, G90 (absolute, mm).

Supported words: G0 (rapid, at the axis velocity limit), G1 (line at feed F), G2/G3 (clockwise /
counter-clockwise arc, centre by I J offsets from the start, or radius R), F (feed, mm/min, modal),
G90 (absolute, the only distance mode), G21 (mm, the only unit), N (line numbers, ignored), M2/M30
(end), comments in parentheses or after ';'. X and Y address the first two axes. Every other word
is an error naming the line. Each move is planned rest-to-rest (exact stop) within the axis limits.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from driver.motion.paths import Arc, Line, Segment
from driver.motion.trajectory import Trajectory, path_trajectory
from machine.errors import MotionCardError
from machine.files import read_text
from machine.model import Machine

WORD = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")
ARC_TOLERANCE_MM = 1e-3


def _strip(line: str) -> str:
    line = re.sub(r"\([^)]*\)", " ", line)
    return line.split(";", 1)[0].strip()


def parse_gcode(text: str, machine: Machine, source: str = "<gcode>") -> list[tuple[Segment, float]]:
    """The moves of a G-code program: (segment, path speed in mm/s), rapids at the slower axis limit.
    Every error names ``source`` and the line."""
    return [(seg, feed) for seg, feed, _ in parse_gcode_lines(text, machine, source)]


def parse_gcode_lines(text: str, machine: Machine, source: str = "<gcode>") -> list[tuple[Segment, float, int]]:
    """``parse_gcode``'s moves with the line number (1-based) each comes from."""
    rapid = min(a.limits.max_velocity_mm_s for a in machine.axes[:2])
    pos = (0.0, 0.0)
    feed_mm_s = None
    motion = None
    moves: list[tuple[Segment, float, int]] = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = _strip(raw)
        if not line:
            continue
        where = f"{source}:{lineno}"
        words, codes_g, codes_m = _words(line, raw, where)
        motion = _motion(codes_g, motion, where)
        if any(m in (2, 30) for m in codes_m):
            break
        if "F" in words:
            if not words["F"] > 0:
                raise MotionCardError(f"{where}: feed F{words['F']:g} must be > 0")
            feed_mm_s = words["F"] / 60.0
        if "X" not in words and "Y" not in words:
            continue
        target = (words.get("X", pos[0]), words.get("Y", pos[1]))
        if motion is None:
            raise MotionCardError(f"{where}: a move without G0/G1/G2/G3")
        if motion == 0:
            moves.append((Line(pos, target), rapid, lineno))
        else:
            if feed_mm_s is None:
                raise MotionCardError(f"{where}: G{motion} before any feed F")
            seg = Line(pos, target) if motion == 1 else _arc(pos, target, words, motion == 3, source, lineno)
            moves.append((seg, feed_mm_s, lineno))
        pos = target
    if not moves:
        raise MotionCardError(f"{source}: no moves")
    return [m for m in moves if m[0].length > 0]


def _words(line: str, raw: str, where: str) -> tuple[dict[str, float], list[float], list[float]]:
    """(address words X Y I J R F, G codes, M codes) of one line; N is ignored, anything else refused."""
    consumed = WORD.sub("", line).strip()
    if consumed:
        raise MotionCardError(f"{where}: cannot parse {consumed!r} in {raw.strip()!r}")
    words: dict[str, float] = {}
    codes_g: list[float] = []
    codes_m: list[float] = []
    for letter, value in WORD.findall(line):
        letter = letter.upper()
        if letter == "G":
            codes_g.append(float(value))
        elif letter == "M":
            codes_m.append(float(value))
        elif letter == "N":
            continue
        elif letter in "XYIJRF":
            if letter in words:
                raise MotionCardError(f"{where}: {letter} given twice")
            words[letter] = float(value)
        else:
            raise MotionCardError(f"{where}: unsupported word {letter}{value} "
                                  "(supported: G0 G1 G2 G3 G90 G21 F X Y I J R N M2 M30)")
    return words, codes_g, codes_m


def _motion(codes_g: list[float], motion: int | None, where: str) -> int | None:
    """The modal motion (0-3) after a line's G codes; G90 and G21 are the only modes there are."""
    for g in codes_g:
        if g in (0, 1, 2, 3):
            motion = int(g)
        elif g in (90, 21):
            pass
        elif g == 91:
            raise MotionCardError(f"{where}: G91 (incremental) is not supported; use G90 absolute")
        elif g == 20:
            raise MotionCardError(f"{where}: G20 (inches) is not supported; use G21 millimetres")
        else:
            raise MotionCardError(f"{where}: unsupported G{g:g}")
    return motion


def _arc(start, end, words, ccw: bool, source: str, lineno: int) -> Arc:
    if "R" in words:
        r = words["R"]
        chord = math.dist(start, end)
        if chord == 0 or abs(r) < chord / 2 - ARC_TOLERANCE_MM:
            raise MotionCardError(f"{source}:{lineno}: radius R{r:g} cannot join points {chord:g} mm apart")
        h = math.sqrt(max(r * r - chord * chord / 4, 0.0))
        mx, my = (start[0] + end[0]) / 2, (start[1] + end[1]) / 2
        ux, uy = (end[0] - start[0]) / chord, (end[1] - start[1]) / chord
        # the centre lies to the left of the chord for a CCW arc of less than 180 deg (R > 0)
        side = 1.0 if ccw == (r > 0) else -1.0
        center = (mx - side * h * uy, my + side * h * ux)
    elif "I" in words or "J" in words:
        center = (start[0] + words.get("I", 0.0), start[1] + words.get("J", 0.0))
    else:
        raise MotionCardError(f"{source}:{lineno}: G{3 if ccw else 2} needs I/J or R")
    r0 = math.dist(center, start)
    r1 = math.dist(center, end)
    if abs(r0 - r1) > ARC_TOLERANCE_MM * max(1.0, r0):
        raise MotionCardError(f"{source}:{lineno}: arc end is {abs(r0 - r1):.4g} mm off the circle through the start")
    a0 = math.atan2(start[1] - center[1], start[0] - center[0])
    a1 = math.atan2(end[1] - center[1], end[0] - center[0])
    sweep = a1 - a0
    if ccw:
        sweep = sweep % (2 * math.pi) or 2 * math.pi
    else:
        sweep = -((-sweep) % (2 * math.pi) or 2 * math.pi)
    return Arc(center, r0, a0, sweep)


def gcode_trajectory(machine: Machine, path: str | Path) -> Trajectory:
    return gcode_text_trajectory(machine, read_text(path, "G-code"), str(path))


def gcode_text_trajectory(machine: Machine, text: str, source: str = "<gcode>") -> Trajectory:
    moves = parse_gcode_lines(text, machine, source)
    traj = path_trajectory(machine, [(seg, feed) for seg, feed, _ in moves], f"G-code {Path(source).name}, {len(moves)} moves")
    traj.params.update(kind="gcode", source=source, text=text)       # enough to rebuild it (replay check)
    traj.lines.extend(line for _, _, line in moves)
    return traj
