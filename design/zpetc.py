"""The matched zero-phase-error tracking feedforward, eqs. (1)-(4) and (14).

Each closed position loop is T_i = z^-d_i B_i^pa B_i^pu / A_i^p (eq. 1; d_i = 1 in the paper). The
feedforward

    F_i = DPF * z^d_i A_i^p / B_i^pa * prod_{j != i} B_j^pu                         (4)

cancels the stable part of axis i and adds the unacceptable zeros of every other axis, so that

    R_i = F_i T_i = DPF * prod_j B_j^pu = DPF * B_u                                 (3), (14)

is the same zero-phase R for every axis: matched responses, hence no contour error from mismatched
dynamics. F_i is delivered as a non-causal numerator (coefficients from z^preview downwards) and a
causal denominator B_i^pa (monic), ready for sample-by-sample use with ``preview`` samples of
trajectory look-ahead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import poly
from .dpf import OptimalDpf, design_dpf
from .tf import DiscreteTF
from .zeros import ZeroSplit, split_zeros


@dataclass(frozen=True, eq=False)
class AxisFeedforward:
    """The matched ZPETC feedforward F_i of one axis (eq. 4): its zero split, its Laurent numerator and
    the preview it needs.
    """
    name: str
    split: ZeroSplit            # of T_i's numerator
    num: np.ndarray             # Laurent numerator of F_i, from z^preview downwards
    den: np.ndarray             # B_i^pa, monic, ascending z^-1
    preview: int                # samples of look-ahead F_i needs

    def tf(self, dt_s: float) -> DiscreteTF:
        """F_i as a ``DiscreteTF`` sampled every ``dt_s``, with its preview as lead."""
        return DiscreteTF(self.num, self.den, dt_s, self.preview)


@dataclass(frozen=True, eq=False)
class MatchedFeedforward:
    """Case C's matched feedforward of every axis with the shared optimal DPF and R, the resulting
    reference-to-output response (eq. 14).
    """
    dpf: OptimalDpf
    bu: np.ndarray              # prod_j B_j^pu, unit DC gain
    r_coeffs: np.ndarray        # R of eq. (14), Laurent from z^r_lead downwards (symmetric)
    r_lead: int
    axes: tuple[AxisFeedforward, ...]

    def r_tf(self, dt_s: float) -> DiscreteTF:
        """R of eq. (14) as a ``DiscreteTF`` sampled every ``dt_s``."""
        return DiscreteTF(self.r_coeffs, np.array([1.0]), dt_s, self.r_lead)


def design_feedforward(names: list[str], closed_loops: list[DiscreteTF], dpf_order: int,
                       band_hz: tuple[float, float], zero_radius: float) -> MatchedFeedforward:
    """The matched ZPETC feedforward (eqs. 1-14) for the closed loops ``closed_loops`` of the axes
    ``names``: their zeros at or beyond ``zero_radius`` compensated by one optimal DPF of
    ``dpf_order`` over ``band_hz``.
    """
    dt = closed_loops[0].dt_s
    splits = [split_zeros(t.num, zero_radius) for t in closed_loops]
    bu = poly.mul(*[s.unacceptable for s in splits])
    dpf = design_dpf(bu, dpf_order, band_hz, dt)
    axes = []
    for i, (name, t, s) in enumerate(zip(names, closed_loops, splits)):
        others = poly.mul(*[sj.unacceptable for j, sj in enumerate(splits) if j != i])
        num, lead = poly.laurent_mul(dpf.coeffs, dpf.lead, poly.mul(t.den, others), s.delay)   # eq. (4)
        axes.append(AxisFeedforward(name=name, split=s, num=num / s.gain, den=s.acceptable.copy(),
                                    preview=lead))
    r, r_lead = poly.laurent_mul(dpf.coeffs, dpf.lead, bu, 0)                                  # eq. (14)
    return MatchedFeedforward(dpf=dpf, bu=bu, r_coeffs=r, r_lead=r_lead, axes=tuple(axes))
