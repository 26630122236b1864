"""The digital disturbance observer filter Q, eqs. (17)-(20).

With the nominal velocity plant N_n / D_n (here: the identified velocity loop) the observer of Fig. 3
estimates d_hat = Q (D_n v - N_n eps) and drives the plant with eps = u - d_hat. Ideally
N_n Q = 1 (eq. 17), which is impossible for unacceptable zeros, so (eq. 19)

    Q = LPF / (N_n^a [N_hat_n^u(z)]^*)

where N_n = N_n^a N_n^u, N_n^u = b_1 z^-1 + ... + b_m z^-m = z^-m N_hat_n^u(z), and
[N_hat_n^u(z)]^* = b_1 z^-(m-1) + ... + b_m (eq. 20) is stable. Then
Q N_n = (N_n^u / [N_hat^u]^*) LPF: an all-pass times a low-pass, |Q N_n| -> 1 at low frequency and
-> 0 at high frequency, as eq. (18) asks. The LPF is a digital Butterworth filter of given order and
cutoff (bilinear transform, cutoff pre-warped so the -3 dB point is where it is asked to be; DC gain exactly 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from machine.errors import DesignError
from machine.model import DOB_LPF_ORDERS

from . import poly
from .tf import DiscreteTF
from .zeros import ZeroSplit, split_zeros


@dataclass(frozen=True, eq=False)
class DobDesign:
    """The digital disturbance observer of one axis (eqs. 15-21): its filter Q, the nominal model it
    inverts and the low-pass it was built from.
    """
    q: DiscreteTF                 # the observer filter Q (den[0] = 1)
    nominal: DiscreteTF           # N_n / D_n
    split: ZeroSplit              # of N_n
    conjugate: np.ndarray         # [N_hat_n^u(z)]^* of eq. (20), ascending z^-1
    lpf: DiscreteTF
    lpf_order: int
    lpf_cutoff_hz: float

    def q_times_nominal_numerator(self) -> DiscreteTF:
        """Q N_n: all-pass times LPF (should be ~1 in the pass band, eq. 18)."""
        return DiscreteTF(poly.mul(self.q.num, self.nominal.num), self.q.den, self.q.dt_s)


def butterworth_lpf(order: int, cutoff_hz: float, dt_s: float) -> DiscreteTF:
    """The DOB's low-pass: a digital Butterworth filter of ``order`` with its -3 dB point at
    ``cutoff_hz``, sampled every ``dt_s``; orders and cutoffs outside the allowed ranges are
    refused.
    """
    nyq = 0.5 / dt_s
    lo, hi = DOB_LPF_ORDERS
    if not (lo <= order <= hi):
        raise DesignError(f"DOB low-pass order {order}: must be in [{lo}, {hi}]")
    if not (0.0 < cutoff_hz < nyq):
        raise DesignError(f"DOB low-pass cutoff {cutoff_hz!r} Hz: must be in (0, {nyq:g}) Hz")
    b, a = signal.butter(order, cutoff_hz / nyq)
    # The transfer-function form of a high-order, low-cutoff Butterworth loses ~1e-9 of its DC gain
    # to rounding; the observer needs Q N_n(1) = 1 exactly to reject constant disturbances (eq. 18).
    b = b * (np.sum(a) / np.sum(b))
    return DiscreteTF(b, a, dt_s)


def design_dob(nominal: DiscreteTF, lpf_order: int, lpf_cutoff_hz: float,
               zero_radius: float) -> DobDesign:
    """The disturbance observer for the ``nominal`` velocity loop N_n/D_n (eqs. 18-21): its zeros at or
    beyond ``zero_radius`` replaced by the reversed polynomial of eq. (20), with a Butterworth low-
    pass of ``lpf_order`` at ``lpf_cutoff_hz``.
    """
    split = split_zeros(nominal.num, zero_radius)
    n_a = split.acceptable_with_gain()                      # N_n^a (carries the gain)
    n_u = split.unacceptable_with_delay()                   # N_n^u = b_1 z^-1 + ... + b_m z^-m
    conj = poly.conjugate_reversed(n_u)                     # eq. (20)
    if conj.size > 1 and np.max(np.abs(np.roots(conj))) >= 1.0:
        raise DesignError("the reversed unacceptable polynomial of eq. (20) is not stable: "
                          "an unacceptable zero lies inside the unit circle; raise the zero radius")
    lpf = butterworth_lpf(lpf_order, lpf_cutoff_hz, nominal.dt_s)
    q = DiscreteTF(lpf.num, poly.mul(lpf.den, n_a, conj), nominal.dt_s)          # eq. (19)
    return DobDesign(q=q, nominal=nominal, split=split, conjugate=conj, lpf=lpf,
                     lpf_order=lpf_order, lpf_cutoff_hz=lpf_cutoff_hz)
