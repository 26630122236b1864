"""Splitting a numerator into acceptable and unacceptable zeros (eq. 1, and N_n = N_n^a N_n^u in §III).

Unacceptable zeros are the unstable and nearly unstable ones: |z| >= ``radius``. They cannot be
cancelled by a stable inverse; everything else is acceptable and may be cancelled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from machine.errors import DesignError

from . import poly

DEFAULT_ZERO_RADIUS = 0.9


@dataclass(frozen=True, eq=False)
class ZeroSplit:
    """numerator = z^-delay * gain * acceptable(z^-1) * unacceptable(z^-1).

    ``acceptable`` is monic (leading coefficient 1); ``unacceptable`` has unit DC gain, so the
    products of eq. (3) and eq. (7) are well scaled; ``gain`` carries the rest.
    """
    delay: int
    gain: float
    acceptable: np.ndarray
    unacceptable: np.ndarray
    acceptable_zeros: np.ndarray
    unacceptable_zeros: np.ndarray
    radius: float

    def acceptable_with_gain(self) -> np.ndarray:
        """B^pa of eq. (1) (or N_n^a of eq. 19): gain * acceptable."""
        return self.gain * self.acceptable

    def unacceptable_with_delay(self) -> np.ndarray:
        """N_n^u of eq. (19): z^-delay * unacceptable, i.e. b_1 z^-1 + ... + b_m z^-m for delay 1."""
        return poly.delay(self.unacceptable, self.delay)

    def recombined(self) -> np.ndarray:
        """gain x acceptable x unacceptable, delayed: the polynomial that was split (a check of the split)."""
        return poly.delay(self.gain * poly.mul(self.acceptable, self.unacceptable), self.delay)


def split_zeros(numerator, radius: float = DEFAULT_ZERO_RADIUS) -> ZeroSplit:
    """Split ``numerator`` (ascending z^-1) at the zero radius ``radius`` (0 < radius <= 1)."""
    if not (0.0 < radius <= 1.0):
        raise DesignError(f"zero radius {radius!r}: must be in (0, 1]")
    c = poly.trim(poly.as_poly(numerator, "numerator"))
    d = poly.leading_delay(c)
    body = c[d:]
    zs = poly.zeros(body)
    bad = np.abs(zs) >= radius
    # keep conjugate pairs together: both members have the same modulus, so the test splits them alike
    acc_z, unacc_z = zs[~bad], zs[bad]
    acceptable = poly.from_zeros(acc_z)
    unacceptable = poly.from_zeros(unacc_z)
    dc = poly.dc_gain(unacceptable)
    if abs(dc) < 1e-12 * np.sum(np.abs(unacceptable)):
        raise DesignError(f"numerator {c.tolist()} has a zero at z = 1: zero DC gain, no matched design exists")
    unacceptable = unacceptable / dc
    gain = body[0] / (acceptable[0] * unacceptable[0])
    split = ZeroSplit(delay=d, gain=float(gain), acceptable=acceptable, unacceptable=unacceptable,
                      acceptable_zeros=acc_z, unacceptable_zeros=unacc_z, radius=radius)
    err = np.max(np.abs(split.recombined()[:c.size] - c))
    if err > 1e-9 * np.max(np.abs(c)):
        raise DesignError(f"numerator {c.tolist()}: zero split does not recombine (error {err:.3g})")
    return split
