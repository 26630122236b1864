"""The timing contract between controller, emulator and design, written once (docs/architecture.md explains it).

Cycle k starts when the controller sends SYNC k. On SYNC k every servo node

1. steps its plant with the command u_{k-1} it received during cycle k-1,
2. latches its encoder: position p_k,
3. answers with its feedback frame, which echoes the SYNC counter k.

The controller receives p_k, computes u_k and sends it before SYNC k+1. The identified velocity loop
V(z^-1) maps the command sequence u to the velocity sequence v_k = (p_k - p_{k-1}) / T and already
contains the one-sample delay (its numerator starts at z^-1). Therefore the discrete loop that the
design sees, from u_k to p_k, is exactly

    P(z^-1) = T V(z^-1) / (1 - z^-1)

with no extra delay. ``loop_model`` is that definition; the emulator's plant step
(``emulator.plant``) and everything in ``design`` derive from it, and the integration test
``tests/integration/test_invariant.py`` proves the emulator over a bus reproduces it.
"""

from __future__ import annotations

import numpy as np

from . import poly
from .tf import DiscreteTF

COMMAND_DELAY_SAMPLES = 0   # extra delay between u_k and the plant beyond V's own z^-1 (none)
INTEGRATOR = np.array([1.0, -1.0])   # 1 - z^-1


def velocity_model(num, den, period_s: float) -> DiscreteTF:
    """V(z^-1): velocity command (mm/s) to velocity (mm/s)."""
    return DiscreteTF(np.asarray(num, float), np.asarray(den, float), period_s)


def loop_model(velocity: DiscreteTF) -> DiscreteTF:
    """P(z^-1) = T V(z^-1) / (1 - z^-1): velocity command u_k (mm/s) to encoder position p_k (mm)."""
    num = poly.delay(velocity.num * velocity.dt_s, COMMAND_DELAY_SAMPLES)
    return DiscreteTF(num, poly.mul(velocity.den, INTEGRATOR), velocity.dt_s)


def velocity_from_positions(p_mm: np.ndarray, period_s: float) -> np.ndarray:
    """v_k = (p_k - p_{k-1}) / T with p_{-1} = 0 (the plant starts at rest at the origin)."""
    p = np.asarray(p_mm, dtype=float)
    return np.diff(p, prepend=0.0) / period_s
