"""The calibrated machine file: the base file's text with the fitted values written in, each with its
bounds and the reason for them, the base's stale notes on its assumed emulator values removed, and a
header that says how the file was made and what it reproduces.

Values are written to 6 significant digits, the digits the fit evaluated (``parameters.overrides``),
and the header's figures to 5: the fit is deterministic and its figures do not depend on the CPU, so
a second ``motioncard calibrate``, on this machine or another, writes the same file (byte for byte
from fresh clones under the OpenBLAS kernels Haswell and Prescott)."""

from __future__ import annotations

import re
from typing import Sequence

import numpy as np

from machine.model import Machine, parse_machine
from machine.toml_edit import edited_text
from motioncard.calibrate import parameters as par
from motioncard.calibrate.table import CELLS, PAPER_MM, cell_label

_HEADER = re.compile(r"^[ \t]*\[([^\]]+)\]")


def _without_emulator_notes(text: str) -> str:
    """The base text without the comment-only lines inside ``[axes.<name>.emulator]`` tables: they explain
    the base's assumed values, which the twin replaces."""
    out, inside = [], False
    for line in text.splitlines(keepends=True):
        m = _HEADER.match(line)
        if m:
            inside = m.group(1).strip().startswith("axes.") and m.group(1).strip().endswith(".emulator")
        elif inside and line.lstrip().startswith("#"):
            continue
        out.append(line)
    return "".join(out)


# The settings of the cases beyond the paper (CCC, CFF, CCF) on the twin, chosen by a sweep of case CCF
# over K_c in {10, 20, 40} 1/s, K_i in {20, 40} 1/s and a friction lead of 0 or 1 tick, 30 plants of the
# twin +-10 % each (the spec of bench/studies/contouring_sweep.py): the largest gain that keeps case C's delay
# margin (4 samples) and all but 2.2 % of its upper gain margin (the margins are the design's, not the
# twin's). On the twin as calibrated now, the worst contour RMS at 5000 mm/min falls from 2.58 um (K_c 10,
# K_i 20) to 1.87 um; a lead of one tick is worse at 5000 mm/min in every pair (at 600, within 0.3 %).
CONTOURING = {"design.contouring.ccc_gain_per_s": 20.0, "design.contouring.ccc_integral_per_s": 40.0,
              "design.contouring.friction_lead_ticks": 0}
CONTOURING_NOTE = "(chosen by bench/studies/contouring_sweep.py on the twin; cases CCC, CFF, CCF)"
# Case CCFT's observer low-pass and pre-filter, chosen by bench/studies/tuning_sweep.py on the twin: DOB cutoff
# {20 .. 120} Hz x order {1, 2, 3, 5} x DPF band {0-100, 0-150, 0-250} Hz, 30 plants of the twin +-10 % each at
# both feeds; the best geometric mean of worst / target over the feeds among the settings that keep case C's
# delay and upper gain margins. Worst contour RMS 1.61 / 1.48 um (5000 / 600 mm/min) against 1.87 / 1.53
# with the paper's low-pass (order 5, 79.6 Hz); delay margin 4 samples (case C's) and upper gain margin
# 3.58 against case C's 1.85. A flat top: first-order low-passes from 40 to 79.6 Hz with any band are
# within 1 % of it (the choice before the twin's recalibration, 40 Hz and 0-150 Hz, is 0.9 % behind).
TUNED = {"design.tuned.lpf_order": 1, "design.tuned.lpf_cutoff_hz": 50.0, "design.tuned.dpf_order": 10,
         "design.tuned.dpf_band_hz": [0.0, 100.0]}
TUNED_NOTE = "(chosen by bench/studies/tuning_sweep.py on the twin; case CCFT)"


def friction_model(overrides: dict, axis: str) -> dict[str, float]:
    """The friction the controller compensates in the friction-feedforward cases: the calibrated one."""
    e = f"axes.{axis}.emulator."
    m = f"axes.{axis}.friction_model."
    return {m + "coulomb_mm_s": overrides[e + "coulomb_friction_mm_s"], m + "static_mm_s": overrides[e + "static_friction_mm_s"],
            m + "stribeck_mm_s": overrides[e + "stribeck_velocity_mm_s"],
            m + "smoothing_mm_s": overrides[e + "friction_smoothing_mm_s"]}


