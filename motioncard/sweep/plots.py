"""The figures of a sweep (headless matplotlib): each metric against each swept value, a heatmap for
a two-key grid, and the worst-case envelope over the random samples at every grid point."""

from __future__ import annotations

import math
import re
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from design.plots import pyplot, save_figure
from motioncard.sweep.runs import STATUS_OK
from motioncard.sweep.spec import SweepSpec

PLOTTED = ("contour_rms_mm", "tracking_rms_mm", "iso_G_um", "margin_gain_high")
METRIC_LABELS = {"contour_rms_mm": "contour error RMS (mm)", "tracking_rms_mm": "tracking error RMS (mm)",
                 "iso_G_um": "ISO 230-4 circular deviation G (um)",
                 "margin_gain_high": "gain margin, highest plant gain factor (-)"}
RUN_UNITS = {"feed": "mm/min", "radius": "mm", "turns": "turns", "case": "", "direction": ""}


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _text(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


@lru_cache(maxsize=1)
def _field_units() -> dict[str, str]:
    """The unit of every machine-file field, from the validator's own ranges (``machine.field_reference``):
    "in (0, 500) Hz" gives Hz, a range without a unit a dimensionless field ("-")."""
    from machine.field_reference import reference
    units = {}
    for f in reference():
        m = re.match(r"^in [\[(][^\])]*[\])]\s*(.*)$", f.allowed) or re.match(r"^\((.*)\)$", f.allowed)
        if f.kind in ("number", "integer", "numbers"):
            units[f.path] = m.group(1).strip() if m and m.group(1).strip() else "-"
    return units


def unit_of(key: str) -> str:
    """The unit of a swept key: a run setting's, or the machine-file field's ("" for a category)."""
    if key in RUN_UNITS:
        return RUN_UNITS[key]
    from machine.field_reference import general_path
    return _field_units().get(general_path(key), "-")


def axis_label(key: str) -> str:
    """A sweep key as an axis label with its unit, e.g. "feed_mm_min (mm/min)"."""
    unit = unit_of(key)
    return f"{key} ({unit})" if unit else key


def fixed_title(spec: SweepSpec) -> str:
    """What every run of the sweep shares: the run settings that are not swept."""
    swept = set(spec.swept_keys)
    r = spec.run
    parts = [f"case {r['case']}" if "case" not in swept else "",
             f"{r['feed']:g} mm/min" if "feed" not in swept else "",
             f"radius {r['radius']:g} mm" if "radius" not in swept else "",
             f"{r['turns']:g} turns" if "turns" not in swept else "",
             f"{r['direction']}" if "direction" not in swept else ""]
    return ", ".join(p for p in parts if p)


def varying(rows: list[dict[str, Any]], metrics=PLOTTED) -> list[str]:
    """The metrics that vary over ``rows`` (a constant one is a flat line: not plotted)."""
    out = []
    for m in metrics:
        vals = [r[m] for r in rows if r.get(m) is not None and not (isinstance(r[m], float) and math.isnan(r[m]))]
        if vals and max(vals) != min(vals):
            out.append(m)
    return out


def vs_figure(plt, ok: list[dict[str, Any]], spec: SweepSpec, key: str, metrics: list[str]):
    """Each varying metric against ``key``, one colour per combination of the other grid values."""
    others = [k for k in spec.grid if k != key]
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in ok:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    xs_all = [r[key] for r in ok]
    labels = None if _numeric(xs_all) else sorted({_text(v) for v in xs_all}, key=_order)
    fig, axes = plt.subplots(1, len(metrics), figsize=(4 * len(metrics), 3.6), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for g, rs in sorted(groups.items(), key=lambda kv: tuple(_order(_text(v)) for v in kv[0])):
            x = [r[key] for r in rs] if labels is None else [labels.index(_text(r[key])) for r in rs]
            name = ", ".join(f"{k} = {_text(v)}" + (f" {unit_of(k)}" if unit_of(k) not in ("", "-") else "")
                             for k, v in zip(others, g))
            ax.plot(x, [r[metric] for r in rs], ".", alpha=0.5, label=name or None)
        ax.set_xlabel(axis_label(key))
        ax.set_ylabel(METRIC_LABELS.get(metric, metric))
        if labels is not None:
            ax.set_xticks(range(len(labels)), labels, rotation=30)
        ax.grid(True, alpha=0.3)
        if others:
            ax.legend(fontsize=7)
    fig.suptitle(f"{fixed_title(spec)}: metrics against {key}")
    return fig


def write_sweep_plots(rows: list[dict[str, Any]], spec: SweepSpec, out_dir: str | Path) -> list[Path]:
    """The figures of a finished sweep in ``out_dir``: ``vs_<key>.png`` per swept key (the metrics that
    vary), a heatmap for a two-key grid, the envelope over the random samples; their paths."""
    plt = pyplot()
    out = Path(out_dir)
    ok = [r for r in rows if r["status"] == STATUS_OK]
    paths: list[Path] = []
    metrics = varying(ok)
    if not ok or not metrics:
        return paths
    for key in spec.swept_keys:
        p = out / f"vs_{_safe(key)}.png"
        save_figure(vs_figure(plt, ok, spec, key, metrics), p, dpi=90)
        paths.append(p)
    if len(spec.grid) == 2:
        paths.append(_heatmap(plt, ok, spec, out))
    if spec.n_random and spec.grid:
        paths.append(_envelope(plt, ok, spec, out))
    return paths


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
    xs, ys = [_text(v) for v in spec.grid[kx]], [_text(v) for v in spec.grid[ky]]
    grid = np.full((len(ys), len(xs)), np.nan)
    for iy, vy in enumerate(ys):
        for ix, vx in enumerate(xs):
            vals = [r["contour_rms_mm"] for r in ok if _text(r[kx]) == vx and _text(r[ky]) == vy]
            if vals:
                grid[iy, ix] = float(np.mean(vals)) * 1e3
    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(xs)), xs, rotation=30)
    ax.set_yticks(range(len(ys)), ys)
    ax.set_xlabel(axis_label(kx))
    ax.set_ylabel(axis_label(ky))
    ax.set_title(fixed_title(spec))
    for iy in range(len(ys)):
        for ix in range(len(xs)):
            if not math.isnan(grid[iy, ix]):
                ax.text(ix, iy, f"{grid[iy, ix]:.2f}", ha="center", va="center", color="w", fontsize=8)
    fig.colorbar(im, label="contour error RMS (um), mean over the samples")
    p = out / "heatmap_contour_rms.png"
    save_figure(fig, p, dpi=90)
    return p


