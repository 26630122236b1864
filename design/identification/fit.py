"""Parametric velocity-loop model from identification data: ARX, then output error.

The model has the timing contract's leading z^-1 (docs/architecture.md, design/timing.py): the
command u_k the controller writes at tick k acts from SYNC k+1 on, so

    V(z) = (b_1 z^-1 + ... + b_nb z^-nb) / (1 + a_1 z^-1 + ... + a_na z^-na),

the structure of the paper's identified V_x, V_y (Section IV: nb = na = 3). On every cruise segment
the axis moves one way, so friction and the analog command offset act as one constant c_+ or c_-
at the loop input (mm/s of command): v = V (u + c_dir). Estimated with the model: the command offset
is (c_+ + c_-) / 2 and the Coulomb friction (c_- - c_+) / 2.

1. ARX, linear least squares on A v = B u + B(1) c_dir: consistent only without noise, the start.
2. Output error: ``scipy.optimize.least_squares`` of the simulated response against the measured
   velocity, every segment simulated from the measured samples before it (``lfiltic``), the first
   ``TRANSIENT_SAMPLES`` of each left out of the residual. Parameter standard deviations from the
   Jacobian at the optimum, s^2 (J^T J)^-1 (white residuals assumed; the velocity from differenced
   positions has coloured quantisation noise, so take them as indicative).
3. Validation: the same simulation on held-out segments, NRMSE fit 100 (1 - |v - v^| / |v - mean v|) %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy import optimize, signal

from machine.errors import MotionCardError

TRANSIENT_SAMPLES = 20
MAX_ORDER = 12


@dataclass(frozen=True)
class Segment:
    """One cruise segment: command u (mm/s) and measured velocity v (mm/s) over the same ticks, the
    first ``history`` of which only start the simulation; ``direction`` +1 / -1."""
    u: np.ndarray
    v: np.ndarray
    direction: int
    history: int


@dataclass
class VelocityLoopFit:
    """An identified velocity loop V(z^-1) = num/den with its standard deviations, the input constants
    (Coulomb friction and offset), the ARX start and how well it fits.
    """
    num: list[float]                 # [0, b_1, ..., b_nb], ascending powers of z^-1
    den: list[float]                 # [1, a_1, ..., a_na]
    num_std: list[float]             # standard deviations of b_1.. (the leading 0 is fixed)
    den_std: list[float]             # of a_1..
    input_constant_mm_s: dict[int, float]   # c_+ / c_-, with their std in input_constant_std_mm_s
    input_constant_std_mm_s: dict[int, float]
    arx_num: list[float]
    arx_den: list[float]
    fit_percent: float               # NRMSE fit on the estimation segments
    validation_fit_percent: float    # ... on the held-out segments
    samples: int
    iterations: int
    problems: list[str] = field(default_factory=list)

    @property
    def dc_gain(self) -> float:
        """V(1): the loop's steady-state velocity per velocity command."""
        return float(np.sum(self.num) / np.sum(self.den))

    @property
    def poles(self) -> np.ndarray:
        """The poles of the fitted loop (z-plane)."""
        return np.roots(self.den) if len(self.den) > 1 else np.array([])

    @property
    def stable(self) -> bool:
        """Every pole lies inside the unit circle."""
        return bool(np.all(np.abs(self.poles) < 1.0))

    @property
    def offset_mm_s(self) -> float:
        """The velocity-command offset, mm/s: the mean of the two directions' input constants."""
        return 0.5 * (self.input_constant_mm_s[1] + self.input_constant_mm_s[-1])

    @property
    def coulomb_mm_s(self) -> float:
        """The Coulomb friction, as velocity command in mm/s: half the difference of the two directions'
        input constants.
        """
        return 0.5 * (self.input_constant_mm_s[-1] - self.input_constant_mm_s[1])


def check_orders(nb: int, na: int, samples: int) -> None:
    """Refuse orders ``nb``, ``na`` outside [1, MAX_ORDER] / [0, MAX_ORDER], or more parameters than
    ``samples`` can fit (50 per parameter).
    """
    if not 1 <= nb <= MAX_ORDER or not 0 <= na <= MAX_ORDER:
        raise MotionCardError(f"orders nb={nb}, na={na}: need 1 <= nb <= {MAX_ORDER} and 0 <= na <= {MAX_ORDER}")
    params = nb + na + 2
    if samples < 50 * params:
        raise MotionCardError(f"orders nb={nb}, na={na}: {params} parameters from {samples} samples do not fit "
                              f"the data (need at least {50 * params}); lower the orders or run longer")


def _split(theta: np.ndarray, nb: int, na: int):
    return theta[:nb], theta[nb:nb + na], theta[nb + na], theta[nb + na + 1]


