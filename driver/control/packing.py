"""The controller's lanes: per-axis laws (``AxisLaw``) packed into the arrays the tick kernel reads.

An ``AxisLaw`` is what one axis of one controller is, as values: the PID gains, the velocity-loop
model V(z), the feedforward F_i and its preview, the observer's Q, D_n, N_n, the command scale, the
D/A and the flags of the cases beyond the paper. ``Lanes(laws, n_axes)`` lays any number of them out
(``driver.control.kernels``' layout: ``lay``, ``coef``, ``state``, ``sig``), controller after
controller of ``n_axes`` lanes each, and resets them. The filters are normalised by a_0 and padded
to one order as ``design.filters.Filter`` does (its objects carry the coefficients here; the kernels
step them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from design.filters import Filter, steady_state
from driver.control import kernels as K
from driver.control.contouring import friction_feedforward_mm_s, path_frame, reference_velocity_mm_s
from driver.control.pid import PidGains
from machine.errors import DesignError
from machine.model import DacSpec, FrictionModel


@dataclass(frozen=True)
class AxisLaw:
    """One lane's laws and parameters (module docstring); units: mm, s, V."""
    name: str
    dt_s: float
    gains: PidGains
    model: Filter                      # V(z), numerator starting with z^-1
    dac: DacSpec
    scale_mm_s_per_v: float
    applied_per_code_mm_s: float       # one D/A code as velocity command
    feedforward: Filter | None = None  # F_i of eq. (4), run on r_{k + preview}
    preview: int = 0
    q: Filter | None = None            # the observer's Q, D_n and N_n (eqs. 17-20)
    dn: Filter | None = None
    nn: Filter | None = None
    hold_velocity: bool = False        # a gap holds the last velocity (FeedbackGap.HOLD_VELOCITY)
    friction_column: int = -1          # the table column of its friction feedforward, or -1
    coupled: bool = False              # the CCC of the controller's first two axes (read from its lane 0)
    ccc_gain_per_s: float = 0.0
    ccc_integral_per_s: float = 0.0
    extended: bool = False             # its controller runs ``kernels.extend`` (CCC or friction feedforward)
    law: bool = False                  # a plug-in's in-loop law (``kernels.tick_with_law``) ...
    law_params: tuple[float, ...] = () # ... its parameters, as its case designed them
    law_state: int = 0                 # ... and the size of its state (zero at reset)

    @property
    def p_only(self) -> bool:
        """Every PID term but the P gain is zero: the short path (same result as the full one)."""
        g = self.gains
        return not any((g.igain, g.dgain, g.bias, g.ff0, g.ff1, g.ff2, g.deadband_mm, g.maxerror_mm,
                        g.maxoutput_mm_s))


def observer_filters(q_num, q_den, nominal_num, nominal_den) -> tuple[Filter, Filter, Filter]:
    """(Q, D_n, N_n) of the disturbance observer of Fig. 3: d_hat = Q (D_n v - N_n eps). N_n must start
    with z^-1, so that N_n eps needs only past eps (no algebraic loop)."""
    if float(nominal_num[0]) != 0.0:
        raise DesignError("DOB nominal numerator must start with z^-1 (num[0] == 0): "
                          "otherwise eps_k would depend on itself")
    return Filter(q_num, q_den), Filter(nominal_den, [1.0]), Filter(nominal_num, [1.0])


_ABSENT = Filter([0.0])                     # a filter a lane does not have: order 0, b_0 = 0 (never stepped)


def _filters(law: AxisLaw) -> list[Filter]:
    """The lane's filters in the order K.FF, K.MODEL, K.Q, K.DN, K.NN."""
    return [_ABSENT if f is None else f for f in (law.feedforward, law.model, law.q, law.dn, law.nn)]


