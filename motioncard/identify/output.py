"""What ``motioncard identify`` leaves: the machine file with the identified models, a report, plots.

The machine file is the input file's text with, per identified axis, ``velocity_num`` and
``velocity_den`` replaced (end-of-line comments carry the fit and the friction and offset estimates)
and the emulator's ``mismatch_gain`` / ``mismatch_pole_factor`` set to 1: the identified model now
is the plant, so an emulation of the new file must not apply the old mismatch on top of it (the old
values stay in a comment). The text is validated as any machine file before it is written, and it
is not written at all when an axis's model is unstable or fits its held-out leg worse than
``min_fit_percent``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal

from design.plots import pyplot, save_figure
from machine.errors import MotionCardError
from machine.model import parse_machine
from machine.toml_edit import edited_text
from motioncard.identify.defaults import DEFAULT_MAX_FRF_DEVIATION, DEFAULT_MIN_FIT_PERCENT
from motioncard.identify.estimate import AxisIdentification, Identification, axis_summary


def _g(x: float) -> float:
    return float(f"{x:.10g}")


def problems(ident: Identification, min_fit_percent: float = DEFAULT_MIN_FIT_PERCENT,
             max_frf_deviation: float = DEFAULT_MAX_FRF_DEVIATION) -> list[str]:
    """Why the models must not be written: unstable, not converged, a poor fit of the held-out leg,
    or a frequency response that departs from the measured one where the coherence is high."""
    out = []
    for a in ident.axes:
        out += [f"axis {a.axis}: {p}" for p in a.fit.problems]
        if not a.fit.validation_fit_percent >= min_fit_percent:
            out.append(f"axis {a.axis}: fits its held-out leg {a.fit.validation_fit_percent:.1f} % "
                       f"< {min_fit_percent:g} % (orders too low, or the axis is not linear there)")
        dev, bins = a.frf_deviation
        if not dev <= max_frf_deviation:
            out.append(f"axis {a.axis}: its frequency response departs from the measured one by a median "
                       f"{100 * dev:.1f} % over {bins} bins of coherence >= 0.97 (limit {100 * max_frf_deviation:g} %): "
                       "try other --orders")
    return out


def identified_machine_text(ident: Identification) -> str:
    """The machine file with ``ident``'s identified models in place of the old ones, every other line
    kept and the changes commented.
    """
    m = ident.machine
    values: dict[str, Any] = {}
    comments: dict[str, str] = {}
    for a in ident.axes:
        f = a.fit
        spec = m.axis(a.axis)
        base = f"axes.{a.axis}"
        values[f"{base}.velocity_num"] = [_g(v) for v in f.num]
        values[f"{base}.velocity_den"] = [_g(v) for v in f.den]
        comments[f"{base}.velocity_num"] = (f"identified (motioncard identify, {Path(ident.log_path).name}): "
                                            f"validation fit {f.validation_fit_percent:.1f} %, DC gain {f.dc_gain:.5g}")
        comments[f"{base}.velocity_den"] = (f"estimated too: Coulomb friction {f.coulomb_mm_s:.3g} mm/s, command "
                                            f"offset {f.offset_mm_s / spec.velocity_scale_mm_s_per_v:.4g} V")
        em = spec.emulation
        for key, old in (("mismatch_gain", em.mismatch_gain), ("mismatch_pole_factor", em.mismatch_pole_factor)):
            if old != 1.0:
                values[f"{base}.emulator.{key}"] = 1.0
                comments[f"{base}.emulator.{key}"] = f"identify: the identified model is the plant (was {old:g})"
    text = edited_text(m.text, values, m.source, comments)
    parse_machine(text, source="the identified machine file")     # the one validator, before anything is written
    return text


def write_machine_file(ident: Identification, path: str | Path, min_fit_percent: float = DEFAULT_MIN_FIT_PERCENT,
                       max_frf_deviation: float = DEFAULT_MAX_FRF_DEVIATION) -> Path:
    """Write ``identified_machine_text`` to ``path`` atomically; refused when a fit is below
    ``min_fit_percent`` or deviates from the frequency response by more than ``max_frf_deviation``.
    """
    found = problems(ident, min_fit_percent, max_frf_deviation)
    if found:
        raise MotionCardError(f"identify: not writing {path}: " + "; ".join(found))
    text = identified_machine_text(ident)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    except OSError as exc:
        raise MotionCardError(f"{path}: cannot write: {exc.strerror or exc}") from None
    return path


def report(ident: Identification) -> dict[str, Any]:
    """``ident`` as the JSON report's figures."""
    return {"log": ident.log_path, "truth_known": ident.truth_known, "axes": [axis_summary(a) for a in ident.axes]}


