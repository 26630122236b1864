"""G64 Q, LinuxCNC's naive-CAM detector: a run of short straight feed moves that stays within Q of one
line becomes that line, so that a CAM tool's chain of tiny collinear blocks is planned as one move.

The rule (LinuxCNC's canon layer applies it between its interpreter and its trajectory planner; this
is the same rule, written here from its description):

* Only G1 moves (straight, at the feed) in G64 with a Q above 0 chain; a rapid, an arc, a dwell, a
  pause, a change of feed or of path control, and a line with a word for other equipment (S, M3-M9,
  T: it acts where it is written) end a chain.
* A move joins the chain when every point the chain has passed through so far (the ends of its
  moves) lies within Q of the straight line from the chain's start to the move's end, and that end
  is not the chain's start. At most ``MAX_CHAIN`` moves join one chain (LinuxCNC's 100): the check is
  over the whole chain, and a bound keeps it linear in the program's length.
* The chain becomes one move from its start to its last end, with the last move's line (as
  LinuxCNC reports it) and the chain's feed and path control.

The programmed path (the polyline) stays within Q of the merged line: the distance to a segment is a
convex function, so along each programmed move it is largest at the move's ends, which the rule
checked. ``NaiveCamMerge`` records how many moves were joined and the largest such distance. Q comes from
``G64 P- Q-``; without Q it is P (LinuxCNC's rule); G64 without P merges nothing. Pure geometry.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import replace

from driver.motion.moves import LinearMove, MoveKind, NaiveCamMerge, PathMode, Program

MAX_CHAIN = 100


def _tolerance(m) -> float:
    """The Q a move may chain under, 0 where it may not chain."""
    if not isinstance(m, LinearMove) or m.kind is not MoveKind.FEED or m.blending.mode is not PathMode.BLEND:
        return 0.0
    return m.blending.naive_cam_mm or 0.0


def _squared_distances(chain, a, b):
    """The squared distances (mm^2) of the ends of the moves in ``chain`` to the segment from ``a`` to
    ``b``, one by one (plain floats: this runs once per programmed move, over its chain)."""
    ax, ay, az = a
    dx, dy, dz = b[0] - ax, b[1] - ay, b[2] - az
    dd = dx * dx + dy * dy + dz * dz
    for m in chain:
        ex, ey, ez = m.end[0] - ax, m.end[1] - ay, m.end[2] - az
        t = 0.0 if dd == 0 else min(1.0, max(0.0, (ex * dx + ey * dy + ez * dz) / dd))
        rx, ry, rz = ex - t * dx, ey - t * dy, ez - t * dz
        yield rx * rx + ry * ry + rz * rz


def merge_collinear(program: Program) -> Program:
    """``program`` with its naive-CAM chains joined (see the module's docstring); its ``naive_cam``
    says what was joined."""
    event_lines = sorted({e.line for e in program.events})
    out, chain = [], []
    chains = joined = 0
    worst = 0.0

    def flush():
        nonlocal chains, joined, worst
        if len(chain) == 1:
            out.append(chain[0])
        elif chain:
            first, last = chain[0], chain[-1]
            worst = max(worst, math.sqrt(max(_squared_distances(chain[:-1], first.start, last.end))))
            out.append(replace(last, start=first.start))
            chains += 1
            joined += len(chain)
        chain.clear()

    def links(m) -> bool:
        last, first = chain[-1], chain[0]
        q = _tolerance(m)
        if q <= 0 or len(chain) >= MAX_CHAIN or m.feed_mm_s != last.feed_mm_s or m.blending != last.blending:
            return False
        if bisect.bisect_right(event_lines, m.line) > bisect.bisect_right(event_lines, last.line):
            return False                                # an equipment word acts between them
        if m.end == first.start:
            return False
        q2 = q * q
        return all(d2 <= q2 for d2 in _squared_distances(chain, first.start, m.end))

    for block in program.blocks:
        if chain and not (_tolerance(block) > 0 and links(block)):
            flush()
        if _tolerance(block) > 0:
            chain.append(block)
        else:
            out.append(block)
    flush()
    return replace(program, blocks=tuple(out), naive_cam=NaiveCamMerge(chains, joined, worst))