class Lanes:
    """Every lane's arrays (``kernels``' layout), for ``laws`` in controllers of ``n_axes`` lanes."""

    def __init__(self, laws: Sequence[AxisLaw], n_axes: int):
        laws = list(laws)
        if not laws or n_axes < 1 or len(laws) % n_axes:
            raise DesignError(f"lanes: {len(laws)} laws do not make controllers of {n_axes} axes")
        self.laws = laws
        self.n_axes = n_axes
        n_coef = K.N_COEF + max(sum(2 * (f.n + 1) for f in _filters(a)) + len(a.law_params) for a in laws)
        n_state = K.N_STATE + max(sum(f.n for f in _filters(a)) + a.law_state for a in laws)
        lanes = len(laws)
        self.lay = np.zeros((lanes, K.N_LAY), np.int64)
        self.coef = np.zeros((lanes, n_coef))
        self.state = np.zeros((lanes, n_state))
        self.sig = np.zeros((lanes, K.N_SIG))
        for j, law in enumerate(laws):
            self._pack(j, law)
        self.reset(np.zeros(lanes))

    def _pack(self, j: int, law: AxisLaw) -> None:
        lay, c, g = self.lay[j], self.coef[j], law.gains
        lay[K.L_P_ONLY] = law.p_only
        lay[K.L_HOLD_VELOCITY] = law.hold_velocity
        lay[K.L_HAS_FF] = law.feedforward is not None
        lay[K.L_HAS_DOB] = law.q is not None
        lay[K.L_FRICTION_COL] = law.friction_column
        lay[K.L_COUPLED] = law.coupled
        lay[K.L_EXTENDED] = law.extended
        c[K.C_DT] = law.dt_s
        c[K.C_PGAIN:K.C_MAXOUTPUT + 1] = (g.pgain, g.igain, g.dgain, g.bias, g.ff0, g.ff1, g.ff2, g.deadband_mm,
                                          g.maxerror_mm, g.maxoutput_mm_s)
        c[K.C_SCALE] = law.scale_mm_s_per_v
        c[K.C_APPLIED_PER_CODE] = law.applied_per_code_mm_s
        c[K.C_RANGE_V], c[K.C_LSB_V] = law.dac.range_v, law.dac.lsb_v
        c[K.C_MIN_CODE], c[K.C_MAX_CODE] = law.dac.min_code, law.dac.max_code
        c[K.C_CCC_GAIN], c[K.C_CCC_INTEGRAL] = law.ccc_gain_per_s, law.ccc_integral_per_s
        ob, oz = K.N_COEF, K.N_STATE
        for f, filt in enumerate(_filters(law)):
            n = filt.n
            lay[K.L_N + f], lay[K.L_FIR + f], lay[K.L_B + f], lay[K.L_Z + f] = n, not any(filt.a[1:]), ob, oz
            c[ob:ob + n + 1] = filt.b
            c[ob + n + 1:ob + 2 * n + 2] = filt.a
            ob += 2 * n + 2
            oz += n
        lay[K.L_LAW], lay[K.L_LAW_P], lay[K.L_LAW_NP], lay[K.L_LAW_S], lay[K.L_LAW_NS] = (
            law.law, ob, len(law.law_params), oz, law.law_state)
        c[ob:ob + len(law.law_params)] = law.law_params

    @property
    def lanes(self) -> int:
        """How many lanes (axes x members) the packing holds."""
        return len(self.laws)

    def reset(self, positions_mm) -> None:
        """Every lane at rest at its position: the loop's memory cleared, the feedforward in its steady
        state there (F_i(1) = 1: its output is the position), the PID's previous command the position.
        The D/A clamp count (S_CLAMPED) is kept."""
        for j, p in enumerate(positions_mm):
            self.reset_lane(j, float(p))

    def reset_lane(self, j: int, position_mm: float) -> None:
        """Start lane ``j`` afresh at ``position_mm``: its state zeroed, its filters at rest there."""
        state, sig = self.state[j], self.sig[j]
        clamped = state[K.S_CLAMPED]
        state[:] = 0.0
        state[K.S_CLAMPED] = clamped
        state[K.S_P_PREV] = state[K.S_P_PRED] = state[K.S_PREV_CMD] = position_mm
        ff = self.laws[j].feedforward
        if ff is not None and position_mm:
            oz = self.lay[j, K.L_Z + K.FF]
            state[oz:oz + ff.n] = steady_state(ff, position_mm)
        sig[:] = 0.0
        sig[K.G_REFERENCE] = sig[K.G_SHAPED] = sig[K.G_POSITION] = position_mm


def trajectory_table(ref_mm: np.ndarray, dt_s: float, coupled: bool,
                     friction: Sequence[tuple[int, int, int, FrictionModel]] = ()) -> np.ndarray:
    """The tick kernel's table for a reference (ticks, axes), computed before a run: the CCC's path frame
    of its first two axes when ``coupled``, and for each (column, axis, lead ticks, model) in
    ``friction`` the model's friction feedforward at the axis's reference velocity ``lead`` ticks
    ahead (``driver.control.contouring``); a one-row table without either."""
    ref_mm = np.asarray(ref_mm, float)
    if not coupled and not friction:
        return K.empty_table()
    table = np.zeros((max(ref_mm.shape[0], 1), max([K.N_FRAME] + [col + 1 for col, *_ in friction])))
    if coupled:
        t, n, kappa = path_frame(ref_mm, dt_s)
        table[:, K.T_TX], table[:, K.T_TY], table[:, K.T_NX], table[:, K.T_NY] = t[:, 0], t[:, 1], n[:, 0], n[:, 1]
        table[:, K.T_KAPPA] = kappa
    for col, axis, lead, model in friction:
        v = reference_velocity_mm_s(ref_mm[:, axis:axis + 1], dt_s, lead)[:, 0]
        table[:, col] = friction_feedforward_mm_s(v, model)
    return table
