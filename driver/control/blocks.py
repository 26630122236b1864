"""Runtime control blocks of the paper, evaluated sample by sample without allocation.

* ``Feedforward``: F_i of eq. (4): the non-causal numerator is run on the trajectory sample
  ``preview`` steps ahead, through the causal denominator B_i^pa.
* ``DisturbanceObserver``: Fig. 3: d_hat = Q (D_n v - N_n eps), eps = u - d_hat, with the
  nominal plant N_n / D_n the identified velocity loop. N_n starts with z^-1, so N_n eps needs only
  past eps and there is no algebraic loop.
"""

from __future__ import annotations

from design.filters import Filter
from machine.errors import DesignError


class Feedforward:
    __slots__ = ("filter", "preview", "output")

    def __init__(self, num, den, preview: int):
        self.filter = Filter(num, den)
        self.preview = int(preview)
        self.output = 0.0

    def reset(self, reference_mm: float) -> None:
        """Steady state for a reference held at ``reference_mm`` (F(1) = 1: output equals it)."""
        self.filter.reset(reference_mm)
        self.output = reference_mm

    def step(self, reference_ahead_mm: float) -> float:
        """Shaped reference r^s_k from r_{k + preview} (eq. 4)."""
        y = self.filter.step(reference_ahead_mm)
        self.output = y
        return y


class DisturbanceObserver:
    __slots__ = ("q", "dn", "nn", "estimate")

    def __init__(self, q_num, q_den, nominal_num, nominal_den):
        if float(nominal_num[0]) != 0.0:
            raise DesignError("DOB nominal numerator must start with z^-1 (num[0] == 0): "
                              "otherwise eps_k would depend on itself")
        self.q = Filter(q_num, q_den)
        self.dn = Filter(nominal_den, [1.0])       # D_n v
        self.nn = Filter(nominal_num, [1.0])       # N_n eps (depends on past eps only)
        self.estimate = 0.0

    def reset(self) -> None:
        for f in (self.q, self.dn, self.nn):
            f.reset()
        self.estimate = 0.0

    def estimate_disturbance(self, velocity_mm_s: float) -> float:
        """d_hat_k from the measured velocity v_k and past applied commands."""
        nn_eps = self.nn.z[0] if self.nn.n else 0.0    # N_n eps_k with eps_k not yet known (b0 = 0)
        d = self.q.step(self.dn.step(velocity_mm_s) - nn_eps)
        self.estimate = d
        return d

    def commit(self, applied_mm_s: float) -> None:
        """Record eps_k as actually applied (after D/A quantization and saturation)."""
        self.nn.step(applied_mm_s)