def twin_text(base: Machine, x: Sequence[float], cells_mm: np.ndarray, name: str, command: str,
              cost: float) -> str:
    """The twin's machine file: ``base`` with the fitted vector ``x`` and a header with its
    ``cells_mm`` beside the paper's, the ``cost`` and the ``command`` that wrote it, named ``name``.
    """
    axes = [a.name for a in base.axes]
    fitted = par.overrides(axes, x)
    for a in axes:
        fitted.update(friction_model(fitted, a))
    fitted.update(CONTOURING)
    fitted.update(TUNED)
    values = {k: (par.significant(v) if isinstance(v, float) else v) for k, v in fitted.items()}
    comments: dict[str, str] = {k: CONTOURING_NOTE for k in CONTOURING}
    comments.update({k: TUNED_NOTE for k in TUNED})
    for a in axes:
        comments[f"axes.{a}.friction_model.coulomb_mm_s"] = ("(calibrated) the friction feedforward's model: the "
                                                             "emulator's calibrated friction")
    for (ax, p), v in zip(par.parameters(axes), x):
        target = par.vector_name(ax, p)
        if p.name == "static_to_coulomb":
            target = f"axes.{ax}.emulator.static_friction_mm_s"
            note = f"(calibrated) {v:.4g} x Coulomb; ratio bounds [{p.lo:g}, {p.hi:g}]: {p.reason}"
        elif p.name == "encoder_resolution":
            for a in axes:
                comments[f"axes.{a}.encoder.counts_per_mm"] = f"(calibrated) {p.reason}"
            continue
        elif p.name == "friction_slope":
            for a in axes:
                comments[f"axes.{a}.emulator.friction_smoothing_mm_s"] = (
                    f"(calibrated) Fs / {v:.4g}; slope bounds [{p.lo:g}, {p.hi:g}]: {p.reason}")
            continue
        else:
            note = f"(calibrated) bounds [{p.lo:g}, {p.hi:g}] {p.unit}: {p.reason}"
        comments[target] = note
    for a in axes:
        comments.setdefault(f"axes.{a}.emulator.viscous_friction", "(fixed) the Stribeck curve carries the level")
    text = _without_emulator_notes(base.text)
    text = edited_text(text, {"name": name, **values}, base.source, comments)
    rows = "\n".join(f"#   {cell_label(c):<20s} {v:9.5g} {p:9.4f} {v / p:6.2f}" for c, v, p in zip(CELLS, cells_mm, PAPER_MM))
    header = (f"# {name}: the digital twin of the paper's mill, calibrated by `{command}`\n"
              "# (motioncard/calibrate/): the emulator's unknowns (per axis friction, Stribeck velocity, command\n"
              "# offset, plant mismatch, encoder noise; the encoder resolution and the friction's slope) fitted by\n"
              "# differential evolution and a compass search over lockstep simulations so that Table I matches\n"
              "# the paper's 12 figures. The identified models and the design settings are the paper's machine\n"
              "# (dyna1007.toml); each fitted value carries its bounds and their reason. Added for the cases\n"
              "# beyond the paper: [design.contouring], [design.tuned] and each axis's [friction_model] (the\n"
              "# calibrated friction).\n"
              f"# Fit cost (motioncard/calibrate/fit.py): {cost:.4g}. Lockstep Table I, RMS errors in mm, as any\n"
              "# CPU recomputes them (bench/studies/cpu_spread.py: last-bit changes in BLAS/LAPACK results or in numpy's\n"
              "# sin, cos, exp, ... move no cell by more than 2e-13):\n"
              f"#   {'cell':<20s} {'twin':>9s} {'paper':>9s} {'ratio':>6s}\n{rows}\n#\n")
    text = header + text
    parse_machine(text, f"<{name}>")                  # the file must load as it is written
    return text
