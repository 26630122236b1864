"""Case ZPETC: the paper's case B (position control and disturbance observer) with Tomizuka's
original zero-phase-error tracking controller in front of each axis, designed for that axis alone.

Tomizuka (1987), for a closed loop T(z^-1) = z^-d B^a(z^-1) B^u(z^-1) / A(z^-1) whose zeros B^u
cannot be cancelled:

    F(z) = z^d A(z^-1) B^u(z) / (B^a(z^-1) B^u(1)^2)

so that F T = B^u(z) B^u(z^-1) / B^u(1)^2: zero phase and unit DC gain on every axis. Unlike the
paper's matched ZPETC (its eqs. 3-4, case C) each axis keeps its own B^u, so the axes' responses
differ (their contours are not matched), and there is no optimal pre-filter (eqs. 5-13). The paper
compares against exactly this.

The design reads the design document motioncard wrote: each axis's closed loop (``closed_loop``)
and the zero radius of the settings (``zero_radius``), and splits the zeros with motioncard's own
``design.zeros.split_zeros``.
"""

from __future__ import annotations

import numpy as np

from design.zeros import split_zeros
from driver.control.cases import ControlCase


def tomizuka_feedforward(closed_num, closed_den, zero_radius: float) -> dict:
    """F of one axis as the design document writes a feedforward: ``num`` from z^preview downwards,
    ``den`` = B^a (monic, causal), ``preview``."""
    s = split_zeros(np.asarray(closed_num, float), zero_radius)
    bu = s.unacceptable                         # ascending in z^-1, B^u(1) = 1
    m = bu.size - 1
    num = np.convolve(bu[::-1], np.asarray(closed_den, float)) / (s.gain * float(np.sum(bu)) ** 2)
    return {"num": num.tolist(), "den": s.acceptable.tolist(), "preview": m + s.delay}


def design(machine, design_doc: dict) -> dict:
    """Every axis's feedforward (motioncard.cases design: {axis: {"feedforward": ...}})."""
    radius = float(design_doc["settings"]["zero_radius"])
    return {a.name: {"feedforward": tomizuka_feedforward(design_doc["axes"][a.name]["closed_loop"]["num"],
                                                         design_doc["axes"][a.name]["closed_loop"]["den"], radius)}
            for a in machine.axes}


CASE = ControlCase("ZPETC", "B + Tomizuka's ZPETC per axis (1987): zero phase, unmatched, no DPF",
                   observer=True, feedforward=True, design=design)