def _simulate(seg: Segment, b: np.ndarray, a: np.ndarray, c: float) -> np.ndarray:
    """The model's velocity over the fitted part of ``seg``, started from its measured history."""
    h = seg.history
    bf, af = np.concatenate([[0.0], b]), np.concatenate([[1.0], a])
    x = seg.u + c
    zi = signal.lfiltic(bf, af, seg.v[:h][::-1], x[:h][::-1])
    return signal.lfilter(bf, af, x[h:], zi=zi)[0]


def _arx(segments: Sequence[Segment], nb: int, na: int) -> np.ndarray:
    rows, target = [], []
    for seg in segments:
        h, n = seg.history, len(seg.u)
        k = np.arange(h, n)
        cols = [seg.u[k - i] for i in range(1, nb + 1)] + [-seg.v[k - i] for i in range(1, na + 1)]
        cols += [np.full(len(k), float(seg.direction > 0)), np.full(len(k), float(seg.direction < 0))]
        rows.append(np.column_stack(cols))
        target.append(seg.v[h:])
    theta, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(target), rcond=None)
    b = theta[:nb]
    gain = b.sum() if abs(b.sum()) > 1e-12 else 1e-12
    theta[nb + na:] /= gain                      # B(1) c -> c
    return theta


def _residuals(theta, segments, nb, na):
    b, a, c_plus, c_minus = _split(theta, nb, na)
    out = []
    for seg in segments:
        sim = _simulate(seg, b, a, c_plus if seg.direction > 0 else c_minus)
        out.append((seg.v[seg.history:] - sim)[TRANSIENT_SAMPLES:])
    return np.concatenate(out)


def nrmse_fit_percent(measured: Sequence[np.ndarray], simulated: Sequence[np.ndarray]) -> float:
    """100 (1 - |v - v^| / |v - mean v|) %, each segment about its own mean: the fit of the response to
    the excitation, not of the mean speeds (which would make any model look good)."""
    spread = math.sqrt(sum(float(np.sum((m - m.mean()) ** 2)) for m in measured))
    error = math.sqrt(sum(float(np.sum((m - s) ** 2)) for m, s in zip(measured, simulated)))
    return 100.0 * (1.0 - error / spread) if spread > 0 else float("-inf")


def _fit_on(segments, theta, nb, na) -> float:
    b, a, cp, cm = _split(theta, nb, na)
    meas = [s.v[s.history:][TRANSIENT_SAMPLES:] for s in segments]
    sim = [_simulate(s, b, a, cp if s.direction > 0 else cm)[TRANSIENT_SAMPLES:] for s in segments]
    return nrmse_fit_percent(meas, sim)


def fit_velocity_loop(estimation: Sequence[Segment], validation: Sequence[Segment], nb: int = 3,
                      na: int = 3) -> VelocityLoopFit:
    """ARX then output-error fit of V(z) with nb numerator and na denominator coefficients (module
    docstring). Raises for orders the data cannot carry and for data without motion."""
    samples = sum(len(s.u) - s.history for s in estimation)
    check_orders(nb, na, samples)
    dirs = {s.direction for s in estimation}
    if dirs != {1, -1}:
        raise MotionCardError("identification data must hold cruise segments in both directions")
    spread = np.concatenate([s.v[s.history:] for s in estimation])
    if not np.std(spread) > 1e-9 or not np.std(np.concatenate([s.u for s in estimation])) > 1e-9:
        raise MotionCardError("the axis did not move (its velocity does not vary): nothing to identify")
    theta0 = _arx(estimation, nb, na)
    arx_b, arx_a = theta0[:nb], theta0[nb:nb + na]
    res = optimize.least_squares(_residuals, theta0, args=(estimation, nb, na), method="lm", x_scale="jac")
    theta = res.x
    dof = max(1, len(res.fun) - len(theta))
    s2 = float(res.fun @ res.fun) / dof
    try:
        cov = s2 * np.linalg.inv(res.jac.T @ res.jac)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        std = np.full(len(theta), np.inf)
    b, a, cp, cm = _split(theta, nb, na)
    fit = VelocityLoopFit(
        num=[0.0, *b.tolist()], den=[1.0, *a.tolist()], num_std=std[:nb].tolist(), den_std=std[nb:nb + na].tolist(),
        input_constant_mm_s={1: float(cp), -1: float(cm)},
        input_constant_std_mm_s={1: float(std[nb + na]), -1: float(std[nb + na + 1])},
        arx_num=[0.0, *arx_b.tolist()], arx_den=[1.0, *arx_a.tolist()],
        fit_percent=_fit_on(estimation, theta, nb, na),
        validation_fit_percent=_fit_on(validation, theta, nb, na) if validation else float("nan"),
        samples=samples, iterations=int(res.nfev))
    if not fit.stable:
        fit.problems.append(f"unstable: pole of magnitude {np.max(np.abs(fit.poles)):.4g} (all must be < 1)")
    if not res.success:
        fit.problems.append(f"output-error fit did not converge: {res.message}")
    return fit
