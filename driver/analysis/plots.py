"""Report figures (PNG, headless): magnified polar contour error, errors and commands over time,
disturbance estimate, lateness histogram; for part programs, the contour error along the path and the
path coloured by it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from design.plots import pyplot, save_figure
from driver.analysis import block_errors
from driver.analysis.report import measured_points
from driver.recording.runlog import RunLog


def _slug(log: RunLog) -> str:
    return Path(log.path).stem


def polar_contour(plt, logs: list[RunLog], path: Path, magnification: float) -> Path | None:
    """Write the polar plot of the circular tests among ``logs`` to ``path``, the radial error
    magnified ``magnification`` times; None when none is a circle.
    """
    circles = [l for l in logs if l.params.get("kind") == "circle"]
    if not circles:
        return None
    fig = plt.figure(figsize=(7, 7))
    ax = fig.add_subplot(111, projection="polar")
    R = circles[0].params["radius_mm"]
    th = np.linspace(0, 2 * np.pi, 721)
    ax.plot(th, np.full_like(th, R), "k-", lw=0.8, label=f"nominal R = {R:g} mm")
    for log in circles:
        pts, _ = measured_points(log)
        c = np.asarray(log.params["center_mm"])
        d = pts - c
        ang = np.arctan2(d[:, 1], d[:, 0])
        err = np.linalg.norm(d, axis=1) - log.params["radius_mm"]
        order = np.argsort(ang)
        ax.plot(ang[order], R + magnification * err[order], lw=1.0, label=log.label)
    ax.set_rmax(R * 1.25)
    ax.set_rmin(R * 0.75)
    ax.set_title(f"contour error x{magnification:g} (radial scale)")
    ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.15), fontsize=8)
    return save_figure(fig, path)


def path_plots(plt, log: RunLog, out: Path) -> list[Path]:
    """A part program: its contour error over the path length, with the worst lines marked, and its
    measured path in the planes of its axes (xy, and xz with a third axis) coloured by the error."""
    if not block_errors.has_blocks(log):
        return []
    s, err, pos = block_errors.along_path(log)
    if s.size == 0:
        return []
    um = err * 1e3
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(s, um, lw=0.8)
    worst = block_errors.worst_blocks(block_errors.block_errors(log), 3)
    lines = block_errors.tick_lines(log)[block_errors.counted(log)[0]]
    for b in worst:
        k = np.flatnonzero(lines == b.line)
        i = k[np.argmax(um[k])]
        ax.annotate(f"line {b.line}", (s[i], um[i]), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel("path length (mm)")
    ax.set_ylabel("contour error (um)")
    ax.set_title(f"contour error along the path, {log.label}")
    p1 = out / f"{_slug(log)}-along-path.png"
    save_figure(fig, p1)
    planes = [(0, 1)] + ([(0, 2)] if pos.shape[1] >= 3 and np.ptp(pos[:, 2]) > 0 else [])
    names = log.machine.axis_names
    fig, axes = plt.subplots(1, len(planes), figsize=(6 * len(planes) + 1, 5.5), squeeze=False,
                             layout="constrained")
    for ax, (i, j) in zip(axes[0], planes):
        sc = ax.scatter(pos[:, i], pos[:, j], c=um, s=2, cmap="viridis", vmin=0.0, vmax=max(float(um.max()), 1e-6))
        ax.set_xlabel(f"{names[i]} (mm)")
        ax.set_ylabel(f"{names[j]} (mm)")
        ax.set_aspect("equal", adjustable="datalim")
    fig.colorbar(sc, ax=axes[0].tolist(), label="contour error (um)")
    fig.suptitle(f"measured path coloured by its contour error, {log.label}")
    p2 = out / f"{_slug(log)}-path-error.png"
    save_figure(fig, p2)
    return [p1, p2]


def time_plots(plt, log: RunLog, out: Path) -> list[Path]:
    """Write ``log``'s signals over time (errors, D/A output, observer estimate, timing) as PNG files
    named after ``out``; returns their paths.
    """
    T = log.machine.period_s
    files = []
    t = np.arange(log.ticks) * T
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    pe = log.path_errors
    n = min(len(t), len(pe["tracking_error_mm"]))
    axes[0].plot(t[:n], pe["tracking_error_mm"][:n] * 1e3, lw=0.8, label="tracking")
    axes[0].plot(t[:n], pe["contour_error_mm"][:n] * 1e3, lw=0.8, label="contour")
    axes[0].set_ylabel("error (um)")
    axes[0].legend(fontsize=8)
    for a in log.axes:
        axes[1].plot(t, a.dac_v, lw=0.8, label=f"D/A {a.name}")
        axes[2].plot(t, a.disturbance_estimate_mm_s, lw=0.8, label=f"d_hat {a.name}")
    axes[1].set_ylabel("D/A command (V)")
    axes[1].legend(fontsize=8)
    axes[2].set_ylabel("disturbance estimate (mm/s)")
    axes[2].legend(fontsize=8)
    axes[2].set_xlabel("time (s)")
    fig.suptitle(log.label)
    p = out / f"{_slug(log)}-signals.png"
    save_figure(fig, p)
    files.append(p)
    late = log.timing["lateness_us"]
    if late.size:
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.hist(late, bins=np.logspace(-1, max(np.log10(max(late.max(), 1.0)), 1) + 0.1, 60))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("SYNC lateness (us)")
        ax.set_ylabel("ticks")
        ax.set_title(f"lateness, {log.label} ({log.mode})")
        p = out / f"{_slug(log)}-lateness.png"
        save_figure(fig, p)
        files.append(p)
    return files


def write_report_plots(logs: list[RunLog], out_dir: str | Path, magnification: float = 100.0) -> list[Path]:
    """Write every plot of ``motioncard report`` for ``logs`` into ``out_dir`` (polar plots magnified
    ``magnification`` times, signals over time); returns their paths.
    """
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for log in logs:
        p = polar_contour(plt, [log], out / f"{_slug(log)}-polar.png", magnification)
        if p:
            files.append(p)
        files += path_plots(plt, log, out)
        files += time_plots(plt, log, out)
    if len(logs) > 1:
        p = polar_contour(plt, logs, out / "polar-overlay.png", magnification)
        if p:
            files.append(p)
    return files
