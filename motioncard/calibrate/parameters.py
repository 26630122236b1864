"""The unknowns of the twin: per axis, friction, command offset, plant mismatch and encoder noise;
shared, the encoder resolution and the friction's pre-sliding slope. Each with bounds and the reason
for them, which the calibrated machine file repeats next to the value.

A candidate is a vector in the order of ``PARAMETERS``; ``overrides`` turns it into dotted machine-file
fields (``machine.overrides``), so every candidate is validated by the one validator of the machine
file. Friction levels are equivalent velocity commands at the servo pack's input (mm/s), as
``emulator.plant`` models them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from machine.errors import MotionCardError

# encoder resolutions (counts per mm) of the rotary encoders and ball-screw leads a mill of this class
# has: 2500/2000/1000/500-line encoders with x4 decoding on 5 or 10 mm leads
RESOLUTIONS_COUNTS_PER_MM = (2000.0, 1600.0, 1000.0, 800.0, 500.0, 400.0, 200.0)


@dataclass(frozen=True)
class Parameter:
    """One unknown the calibration fits: a machine-file field with its bounds, unit and the reason for
    them.
    """
    name: str                 # the dotted field, with "{axis}" for a per-axis one
    lo: float
    hi: float
    unit: str
    reason: str
    integer: bool = False     # an index into RESOLUTIONS_COUNTS_PER_MM


PER_AXIS = (
    Parameter("axes.{axis}.emulator.coulomb_friction_mm_s", 0.0, 4.0, "mm/s",
              "Coulomb friction of slideway and screw seen through the velocity loop: up to 4 mm/s of command "
              "(1.6 % of the 250 mm/s command range)"),
    Parameter("static_to_coulomb", 1.0, 2.5, "",
              "static / Coulomb friction ratio; 1 to 2.5 covers greased slideways and ball screws"),
    Parameter("axes.{axis}.emulator.stribeck_velocity_mm_s", 0.5, 20.0, "mm/s",
              "Stribeck velocity of lubricated slideways: 0.5 to 20 mm/s"),
    Parameter("axes.{axis}.emulator.velocity_command_offset_v", -0.2, 0.2, "V",
              "analog offset of D/A output plus servo-pack input: at most 200 mV on an untrimmed analog interface"),
    Parameter("axes.{axis}.emulator.mismatch_gain", 0.85, 1.15, "",
              "real / identified velocity-loop gain: +-15 % (load, temperature, identification error)"),
    Parameter("axes.{axis}.emulator.mismatch_pole_factor", 0.98, 1.02, "",
              "real / identified pole radii: +-2 % (the poles sit near radius 0.9; more moves the loop's "
              "bandwidth by a factor)"),
    Parameter("axes.{axis}.emulator.encoder_noise_mm", 0.0, 0.003, "mm",
              "position noise before quantization (electrical noise, decoder jitter, vibration): up to 3 um"),
)
SHARED = (
    Parameter("encoder_resolution", 0, len(RESOLUTIONS_COUNTS_PER_MM) - 1, "index",
              "both axes' encoders, one of " + ", ".join(f"{r:g}" for r in RESOLUTIONS_COUNTS_PER_MM)
              + " counts/mm (2500- to 500-line encoders, x4, 5 or 10 mm lead)", integer=True),
    Parameter("friction_slope", 0.5, 3.5, "(mm/s)/(mm/s)",
              "how steeply friction reverses: Fs / v_eps; the emulator refuses above 4 (the friction loop "
              "chatters), below 0.5 the pre-sliding band is wider than real slideways show"),
)


def parameters(axes: Sequence[str]) -> list[tuple[str, Parameter]]:
    """(axis or "", parameter) in vector order."""
    return [(ax, p) for ax in axes for p in PER_AXIS] + [("", p) for p in SHARED]


def vector_name(axis: str, p: Parameter) -> str:
    """The machine-file field of parameter ``p`` for ``axis``."""
    return p.name.format(axis=axis) if "{axis}" in p.name else (f"axes.{axis}.{p.name}" if axis else p.name)


def bounds(axes: Sequence[str]) -> list[tuple[float, float]]:
    """The bounds of every parameter of ``axes``, in the parameter vector's order."""
    return [(p.lo, p.hi) for _, p in parameters(axes)]


def integrality(axes: Sequence[str]) -> np.ndarray:
    """Which entries of the parameter vector of ``axes`` are integers (indices into the encoder
    resolutions).
    """
    return np.array([p.integer for _, p in parameters(axes)])


def overrides(axes: Sequence[str], x: Sequence[float]) -> dict[str, Any]:
    """The machine-file fields of candidate ``x``, each to 6 significant digits."""
    params = parameters(axes)
    if len(x) != len(params):
        raise MotionCardError(f"calibration vector has {len(x)} values, the parameters are {len(params)}")
    named = {vector_name(ax, p): float(v) for (ax, p), v in zip(params, x)}
    for (ax, p), v in zip(params, x):
        if not (p.lo <= v <= p.hi) or math.isnan(v):
            raise MotionCardError(f"{vector_name(ax, p)} = {float(v)!r}: outside its bounds [{p.lo:g}, {p.hi:g}]")
    slope = named["friction_slope"]
    resolution = RESOLUTIONS_COUNTS_PER_MM[int(round(named["encoder_resolution"]))]
    out: dict[str, Any] = {}
    for ax in axes:
        fc = named[f"axes.{ax}.emulator.coulomb_friction_mm_s"]
        fs = fc * named[f"axes.{ax}.static_to_coulomb"]
        for key in ("coulomb_friction_mm_s", "stribeck_velocity_mm_s", "velocity_command_offset_v", "mismatch_gain",
                    "mismatch_pole_factor", "encoder_noise_mm"):
            out[f"axes.{ax}.emulator.{key}"] = named[f"axes.{ax}.emulator.{key}"]
        out[f"axes.{ax}.emulator.static_friction_mm_s"] = fs
        out[f"axes.{ax}.emulator.viscous_friction"] = 0.0
        out[f"axes.{ax}.emulator.stiction"] = False
        # the regularised sign's band: Fs / slope, and never narrower than the emulator accepts
        out[f"axes.{ax}.emulator.friction_smoothing_mm_s"] = max(fs / slope, 0.05)
        out[f"axes.{ax}.encoder.counts_per_mm"] = resolution
    # to the digits the machine file is written with, so the file gives exactly what the fit saw
    return {k: significant(v) if isinstance(v, float) else v for k, v in out.items()}


def significant(v: float, digits: int = 6) -> float:
    """``v`` rounded to ``digits`` significant digits (as the twin's file writes it)."""
    return float(f"{v:.{digits}g}")
