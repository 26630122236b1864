"""The drilling cycles G81, G82 and G83 expanded into moves, as LinuxCNC's interpreter expands them.

One hole, in machine coordinates along the plane's normal (the drill axis; z in G17): rapid to the
clear level if the tool is below it, rapid over the hole in the plane, rapid down to the R level,
then feed to the bottom (G81), with a dwell there (G82), or in pecks of Q with a rapid back to R
after each and a rapid down to just above the last depth (G83), and last a rapid back to the
clear level: R under G99, the higher of R and the level the series started from under G98.
Pure: returns the steps; the interpreter turns them into moves.
"""

from __future__ import annotations

from dataclasses import dataclass

from driver.motion.moves import MoveKind, Plane, Vec3

PECK_CLEARANCE_MM = 0.254       # G83's rapid stops this far above the last depth (LinuxCNC: 0.010 in)


@dataclass(frozen=True)
class CycleStep:
    """One step of an expanded canned cycle: a move of ``kind`` to ``target``, or a dwell."""
    kind: MoveKind | None       # None: a dwell of ``dwell_s``
    target: Vec3
    dwell_s: float = 0.0


def drill_hole(code: str, position: Vec3, hole: tuple[float, float], plane: Plane, r_level: float,
               bottom: float, clear_level: float, dwell_s: float = 0.0, peck_mm: float = 0.0) -> list[CycleStep]:
    """The steps of one hole of ``code`` ("81", "82", "83") from ``position``; levels along the
    plane's normal, ``hole`` in the plane's two axes, all machine coordinates in mm."""
    a, b, n = plane.axes
    steps: list[CycleStep] = []
    here = list(position)

    def go(kind: MoveKind, **coords: float) -> None:
        for axis, value in coords.items():
            here[{"a": a, "b": b, "n": n}[axis]] = value
        steps.append(CycleStep(kind, (here[0], here[1], here[2])))

    if here[n] < clear_level:
        go(MoveKind.RAPID, n=clear_level)
    go(MoveKind.RAPID, a=hole[0], b=hole[1])
    go(MoveKind.RAPID, n=r_level)
    if code == "83":
        depth = r_level - peck_mm
        while depth > bottom:
            go(MoveKind.FEED, n=depth)
            go(MoveKind.RAPID, n=r_level)
            go(MoveKind.RAPID, n=depth + PECK_CLEARANCE_MM)
            depth -= peck_mm
    go(MoveKind.FEED, n=bottom)
    if code == "82" and dwell_s > 0:
        steps.append(CycleStep(None, (here[0], here[1], here[2]), dwell_s))
    go(MoveKind.RAPID, n=clear_level)
    return steps
