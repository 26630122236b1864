"""Discrete-time transfer functions as value objects with an explicit sample time.

``DiscreteTF(num, den, dt_s, lead)`` means  z^lead * num(z^-1) / den(z^-1)  with both polynomials in
ascending powers of z^-1 (see ``design.poly``) and ``den[0] == 1`` after construction. ``lead > 0``
is a non-causal advance (a preview of ``lead`` samples), as in the ZPETC feedforward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from machine.errors import DesignError

from . import poly


@dataclass(frozen=True, eq=False)
class DiscreteTF:
    """A discrete transfer function num(z^-1)/den(z^-1), ascending powers of z^-1, sampled every
    ``dt_s``; ``lead`` samples of preview (num then starts at z^lead). Validated when built.
    """
    num: np.ndarray
    den: np.ndarray
    dt_s: float
    lead: int = 0

    def __post_init__(self) -> None:
        num = poly.as_poly(self.num, "numerator")
        den = poly.trim(poly.as_poly(self.den, "denominator"))
        if den[0] == 0.0:
            raise DesignError(f"denominator {den.tolist()}: leading coefficient must be nonzero")
        if not (self.dt_s > 0 and np.isfinite(self.dt_s)):
            raise DesignError(f"sample time {self.dt_s!r} s: must be a positive finite number")
        if self.lead < 0:
            raise DesignError(f"lead {self.lead}: must be >= 0 (use a delay in the numerator instead)")
        object.__setattr__(self, "num", num / den[0])
        object.__setattr__(self, "den", den / den[0])

    # -- structure ----------------------------------------------------------------------------
    def poles(self) -> np.ndarray:
        """The poles (roots of den in z)."""
        return np.roots(self.den) if self.den.size > 1 else np.array([], dtype=complex)

    def zeros(self) -> np.ndarray:
        """The zeros (roots of num in z)."""
        return poly.zeros(self.num)

    def spectral_radius(self) -> float:
        """The largest pole magnitude (0 without poles): below 1 means stable."""
        p = self.poles()
        return float(np.max(np.abs(p))) if p.size else 0.0

    def is_stable(self, margin: float = 0.0) -> bool:
        """All poles strictly inside the circle of radius 1 - margin."""
        return self.spectral_radius() < 1.0 - margin

    def dc_gain(self) -> float:
        """The gain at z = 1; raises when a pole lies there."""
        d = poly.dc_gain(self.den)
        if d == 0.0:
            raise DesignError("DC gain is infinite: the denominator has a pole at z = 1")
        return poly.dc_gain(self.num) / d

    # -- algebra ------------------------------------------------------------------------------
    def _check_dt(self, other: "DiscreteTF") -> None:
        if other.dt_s != self.dt_s:
            raise DesignError(f"sample times differ: {self.dt_s} s and {other.dt_s} s")

    def __mul__(self, other: "DiscreteTF | float") -> "DiscreteTF":
        if isinstance(other, DiscreteTF):
            self._check_dt(other)
            return DiscreteTF(poly.mul(self.num, other.num), poly.mul(self.den, other.den),
                              self.dt_s, self.lead + other.lead)
        return DiscreteTF(self.num * float(other), self.den, self.dt_s, self.lead)

    __rmul__ = __mul__

    def feedback(self) -> "DiscreteTF":
        """Unity negative feedback around a causal loop: L / (1 + L)."""
        if self.lead:
            raise DesignError("cannot close a loop around a non-causal transfer function")
        return DiscreteTF(self.num, poly.add(self.den, self.num), self.dt_s)

    # -- responses ----------------------------------------------------------------------------
    def freqresp(self, freqs_hz: np.ndarray) -> np.ndarray:
        """Complex frequency response at ``freqs_hz`` (z = exp(j 2 pi f dt))."""
        z = np.exp(1j * 2.0 * np.pi * np.asarray(freqs_hz, dtype=float) * self.dt_s)
        return poly.evaluate(self.num, z, self.lead) / poly.evaluate(self.den, z)

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Response to the input sequence ``u`` from rest (causal part; lead shifts the output)."""
        y = signal.lfilter(self.num, self.den, np.asarray(u, dtype=float))
        if self.lead:
            y = np.concatenate([y[self.lead:], np.full(self.lead, np.nan)])
        return y

    def describe(self) -> str:
        """The coefficients, lead and sample time in one line."""
        return f"num={self.num.tolist()} den={self.den.tolist()} lead={self.lead} dt={self.dt_s}s"
