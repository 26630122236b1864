"""An RS274/NGC interpreter for a three-axis mill: a part program's text to canonical moves.

The dialect is LinuxCNC's, without its programming language: G0 G1 G2 G3 (arcs in the active plane,
helical on its normal; centre by I J K, incremental under G91.1 (the default) or absolute under
G90.1, or by radius R of either sign; full circles; P turns), G4 P dwell (s), G17 G18 G19, G20 G21,
G90 G91, G53, G54-G59.3 (G10 L2 / L20 set them), G92 G92.1 G92.2, G28 G30 (positions from the
machine file), G40, G43 H / G43.1 / G49 (tool lengths from a LinuxCNC tool table), G61 G61.1 G64 P Q,
G80-G83 with G98 / G99, G94 and F (units per minute), N, ``%``, comments, M0 M1 (pause), M2 M30 (end).
S, T and M3-M9 are recorded as events: this card drives no spindle, tool changer or coolant.
Everything else is refused with the file, the line, the word and what is supported.

A line is executed in LinuxCNC's order: feed, equipment words, dwell, plane, units, cutter
compensation, tool length, coordinate system, path control, distance modes, retract mode, the
non-modal codes (G10 G28 G30 G92), motion, stop. F takes the units in force before the line's own
G20 / G21, as there. Coordinates: machine = program + work offset + G92 offset + tool length (z).
Pure; the command reads the files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from driver.motion.canned_cycles import drill_hole
from driver.motion.moves import (ArcMove, Blending, Block, Dwell, LinearMove, MoveKind, PathMode, Pause, Plane,
                                 Program, ProgramEvent, Vec3)
from driver.motion.ngc_words import LineWords, line_words, program_lines
from driver.motion.tool_table import Tool
from machine.errors import MotionCardError

MM_PER_INCH = 25.4
ARC_RADIUS_TOLERANCE = 1e-3          # an arc's end may lie this fraction of its radius (at least 1 um) off
AXIS_LETTERS = "XYZ"
OFFSET_LETTERS = "IJK"

# modal groups of the supported G codes (RS274/NGC table 4)
GROUPS = {
    "motion": {"0", "1", "2", "3", "80", "81", "82", "83"},
    "plane": {"17", "18", "19"},
    "distance": {"90", "91"},
    "arc distance": {"90.1", "91.1"},
    "feed mode": {"94"},
    "units": {"20", "21"},
    "cutter compensation": {"40"},
    "tool length": {"43", "43.1", "49"},
    "canned return": {"98", "99"},
    "coordinate system": {"54", "55", "56", "57", "58", "59", "59.1", "59.2", "59.3"},
    "path control": {"61", "61.1", "64"},
    "non-modal": {"4", "10", "28", "30", "53", "92", "92.1", "92.2"},
}
_GROUP_OF = {code: group for group, codes in GROUPS.items() for code in codes}
SUPPORTED_G = ("G0 G1 G2 G3 G4 G10 G17 G18 G19 G20 G21 G28 G30 G40 G43 G43.1 G49 G53 G54-G59.3 G61 G61.1 G64 "
               "G80 G81 G82 G83 G90 G90.1 G91 G91.1 G92 G92.1 G92.2 G94 G98 G99")
REFUSED_G = {
    "41": "cutter radius compensation (G41/G42) is not supported: use G40 and a path the CAM compensated",
    "42": "cutter radius compensation (G41/G42) is not supported: use G40 and a path the CAM compensated",
    "41.1": "cutter radius compensation is not supported", "42.1": "cutter radius compensation is not supported",
    "33": "spindle-synchronized motion needs a spindle, which this card does not drive",
    "33.1": "rigid tapping needs a spindle, which this card does not drive",
    "76": "threading cycles need a spindle, which this card does not drive",
    "5": "cubic splines (G5) are not supported", "5.1": "quadratic splines (G5.1) are not supported",
    "5.2": "NURBS (G5.2) are not supported",
    "7": "lathe diameter mode (G7) is for lathes", "8": "lathe radius mode (G8) is for lathes",
    "93": "inverse-time feed (G93) is not supported: use G94 (units per minute)",
    "95": "feed per revolution (G95) needs a spindle: use G94 (units per minute)",
    "28.1": "G28 positions come from the machine file, not from G28.1",
    "30.1": "G30 positions come from the machine file, not from G30.1",
    "92.3": "G92.3 restores parameters, which this dialect has not",
    "73": "only the drilling cycles G81 G82 G83 are supported", "84": "tapping needs a spindle",
    "74": "tapping needs a spindle",
}
REFUSED_G.update({c: "only the drilling cycles G81 G82 G83 are supported" for c in ("85", "86", "87", "88", "89")})
REFUSED_G.update({c: "probing (G38.x) is not supported" for c in ("38.2", "38.3", "38.4", "38.5")})
EQUIPMENT_M = {3: "spindle clockwise", 4: "spindle counter-clockwise", 5: "spindle stop", 6: "tool change",
               7: "mist coolant", 8: "flood coolant", 9: "coolant off"}
SUPPORTED_M = "M0 M1 M2 M30, and M3 M4 M5 M6 M7 M8 M9 (recorded as events)"
CYCLES = ("81", "82", "83")
WORK_CODES = ("54", "55", "56", "57", "58", "59", "59.1", "59.2", "59.3")


@dataclass(frozen=True)
class InterpreterSettings:
    """What the interpreter needs of the machine: how many of x y z it has, where it stands when
    the program starts (machine coordinates, mm), the G28 / G30 positions per axis (mm, None: not
    given), and the tool table (None: none given, every length 0 and one warning)."""
    axes: int = 3
    machine_name: str = "the machine"
    start_mm: Vec3 = (0.0, 0.0, 0.0)
    g28_mm: tuple[float | None, float | None, float | None] = (None, None, None)
    g30_mm: tuple[float | None, float | None, float | None] = (None, None, None)
    tools: dict[int, Tool] | None = None

    def __post_init__(self):
        if self.axes not in (1, 2, 3):
            raise MotionCardError(f"axes {self.axes!r}: the interpreter drives 1 to 3 axes (x, y, z)")


def interpret(text: str, settings: InterpreterSettings = InterpreterSettings(), source: str = "<gcode>") -> Program:
    """The canonical moves of a program; every error names ``source`` and the line."""
    return _Interpreter(settings, source).run(text)


@dataclass
class _Cycle:
    depth: float | None = None      # the sticky Z (drill-axis) word, program units converted to mm
    r: float | None = None
    p: float = 0.0
    q: float | None = None
    start_level: float = 0.0        # where the series began (machine mm, along the drill axis): G98's level


@dataclass
class _Interpreter:
    settings: InterpreterSettings
    source: str
    pos: list[float] = field(default_factory=list)
    units: float = 1.0
    absolute: bool = True
    arc_absolute: bool = False
    plane: Plane = Plane.XY
    motion: str | None = None
    feed_mm_s: float | None = None
    coord: int = 1
    work: list[list[float]] = field(default_factory=lambda: [[0.0, 0.0, 0.0] for _ in range(10)])
    g92: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    tool_z: float = 0.0
    selected_tool: int | None = None
    loaded_tool: int = 0
    blending: Blending = Blending()
    retract_to_r: bool = False
    cycle: _Cycle = field(default_factory=_Cycle)
    machine_coordinates: bool = False

    def __post_init__(self):
        self.pos = [float(v) for v in self.settings.start_mm]
        self.blocks: list[Block] = []
        self.events: list[ProgramEvent] = []
        self.warnings: list[str] = []
        self.where = self.source

    # -- the program --------------------------------------------------------------------------
    def run(self, text: str) -> Program:
        end_line = None
        for lineno, raw in program_lines(text):
            self.where = f"{self.source}:{lineno}"
            self.lineno = lineno
            words = line_words(raw, self.where)
            if words is None:
                continue
            if self._execute(words):
                end_line = lineno
                break
        if self.events:
            kinds = sorted({e.word for e in self.events})
            self.warnings.append(f"{self.source}: {len(self.events)} word(s) for equipment this machine does not "
                                 f"drive ({' '.join(kinds)}) recorded as events, not executed")
        if not any(isinstance(b, (LinearMove, ArcMove)) for b in self.blocks):
            raise MotionCardError(f"{self.source}: no moves")
        return Program(self.source, tuple(self.blocks), tuple(self.events), tuple(self.warnings), end_line,
                       self.machine_coordinates)

    def fail(self, message: str) -> MotionCardError:
        return MotionCardError(f"{self.where}: {message}")

    def _execute(self, w: LineWords) -> bool:
        """Execute one line; True at M2/M30."""
        codes = self._modal_codes(w)
        self._check_axes(w)
        if "D" in w.values:
            raise self.fail(f"D{w.values['D']:g}: D is the cutter compensation's diameter (G41/G42), which is not "
                            "supported")
        stop = self._stop_code(w)
        if "F" in w.values:
            if not w.values["F"] > 0:
                raise self.fail(f"feed F{w.values['F']:g} must be > 0")
            self.feed_mm_s = w.values["F"] * self.units / 60.0
        self._equipment(w)
        p_users = [c for c in ("4", "10", "64") if codes.get(_GROUP_OF[c]) == c]
        if "P" in w.values and len(p_users) > 1:
            raise self.fail(f"P is ambiguous in {w.text!r}: it belongs to one of G{' and G'.join(p_users)} per line")
        if codes.get("non-modal") == "4":
            seconds = w.values.get("P")
            if seconds is None or seconds < 0:
                raise self.fail(f"G4 needs P, the dwell in seconds (>= 0), in {w.text!r}")
            self.blocks.append(Dwell(seconds, self.lineno))
        self._modes(codes, w)
        motion = codes.get("motion", self.motion)
        nonmodal = codes.get("non-modal")
        self._unused_words(w, codes, motion)
        axis_words = w.has(AXIS_LETTERS)
        consumer = nonmodal if nonmodal in ("10", "28", "30", "92") else codes.get("tool length")
        if consumer not in (None, "43", "49") and "motion" in codes and axis_words:
            raise self.fail(f"G{consumer} and G{codes['motion']} both use the axis words of {w.text!r}")
        if consumer == "43.1":
            pass                                # its Z is the tool length, not a move
        elif nonmodal == "10":
            self._g10(w)
        elif nonmodal in ("28", "30"):
            self._home_move(nonmodal, w)
        elif nonmodal == "92":
            self._g92(w)
        elif nonmodal in ("92.1", "92.2"):
            self.g92 = [0.0, 0.0, 0.0]
        else:
            previous = self.motion
            if "motion" in codes:
                self.motion = codes["motion"]
            self._motion(motion, w, g53=nonmodal == "53", series_start=previous not in CYCLES)
        if stop in (0, 1):
            self.blocks.append(Pause(f"M{stop}", self.lineno))
        return stop in (2, 30)

    # -- words --------------------------------------------------------------------------------
    def _unused_words(self, w: LineWords, codes: dict[str, str], motion: str | None) -> None:
        """LinuxCNC's check_other_codes: a word that nothing on its line uses is an error, not ignored."""
        arc = motion in ("2", "3") and w.has(AXIS_LETTERS)
        cycle = motion in CYCLES
        users = {
            "I": arc, "J": arc, "K": arc, "R": arc or cycle,
            "H": codes.get("tool length") == "43",
            "L": cycle or codes.get("non-modal") == "10",
            "Q": (cycle and motion == "83") or codes.get("path control") == "64",
            "P": (arc or codes.get("non-modal") in ("4", "10") or codes.get("path control") == "64"
                  or (cycle and motion == "82")),
        }
        for letter, used in users.items():
            if letter in w.values and not used:
                raise self.fail(f"{letter}{w.values[letter]:g} with nothing on its line to use it in {w.text!r} "
                                "(I J K R: G2/G3; R also G81-G83; H: G43; L: G10, G81-G83; Q: G83, G64; "
                                "P: G2/G3, G4, G10, G64, G82)")


    def _modal_codes(self, w: LineWords) -> dict[str, str]:
        codes: dict[str, str] = {}
        for g in w.g:
            if g in REFUSED_G:
                raise self.fail(f"G{g}: {REFUSED_G[g]}")
            group = _GROUP_OF.get(g)
            if group is None:
                raise self.fail(f"G{g} is not supported; supported: {SUPPORTED_G}")
            if group in codes:
                raise self.fail(f"G{codes[group]} and G{g} are both in the {group} group in {w.text!r}")
            codes[group] = g
        return codes

    def _check_axes(self, w: LineWords) -> None:
        n = self.settings.axes
        for i, letter in enumerate(AXIS_LETTERS):
            if i >= n and (letter in w.values or OFFSET_LETTERS[i] in w.values):
                word = letter if letter in w.values else OFFSET_LETTERS[i]
                names = ", ".join("xyz"[:n])
                raise self.fail(f"{word}{w.values[word]:g}: {self.settings.machine_name} has {n} axes ({names}); "
                                f"{word} needs a third axis")

    def _stop_code(self, w: LineWords) -> int | None:
        stop = None
        for m in w.m:
            if m in (0, 1, 2, 30):
                if stop is not None:
                    raise self.fail(f"M{stop} and M{m} are both stops in {w.text!r}")
                stop = m
            elif m not in EQUIPMENT_M:
                raise self.fail(f"M{m} is not supported; supported: {SUPPORTED_M}")
        return stop

    def _equipment(self, w: LineWords) -> None:
        for letter in ("S", "T"):
            if letter in w.values:
                self.events.append(ProgramEvent(self.lineno, letter, w.text))
        if "T" in w.values:
            if w.values["T"] < 0 or w.values["T"] != int(w.values["T"]):
                raise self.fail(f"T{w.values['T']:g}: a tool number is a whole number >= 0")
            self.selected_tool = int(w.values["T"])
        for m in w.m:
            if m in EQUIPMENT_M:
                self.events.append(ProgramEvent(self.lineno, f"M{m}", w.text))
                if m == 6 and self.selected_tool is not None:
                    self.loaded_tool = self.selected_tool

    # -- modes --------------------------------------------------------------------------------
    def _modes(self, codes: dict[str, str], w: LineWords) -> None:
        plane = codes.get("plane")
        if plane:
            self.plane = Plane(f"G{plane}")
            if self.plane is not Plane.XY and self.settings.axes < 3:
                raise self.fail(f"G{plane}: the {self.plane.name} plane needs a third axis "
                                f"({self.settings.machine_name} has {self.settings.axes})")
        units = codes.get("units")
        if units:
            self.units = MM_PER_INCH if units == "20" else 1.0
        tool = codes.get("tool length")
        if tool == "43":
            self.tool_z = self._tool_length(w)
        elif tool == "43.1":
            if w.has("XY") or "Z" not in w.values:
                raise self.fail(f"G43.1 takes the tool length as Z (this mill offsets z only), in {w.text!r}")
            self.tool_z = w.values["Z"] * self.units
        elif tool == "49":
            self.tool_z = 0.0
        coord = codes.get("coordinate system")
        if coord:
            self.coord = WORK_CODES.index(coord) + 1
        path = codes.get("path control")
        if path == "61":
            self.blending = Blending(PathMode.EXACT_PATH)
        elif path == "61.1":
            self.blending = Blending(PathMode.EXACT_STOP)
        elif path == "64":
            p, q = w.values.get("P"), w.values.get("Q")
            for letter, v in (("P", p), ("Q", q)):
                if v is not None and v < 0:
                    raise self.fail(f"G64 {letter}{v:g}: a tolerance must be >= 0")
            if q is None:
                q = p                           # LinuxCNC: Q defaults to P; G64 alone has neither
            self.blending = Blending(PathMode.BLEND, None if p is None else p * self.units,
                                     None if q is None else q * self.units)
        distance = codes.get("distance")
        if distance:
            self.absolute = distance == "90"
        arc = codes.get("arc distance")
        if arc:
            self.arc_absolute = arc == "90.1"
        retract = codes.get("canned return")
        if retract:
            self.retract_to_r = retract == "99"

    def _tool_length(self, w: LineWords) -> float:
        number = w.values.get("H")
        if number is None:
            number = self.loaded_tool
        elif number < 0 or number != int(number):
            raise self.fail(f"H{number:g}: a tool number is a whole number >= 0")
        number = int(number)
        tools = self.settings.tools
        if tools is None:
            message = f"{self.source}: no tool table (--tools FILE): every tool length is 0"
            if message not in self.warnings:
                self.warnings.append(message)
            return 0.0
        if number == 0:
            return 0.0
        if number not in tools:
            listed = ", ".join(str(t) for t in sorted(tools)) or "none"
            raise self.fail(f"G43 H{number}: tool {number} is not in the tool table (tools: {listed})")
        return tools[number].length_mm

    # -- offsets ------------------------------------------------------------------------------
    def _offset(self, i: int) -> float:
        return self.work[self.coord][i] + self.g92[i] + (self.tool_z if i == 2 else 0.0)

    def _program(self, i: int) -> float:
        return self.pos[i] - self._offset(i)

    def _g10(self, w: LineWords) -> None:
        level = w.values.get("L")
        if level not in (2, 20):
            raise self.fail(f"G10 L{level if level is None else f'{level:g}'}: supported are G10 L2 and G10 L20 "
                            "(work offsets); tool table and other G10 forms are not")
        if "R" in w.values:
            raise self.fail("G10 R: rotated coordinate systems are not supported")
        if not self.absolute:
            raise self.fail("G10 under G91: give work offsets in G90 (absolute)")
        p = w.values.get("P")
        if p is None or p != int(p) or not 0 <= p <= 9:
            raise self.fail(f"G10 L{level:g} needs P0..P9 (0: the active system, 1-6: G54-G59, 7-9: G59.1-G59.3)")
        system = int(p) or self.coord
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in w.values:
                value = w.values[letter] * self.units
                if level == 2:
                    self.work[system][i] = value
                else:
                    self.work[system][i] = self.pos[i] - self.g92[i] - (self.tool_z if i == 2 else 0.0) - value

    def _g92(self, w: LineWords) -> None:
        if not w.has(AXIS_LETTERS):
            raise self.fail("G92 needs at least one axis word")
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in w.values:
                self.g92[i] = (self.pos[i] - self.work[self.coord][i] - (self.tool_z if i == 2 else 0.0)
                               - w.values[letter] * self.units)

    def _home_move(self, code: str, w: LineWords) -> None:
        stored = self.settings.g28_mm if code == "28" else self.settings.g30_mm
        named = [i for i, letter in enumerate(AXIS_LETTERS) if letter in w.values]
        moving = named or list(range(self.settings.axes))
        missing = ["xyz"[i] for i in moving if stored[i] is None]
        if missing:
            raise self.fail(f"G{code}: the machine file gives no G{code} position for axis {', '.join(missing)} "
                            f"([axes.<n>] g{code}_mm)")
        self.machine_coordinates = True
        if named:
            self._line(MoveKind.RAPID, self._target(w))
        target = list(self.pos)
        for i in moving:
            target[i] = stored[i]
        self._line(MoveKind.RAPID, tuple(target))

    # -- motion -------------------------------------------------------------------------------
    def _target(self, w: LineWords, g53: bool = False) -> Vec3:
        target = list(self.pos)
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in w.values:
                value = w.values[letter] * self.units
                if g53:
                    target[i] = value
                elif self.absolute:
                    target[i] = value + self._offset(i)
                else:
                    target[i] = self.pos[i] + value
        return (target[0], target[1], target[2])

    def _motion(self, motion: str | None, w: LineWords, g53: bool, series_start: bool) -> None:
        axis_words = w.has(AXIS_LETTERS)
        if g53:
            if motion not in ("0", "1"):
                raise self.fail(f"G53 moves with G0 or G1 only (active: {'none' if motion is None else 'G' + motion})")
            if not self.absolute:
                raise self.fail("G53 under G91: machine-coordinate moves are absolute; use G90")
            self.machine_coordinates = True
        if motion in CYCLES:
            if axis_words or "R" in w.values:
                self._drill(motion, w, series_start)
            return
        if not axis_words:
            if motion in ("2", "3") and w.has("IJKR"):
                raise self.fail(f"G{motion} with I J K / R but no end point (axis words) in {w.text!r}")
            return
        if motion is None:
            raise self.fail(f"axis words without a motion mode (G0 G1 G2 G3 G81-G83) in {w.text!r}")
        if motion == "80":
            raise self.fail(f"axis words after G80 (no motion mode) in {w.text!r}")
        target = self._target(w, g53)
        if motion == "0":
            self._line(MoveKind.RAPID, target)
        elif motion == "1":
            self._line(MoveKind.FEED, target)
        else:
            self._arc(target, w, ccw=motion == "3")

    def _need_feed(self, what: str) -> float:
        if self.feed_mm_s is None:
            raise self.fail(f"{what} before any feed F")
        return self.feed_mm_s

    def _line(self, kind: MoveKind, target: Vec3) -> None:
        feed = None if kind is MoveKind.RAPID else self._need_feed("G1")
        start = (self.pos[0], self.pos[1], self.pos[2])
        if target != start:
            self.blocks.append(LinearMove(start, target, kind, feed, self.lineno, self.blending))
        self.pos = list(target)

    def _arc(self, end: Vec3, w: LineWords, ccw: bool) -> None:
        feed = self._need_feed(f"G{3 if ccw else 2}")
        a, b, n = self.plane.axes
        start = (self.pos[0], self.pos[1], self.pos[2])
        s2, e2 = (start[a], start[b]), (end[a], end[b])
        name = f"G{3 if ccw else 2}"
        wrong = OFFSET_LETTERS[n]
        if wrong in w.values:
            raise self.fail(f"{name}: {wrong} is no centre offset in the {self.plane.name} plane ({self.plane.value}); "
                            f"use {OFFSET_LETTERS[a]} and {OFFSET_LETTERS[b]} (LinuxCNC refuses it too: remove the "
                            f"{wrong} word)")
        turns = w.values.get("P", 1.0)
        if turns != int(turns) or turns < 1:
            raise self.fail(f"{name} P{turns:g}: the number of turns is a whole number >= 1")
        if "R" in w.values:
            if w.has(OFFSET_LETTERS):
                raise self.fail(f"{name}: give the centre by I J K or by R, not both")
            r = w.values["R"] * self.units
            chord = math.dist(s2, e2)
            if chord == 0:
                raise self.fail(f"{name} R{w.values['R']:g}: the radius format cannot make a full circle; use I J K")
            if abs(r) < chord / 2 - 1e-3:
                raise self.fail(f"{name}: radius R{w.values['R']:g} cannot join points {chord:g} mm apart")
            h = math.sqrt(max(r * r - chord * chord / 4, 0.0))
            mx, my = (s2[0] + e2[0]) / 2, (s2[1] + e2[1]) / 2
            ux, uy = (e2[0] - s2[0]) / chord, (e2[1] - s2[1]) / chord
            # the centre lies to the left of the chord for a CCW arc of less than 180 deg (R > 0)
            side = 1.0 if ccw == (r > 0) else -1.0
            c2 = (mx - side * h * uy, my + side * h * ux)
        elif w.has(OFFSET_LETTERS):
            ia, ib = w.values.get(OFFSET_LETTERS[a], 0.0) * self.units, w.values.get(OFFSET_LETTERS[b], 0.0) * self.units
            if self.arc_absolute:
                c2 = (ia + self._offset(a), ib + self._offset(b))
            else:
                c2 = (s2[0] + ia, s2[1] + ib)
        else:
            raise self.fail(f"{name} needs I J K or R (the {self.plane.name} plane takes "
                            f"{OFFSET_LETTERS[a]} {OFFSET_LETTERS[b]})")
        r0, r1 = math.dist(c2, s2), math.dist(c2, e2)
        if r0 == 0:
            raise self.fail(f"{name}: the centre is the start point (radius 0)")
        if abs(r0 - r1) > ARC_RADIUS_TOLERANCE * max(1.0, r0):
            raise self.fail(f"{name}: the end is {abs(r0 - r1):.4g} mm off the circle through the start "
                            f"(radius {r0:.4g} mm; tolerance {ARC_RADIUS_TOLERANCE * max(1.0, r0):.3g} mm)")
        a0 = math.atan2(s2[1] - c2[1], s2[0] - c2[0])
        a1 = math.atan2(e2[1] - c2[1], e2[0] - c2[0])
        sweep = a1 - a0
        if ccw:
            sweep = sweep % (2 * math.pi) or 2 * math.pi
        else:
            sweep = -((-sweep) % (2 * math.pi) or 2 * math.pi)
        sweep += math.copysign(2 * math.pi * (int(turns) - 1), sweep)
        center = [0.0, 0.0, 0.0]
        center[a], center[b], center[n] = c2[0], c2[1], start[n]
        self.blocks.append(ArcMove(start, end, (center[0], center[1], center[2]), self.plane, sweep, r0, r1, feed,
                                   self.lineno, self.blending))
        self.pos = list(end)

    def _drill(self, code: str, w: LineWords, series_start: bool) -> None:
        if self.settings.axes < 3:
            raise self.fail(f"G{code}: drilling cycles need a third axis ({self.settings.machine_name} has "
                            f"{self.settings.axes})")
        feed = self._need_feed(f"G{code}")
        a, b, n = self.plane.axes
        depth_letter = AXIS_LETTERS[n]
        cyc = self.cycle
        if series_start:
            cyc.start_level = self.pos[n]
        if depth_letter in w.values:
            cyc.depth = w.values[depth_letter] * self.units
        if "R" in w.values:
            cyc.r = w.values["R"] * self.units
        if "P" in w.values:
            if w.values["P"] < 0:
                raise self.fail(f"G{code} P{w.values['P']:g}: the dwell must be >= 0 s")
            cyc.p = w.values["P"]
        if "Q" in w.values:
            cyc.q = w.values["Q"] * self.units
        if cyc.depth is None or cyc.r is None:
            missing = " and ".join(x for x, v in ((depth_letter, cyc.depth), ("R", cyc.r)) if v is None)
            raise self.fail(f"G{code} needs {missing} (the bottom and the retract level) in this or an earlier block")
        if code == "83" and not (cyc.q and cyc.q > 0):
            raise self.fail("G83 needs Q, the peck depth (> 0)")
        repeats = w.values.get("L", 1.0)
        if repeats != int(repeats) or repeats < 0:
            raise self.fail(f"G{code} L{repeats:g}: the repeat count is a whole number >= 0")
        if self.absolute:
            r_level, bottom = cyc.r + self._offset(n), cyc.depth + self._offset(n)
        else:                                   # R from where the drill axis stands, the bottom from R
            r_level = self.pos[n] + cyc.r
            bottom = r_level + cyc.depth
        if r_level < bottom:
            raise self.fail(f"G{code}: the R level ({r_level:g} mm) is below the bottom ({bottom:g} mm)")
        clear = r_level if self.retract_to_r else max(r_level, cyc.start_level)
        for _ in range(int(repeats)):
            if self.absolute:
                target = self._target(w)
                hole = (target[a], target[b])
            else:
                hole = (self.pos[a] + w.values.get(AXIS_LETTERS[a], 0.0) * self.units,
                        self.pos[b] + w.values.get(AXIS_LETTERS[b], 0.0) * self.units)
            for step in drill_hole(code, (self.pos[0], self.pos[1], self.pos[2]), hole, self.plane, r_level, bottom,
                                   clear, cyc.p, cyc.q or 0.0):
                if step.kind is None:
                    self.blocks.append(Dwell(step.dwell_s, self.lineno))
                else:
                    self._line(step.kind, step.target)