def envelope_figure(plt, ok, spec: SweepSpec):
    """Per grid point over its random samples: median, 95th percentile and worst contour error."""
    points: dict[tuple, list[float]] = {}
    for r in ok:
        points.setdefault(tuple(_text(r[k]) for k in spec.grid), []).append(r["contour_rms_mm"] * 1e3)
    keys = sorted(points, key=lambda k: tuple(_order(v) for v in k))
    stats = np.array([[np.median(points[k]), np.percentile(points[k], 95), np.max(points[k])] for k in keys])
    fig, ax = plt.subplots(figsize=(max(6, 0.5 * len(keys)), 4))
    x = np.arange(len(keys))
    ax.plot(x, stats[:, 0], "o-", label="median")
    ax.plot(x, stats[:, 1], "s-", label="95th percentile")
    ax.plot(x, stats[:, 2], "^-", label="worst case")
    ax.set_xticks(x, [", ".join(k) for k in keys], rotation=30, ha="right")
    ax.set_xlabel(" / ".join(axis_label(k) for k in spec.grid))
    ax.set_ylabel("contour error RMS (um)")
    ax.set_title(f"envelope over {spec.n_random} random samples\n{fixed_title(spec)}", fontsize=10)
    ax.legend()
    ax.grid(True, alpha=0.3)
    return fig


def _envelope(plt, ok, spec: SweepSpec, out: Path) -> Path:
    p = out / "envelope_contour_rms.png"
    save_figure(envelope_figure(plt, ok, spec), p, dpi=90)
    return p
