"""The canonical moves a part program becomes: what the RS274/NGC interpreter hands the planner.

Everything here is in machine coordinates and millimetres (the interpreter has applied units,
distance modes, work and G92 offsets and tool lengths), over the first three axes (x, y, z; a
two-axis machine's z stays 0). A ``LinearMove`` is a straight line, an ``ArcMove`` an arc in one of
the three planes with, for a helix, linear travel along the plane's normal, and, where the
program's end point lies a little off the circle through its start, a radius that changes
linearly with the angle (as LinuxCNC's interpreter makes it). ``Dwell`` and ``Pause`` stand between
moves. Pure geometry, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

Vec3 = tuple[float, float, float]


class MoveKind(Enum):
    """How fast a move goes: at the axis limits (rapid) or at the programmed feed."""
    RAPID = "rapid"          # G0: at the axis limits
    FEED = "feed"            # G1/G2/G3 and the feed parts of drilling cycles: at the programmed feed


class PathMode(Enum):
    """RS274/NGC path control (modal group 13)."""
    EXACT_PATH = "G61"       # through every programmed point, no blending
    EXACT_STOP = "G61.1"     # stop at the end of every move
    BLEND = "G64"            # blend corners within a tolerance


class Plane(Enum):
    """The arc plane (modal group 2): its first and second axis and its normal (indices x=0 y=1 z=2);
    positive sweep is counter-clockwise seen from the normal's positive side."""
    XY = "G17"
    ZX = "G18"
    YZ = "G19"

    @property
    def axes(self) -> tuple[int, int, int]:
        """The plane's (first, second, normal) axis indices."""
        return {Plane.XY: (0, 1, 2), Plane.ZX: (2, 0, 1), Plane.YZ: (1, 2, 0)}[self]


@dataclass(frozen=True)
class Blending:
    """The path control in force for one move. ``tolerance_mm`` None: the machine's default."""
    mode: PathMode = PathMode.BLEND
    tolerance_mm: float | None = None       # G64 P
    naive_cam_mm: float | None = None       # G64 Q


@dataclass(frozen=True)
class LinearMove:
    """A straight move of a part program, in machine coordinates (mm)."""
    start: Vec3
    end: Vec3
    kind: MoveKind
    feed_mm_s: float | None                 # None for a rapid
    line: int                               # the program line it comes from (1-based)
    blending: Blending = Blending()

    @property
    def length_mm(self) -> float:
        """The move's length."""
        return math.dist(self.start, self.end)

    def point(self, u) -> np.ndarray:
        """Points at path parameter u in [0, 1] (shape (..., 3))."""
        u = np.asarray(u, float)
        a, b = np.asarray(self.start), np.asarray(self.end)
        return a + u[..., None] * (b - a)


@dataclass(frozen=True)
class ArcMove:
    """A circular or helical move of a part program (G2/G3) in ``plane``, in machine coordinates (mm)."""
    start: Vec3
    end: Vec3
    center: Vec3                            # in the plane; its normal coordinate is the start's
    plane: Plane
    sweep_rad: float                        # signed, counter-clockwise positive seen from the normal
    radius_start_mm: float
    radius_end_mm: float
    feed_mm_s: float
    line: int
    blending: Blending = Blending()
    kind: MoveKind = MoveKind.FEED

    @property
    def rise_mm(self) -> float:
        """Travel along the plane's normal (a helix's pitch times its turns)."""
        n = self.plane.axes[2]
        return self.end[n] - self.start[n]

    @property
    def start_angle_rad(self) -> float:
        """The start point's angle about the centre, in the plane."""
        a, b, _ = self.plane.axes
        return math.atan2(self.start[b] - self.center[b], self.start[a] - self.center[a])

    @property
    def length_mm(self) -> float:
        """Arc length (exact for a circle or helix; the mean radius for the small spiral)."""
        planar = abs(self.sweep_rad) * (self.radius_start_mm + self.radius_end_mm) / 2
        return math.hypot(planar, self.rise_mm)

    def point(self, u) -> np.ndarray:
        """Points at path parameter u in [0, 1] (angle, radius and rise linear in u)."""
        u = np.asarray(u, float)
        a, b, n = self.plane.axes
        ang = self.start_angle_rad + self.sweep_rad * u
        r = self.radius_start_mm + (self.radius_end_mm - self.radius_start_mm) * u
        out = np.empty(u.shape + (3,))
        out[..., a] = self.center[a] + r * np.cos(ang)
        out[..., b] = self.center[b] + r * np.sin(ang)
        out[..., n] = self.start[n] + self.rise_mm * u
        return out


@dataclass(frozen=True)
class Dwell:
    """A pause of a part program (G4), in seconds."""
    seconds: float
    line: int


@dataclass(frozen=True)
class Pause:
    """M0 (program stop) or M1 (optional stop): the run stops cleanly here and says so."""
    code: str
    line: int


Move = LinearMove | ArcMove
Block = LinearMove | ArcMove | Dwell | Pause


@dataclass(frozen=True)
class ProgramEvent:
    """A word for equipment this machine does not drive (S, T, M3-M9), kept with its line."""
    line: int
    word: str
    text: str


@dataclass(frozen=True)
class NaiveCamMerge:
    """What G64 Q's naive-CAM detector (``driver.motion.naive_cam``) did to a program."""
    chains: int                 # runs of two or more moves that became one move each
    moves_joined: int           # programmed moves in those runs
    deviation_max_mm: float     # the largest distance of a programmed point to its merged line

    @property
    def moves_removed(self) -> int:
        """How many moves the joining removed."""
        return self.moves_joined - self.chains


@dataclass(frozen=True)
class Program:
    """An interpreted part program: its blocks (moves and dwells), events, warnings and where it ended."""
    source: str
    blocks: tuple[Block, ...]
    events: tuple[ProgramEvent, ...]
    warnings: tuple[str, ...]
    end_line: int | None                    # the M2/M30 line, or None (the program ran off its end)
    machine_coordinates: bool               # uses G53/G28/G30: needs the machine position (homed)
    naive_cam: NaiveCamMerge | None = None  # set once the G64 Q chains are joined (None: not applied)

    @property
    def moves(self) -> list[Move]:
        """The program's moves (no dwells), in order."""
        return [b for b in self.blocks if isinstance(b, (LinearMove, ArcMove))]
