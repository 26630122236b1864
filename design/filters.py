"""Sample-by-sample evaluation of discrete transfer functions, for the per-tick paths.

``Filter(num, den)`` is the difference equation of num(z^-1)/den(z^-1) (ascending powers of z^-1)
in transposed direct form II, the same realisation ``scipy.signal.lfilter`` uses, so a filter
stepped here and ``lfilter`` on the same input agree to rounding. ``step`` allocates nothing: the
state is a fixed Python list, the coefficients are Python floats (faster than numpy scalars for
the short filters of a servo loop).
"""

from __future__ import annotations

from typing import Sequence

from motioncard.errors import DesignError


class Filter:
    __slots__ = ("b", "a", "z", "n", "_b0")

    def __init__(self, num: Sequence[float], den: Sequence[float] = (1.0,)):
        num = [float(v) for v in num]
        den = [float(v) for v in den]
        if not num or not den or den[0] == 0.0:
            raise DesignError(f"filter num={num} den={den}: need coefficients and den[0] != 0")
        a0 = den[0]
        n = max(len(num), len(den))
        self.b = [v / a0 for v in num] + [0.0] * (n - len(num))
        self.a = [v / a0 for v in den] + [0.0] * (n - len(den))
        self.n = n - 1
        self.z = [0.0] * (n - 1)
        self._b0 = self.b[0]

    def reset(self, value: float = 0.0) -> None:
        """Zero state, or the steady state for a constant input ``value`` (DC gain must exist)."""
        z = self.z
        for i in range(self.n):
            z[i] = 0.0
        if value:
            a_sum = sum(self.a)
            if a_sum == 0.0:
                raise DesignError("filter has a pole at z = 1: no steady state")
            y = value * sum(self.b) / a_sum
            # transposed DF-II steady state: z_i = sum_{k>i} (b_k x - a_k y)
            acc = 0.0
            for i in range(self.n - 1, -1, -1):
                acc += self.b[i + 1] * value - self.a[i + 1] * y
                z[i] = acc

    def step(self, x: float) -> float:
        z = self.z
        n = self.n
        y = self._b0 * x + (z[0] if n else 0.0)
        b = self.b
        a = self.a
        for i in range(n - 1):
            z[i] = z[i + 1] + b[i + 1] * x - a[i + 1] * y
        if n:
            z[n - 1] = b[n] * x - a[n] * y
        return y
