"""Figures of a plan (PNG, headless): the feed over time against the programmed feed and the
exact-stop plan, each axis's acceleration and jerk against its limits, and the path in the plane
of its two widest axes coloured by how far the planned reference leaves the programmed path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from design.plots import pyplot, save_figure
from driver.analysis.plan_analysis import planned_deviation_mm
from driver.motion.moves import MoveKind
from driver.motion.planner import Plan, PlannerLimits


def plan_figures(plan: Plan, exact: Plan, limits: PlannerLimits, out_dir: Path, stem: str, axes: int = 3) -> list[Path]:
    """Write a part program's plan as PNG files into ``out_dir`` named after ``stem``: feed along the
    path against the exact-stop plan ``exact``, each axis against ``limits``, and the path; returns
    their paths.
    """
    plt = pyplot()
    out_dir.mkdir(parents=True, exist_ok=True)
    dt = limits.period_s
    paths = [_feed(plt, plan, exact, dt, out_dir / f"{stem}-feed.png"),
             _limits(plt, plan, limits, axes, out_dir / f"{stem}-limits.png"),
             _path(plt, plan, out_dir / f"{stem}-path.png", axes)]
    return paths


def _feed(plt, plan: Plan, exact: Plan, dt: float, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(9, 4))
    for p, label in ((plan, f"look-ahead ({plan.ticks * dt:.2f} s)"), (exact, f"exact stop ({exact.ticks * dt:.2f} s)")):
        speed = np.linalg.norm(np.diff(p.ref_mm, axis=0), axis=1) / dt * 60
        ax.plot(np.arange(speed.size) * dt, speed, lw=0.8, label=label)
    feed = np.array([m.feed_mm_s * 60 if m.kind is MoveKind.FEED else np.nan for m in plan.moves])
    ax.plot(np.arange(plan.block.size) * dt, feed[plan.block], "k:", lw=0.8, label="programmed feed")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("path speed (mm/min)")
    ax.legend(fontsize=8)
    ax.set_title("feed along the program")
    return save_figure(fig, path)


def _limits(plt, plan: Plan, limits: PlannerLimits, axes: int, path: Path) -> Path:
    dt = limits.period_s
    fig, rows = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for row, (order, name, lim) in zip(rows, ((1, "velocity", limits.max_velocity_mm_s),
                                              (2, "acceleration", limits.max_acceleration_mm_s2),
                                              (3, "jerk", limits.max_jerk_mm_s3))):
        d = np.diff(plan.ref_mm, n=order, axis=0) / dt ** order
        t = np.arange(d.shape[0]) * dt
        for i in range(axes):
            row.plot(t, d[:, i] / lim[i], lw=0.7, label="xyz"[i])
        row.axhline(1.0, color="r", lw=0.6)
        row.axhline(-1.0, color="r", lw=0.6)
        row.set_ylabel(f"{name} / limit")
        row.legend(fontsize=7, loc="upper right")
    rows[-1].set_xlabel("time (s)")
    rows[0].set_title("each axis against its limits (red: the limit)")
    return save_figure(fig, path)


def _path(plt, plan: Plan, path: Path, axes: int) -> Path:
    dev_um = planned_deviation_mm(plan) * 1e3
    span = np.ptp(plan.ref_mm[:, :axes], axis=0)
    i, j = sorted(np.argsort(span)[-2:]) if axes >= 2 else (0, 0)
    fig, ax = plt.subplots(figsize=(7, 6))
    sc = ax.scatter(plan.ref_mm[:, i], plan.ref_mm[:, j], c=dev_um, s=1.5, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="distance to the programmed path (um)")
    ax.set_xlabel(f"{'xyz'[i]} (mm)")
    ax.set_ylabel(f"{'xyz'[j]} (mm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("planned path, coloured by its deviation")
    return save_figure(fig, path)
