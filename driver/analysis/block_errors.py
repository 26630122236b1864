"""Contour error of a part program per block: the logged contour error (the distance of the measured
position to the planned path, driver/motion/trajectory.py) grouped by the program line whose move the
reference was on, and the path length along the reference, for the report's plots along the path.

Pure numerics over a RunLog's arrays; no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from driver.recording.runlog import RunLog


@dataclass(frozen=True)
class BlockError:
    """One program line: its measured ticks with fresh feedback, RMS and max contour error (mm)."""

    line: int
    samples: int
    contour_rms_mm: float
    contour_max_mm: float

    def as_dict(self) -> dict:
        """The block's figures for JSON."""
        return {"line": self.line, "samples": self.samples, "contour_rms_mm": self.contour_rms_mm,
                "contour_max_mm": self.contour_max_mm}


def has_blocks(log: RunLog) -> bool:
    """A log of a part program: its trajectory names the source line of every move."""
    traj = log.trajectory
    return bool(traj.lines) and len(traj.lines) == len(traj.segments)


def counted(log: RunLog) -> tuple[np.ndarray, np.ndarray]:
    """The ticks that count (measured, fresh feedback) and the contour error of every logged tick."""
    pe = log.path_errors
    n = min(log.ticks, len(pe["measured"]), log.trajectory.ticks)
    mask = pe["measured"][:n] & log.fresh()[:n]
    return mask, np.abs(np.asarray(pe["contour_error_mm"][:n], float))


def tick_lines(log: RunLog) -> np.ndarray:
    """Per logged tick (up to the trajectory's end), the program line its reference was on."""
    traj = log.trajectory
    mask, _ = counted(log)
    return np.asarray(traj.lines, dtype=np.int64)[traj.segment_index[:mask.size]]


def block_errors(log: RunLog) -> list[BlockError]:
    """Per program line with at least one counted tick, in program order (the order they ran)."""
    if not has_blocks(log):
        return []
    mask, err = counted(log)
    lines = tick_lines(log)[mask]
    err = err[mask]
    if lines.size == 0:
        return []
    order = np.argsort(lines, kind="stable")
    lines, err = lines[order], err[order]
    starts = np.flatnonzero(np.r_[True, lines[1:] != lines[:-1]])
    counts = np.diff(np.r_[starts, lines.size])
    sq = np.add.reduceat(err * err, starts)
    peak = np.maximum.reduceat(err, starts)
    return [BlockError(int(lines[s]), int(c), float(np.sqrt(q / c)), float(m))
            for s, c, q, m in zip(starts, counts, sq, peak)]


def worst_blocks(blocks: list[BlockError], n: int = 5) -> list[BlockError]:
    """The ``n`` lines with the largest maximum contour error, largest first."""
    return sorted(blocks, key=lambda b: b.contour_max_mm, reverse=True)[:n]


def path_length_mm(log: RunLog) -> np.ndarray:
    """Per logged tick, the distance travelled along the reference (mm, every axis) since the start."""
    traj = log.trajectory
    mask, _ = counted(log)
    ref = traj.ref_mm[:mask.size]
    step = np.linalg.norm(np.diff(ref, axis=0), axis=1)
    return np.r_[0.0, np.cumsum(step)]


def along_path(log: RunLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The counted ticks' path length (mm), contour error (mm, >= 0) and measured position (mm, in the
    trajectory's coordinates), for plots along the path and of the path coloured by the error."""
    mask, err = counted(log)
    s = path_length_mm(log)
    pos = log.positions()[:mask.size]
    offset = log.references()[0] - log.trajectory.ref_mm[0]
    return s[mask], err[mask], (pos - offset)[mask]