def report_text(ident: Identification) -> str:
    """``ident`` in words, as ``motioncard identify`` prints it."""
    lines = [f"identification from {ident.log_path}"]
    for a in ident.axes:
        s = axis_summary(a)
        f = a.fit
        lines.append(f"axis {a.axis}: V(z) = ({', '.join(f'{v:.6g}' for v in f.num)}) / "
                     f"({', '.join(f'{v:.6g}' for v in f.den)})")
        std = ", ".join(f"{v:.2g}" for v in f.num_std + f.den_std)
        lines.append(f"  std of b, a: {std};  DC gain {f.dc_gain:.5g};  |poles| "
                     f"{', '.join(f'{p:.4f}' for p in s['poles_abs'])}")
        lines.append(f"  fit {f.fit_percent:.1f} % (estimation, {f.samples} samples), {f.validation_fit_percent:.1f} % "
                     f"(held-out leg {a.held_out_leg});  Coulomb friction {f.coulomb_mm_s:.4g} mm/s, command offset "
                     f"{f.offset_mm_s:.4g} mm/s")
        lines.append(f"  against the Welch estimate: median deviation {100 * a.frf_deviation[0]:.2f} % over "
                     f"{a.frf_deviation[1]} bins of coherence >= 0.97")
        lines.append(f"  experiment: largest following error {a.following_error_max_mm:.3f} mm, farthest "
                     f"{a.travel_max_mm:.1f} mm from the start, D/A saturated {100 * a.dac_saturated_share:.2f} % of ticks")
        t = s.get("truth")
        if t:
            lines.append(f"  against the emulated plant, {t['band_hz'][0]:g}-{t['band_hz'][1]:g} Hz: magnitude within "
                         f"{100 * t['magnitude_error_max']:.3f} %, phase within {t['phase_error_max_deg']:.3f} deg, "
                         f"DC gain {100 * t['dc_gain_error']:+.4f} %;  friction {t['coulomb_friction_mm_s']:g}, "
                         f"offset {t['command_offset_mm_s']:g} mm/s")
        for p in f.problems:
            lines.append(f"  problem: {p}")
    return "\n".join(lines) + "\n"


def write_report(ident: Identification, path: str | Path) -> Path:
    """Write ``report(ident)`` as JSON to ``path``."""
    path = Path(path)
    path.write_text(json.dumps(report(ident), indent=2, default=float) + "\n", encoding="utf-8")
    return path


def bode_plots(ident: Identification, out_dir: str | Path) -> list[Path]:
    """One PNG per axis: magnitude and phase of the parametric model over the Welch estimate, the
    emulated plant when known, and the coherence."""
    plt = pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for a in ident.axes:
        paths.append(_bode(plt, a, out_dir / f"identify-{a.axis}-bode.png"))
    return paths


def _bode(plt, a: AxisIdentification, path: Path) -> Path:
    T = a.frf_period_s
    nyq = 0.5 / T
    f = np.logspace(-1, math.log10(0.98 * nyq), 500)
    w = 2 * np.pi * f * T
    fig, (ax_m, ax_p, ax_c) = plt.subplots(3, 1, figsize=(7.5, 8), sharex=True,
                                           gridspec_kw={"height_ratios": [3, 3, 1.4]})
    sel = a.frf.freq_hz > 0
    fr, h = a.frf.freq_hz[sel], a.frf.response[sel]
    ax_m.semilogx(fr, 20 * np.log10(np.abs(h)), ".", ms=2.5, color="0.55", label="Welch estimate (H1)")
    ax_p.semilogx(fr, np.degrees(np.unwrap(np.angle(h))), ".", ms=2.5, color="0.55")
    curves = [("identified V(z)", a.fit.num, a.fit.den, "C0", "-"), ("file's nominal V", *a.nominal, "C2", ":")]
    if a.truth is not None:
        curves.append(("emulated plant (truth)", *a.truth, "C3", "--"))
    for label, num, den, color, style in curves:
        _, hm = signal.freqz(num, den, worN=w)
        ax_m.semilogx(f, 20 * np.log10(np.abs(hm)), style, color=color, label=label)
        ax_p.semilogx(f, np.degrees(np.unwrap(np.angle(hm))), style, color=color)
    ax_c.semilogx(fr, a.frf.coherence[sel], color="0.3")
    ax_m.set_ylabel("magnitude (dB)")
    ax_p.set_ylabel("phase (deg)")
    ax_c.set_ylabel("coherence")
    ax_c.set_ylim(0, 1.05)
    ax_c.set_xlabel("frequency (Hz)")
    ax_m.set_title(f"axis {a.axis}: velocity loop, command -> velocity "
                   f"(validation fit {a.fit.validation_fit_percent:.1f} %)")
    ax_m.legend(fontsize=8)
    for ax in (ax_m, ax_p, ax_c):
        ax.grid(True, which="both", alpha=0.3)
    return save_figure(fig, path)
