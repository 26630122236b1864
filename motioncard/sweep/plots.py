"""The figures of a sweep (headless matplotlib): each metric against each swept value, a heatmap for
a two-key grid, and the worst-case envelope over the random samples at every grid point."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from design.plots import pyplot, save_figure
from motioncard.sweep.runs import STATUS_OK
from motioncard.sweep.spec import SweepSpec

PLOTTED = ("contour_rms_mm", "tracking_rms_mm", "iso_G_um", "margin_gain_high")


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def write_sweep_plots(rows: list[dict[str, Any]], spec: SweepSpec, out_dir: str | Path) -> list[Path]:
    plt = pyplot()
    out = Path(out_dir)
    ok = [r for r in rows if r["status"] == STATUS_OK]
    paths: list[Path] = []
    if not ok:
        return paths
    for key in spec.swept_keys:
        xs = [r[key] for r in ok]
        fig, axes = plt.subplots(1, len(PLOTTED), figsize=(4 * len(PLOTTED), 3.4))
        labels = sorted(set(xs), key=str) if not _numeric(xs) else None
        for ax, metric in zip(axes, PLOTTED):
            ys = [r[metric] for r in ok]
            x = xs if labels is None else [labels.index(v) for v in xs]
            ax.plot(x, ys, ".", alpha=0.5)
            ax.set_xlabel(key)
            ax.set_ylabel(metric)
            if labels is not None:
                ax.set_xticks(range(len(labels)), [str(v) for v in labels], rotation=30)
            ax.grid(True, alpha=0.3)
        fig.suptitle(f"{metric_title(spec)}: metrics vs {key}")
        p = out / f"vs_{_safe(key)}.png"
        save_figure(fig, p, dpi=90)
        paths.append(p)
    if len(spec.grid) == 2:
        paths.append(_heatmap(plt, ok, spec, out))
    if spec.n_random and spec.grid:
        paths.append(_envelope(plt, ok, spec, out))
    return paths


def metric_title(spec: SweepSpec) -> str:
    r = spec.run
    return f"case {r['case']}, {r['feed']:g} mm/min, radius {r['radius']:g} mm"


def _order(text: str) -> tuple:
    """Sort key of a grid value shown as text: numbers by value, before anything else."""
    try:
        return (0, float(text), "")
    except ValueError:
        return (1, 0.0, text)


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in key)


def _heatmap(plt, ok, spec: SweepSpec, out: Path) -> Path:
    kx, ky = list(spec.grid)
    xs, ys = [str(v) for v in spec.grid[kx]], [str(v) for v in spec.grid[ky]]
    grid = np.full((len(ys), len(xs)), np.nan)
    for iy, vy in enumerate(ys):
        for ix, vx in enumerate(xs):
            vals = [r["contour_rms_mm"] for r in ok if str(r[kx]) == vx and str(r[ky]) == vy]
            if vals:
                grid[iy, ix] = float(np.mean(vals)) * 1e3
    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(xs)), xs, rotation=30)
    ax.set_yticks(range(len(ys)), ys)
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    for iy in range(len(ys)):
        for ix in range(len(xs)):
            if not math.isnan(grid[iy, ix]):
                ax.text(ix, iy, f"{grid[iy, ix]:.2f}", ha="center", va="center", color="w", fontsize=8)
    fig.colorbar(im, label="contour error RMS, um (mean over samples)")
    p = out / "heatmap_contour_rms.png"
    save_figure(fig, p, dpi=90)
    return p


def _envelope(plt, ok, spec: SweepSpec, out: Path) -> Path:
    """Per grid point over its random samples: median, 95th percentile and worst contour error."""
    points: dict[tuple, list[float]] = {}
    for r in ok:
        points.setdefault(tuple(str(r[k]) for k in spec.grid), []).append(r["contour_rms_mm"] * 1e3)
    keys = sorted(points, key=lambda k: tuple(_order(v) for v in k))
    stats = np.array([[np.median(points[k]), np.percentile(points[k], 95), np.max(points[k])] for k in keys])
    fig, ax = plt.subplots(figsize=(max(6, 0.5 * len(keys)), 4))
    x = np.arange(len(keys))
    ax.plot(x, stats[:, 0], "o-", label="median")
    ax.plot(x, stats[:, 1], "s-", label="95th percentile")
    ax.plot(x, stats[:, 2], "^-", label="worst case")
    ax.set_xticks(x, [", ".join(k) for k in keys], rotation=30, ha="right")
    ax.set_xlabel(" / ".join(spec.grid))
    ax.set_ylabel("contour error RMS, um")
    ax.set_title(f"envelope over {spec.n_random} random samples")
    ax.legend()
    ax.grid(True, alpha=0.3)
    p = out / "envelope_contour_rms.png"
    save_figure(fig, p, dpi=90)
    return p
