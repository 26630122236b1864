"""Sample-by-sample evaluation of discrete transfer functions, for the per-tick paths.

``Filter(num, den)`` is the difference equation of num(z^-1)/den(z^-1) (ascending powers of z^-1)
in transposed direct form II, the same realisation ``scipy.signal.lfilter`` uses, so a filter
stepped here and ``lfilter`` on the same input agree to rounding. ``step`` allocates nothing: the
state is a fixed Python list, the coefficients are Python floats (faster than numpy scalars for
the short filters of a servo loop). An FIR filter (den = [1]) gets a straight-line ``step``
generated for its coefficients: the same operations in the same order as the loop, without the
loop, three times faster for the 23 taps of a feedforward.
"""

from __future__ import annotations

from typing import Sequence

from design.jit import kernel
from machine.errors import DesignError


class Filter:
    """A direct-form II transposed IIR filter b(z^-1)/a(z^-1) on plain floats, stepped one sample at a
    time (``step``), for the Python paths that do not run the compiled kernels.
    """
    __slots__ = ("b", "a", "z", "n", "_b0", "step")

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
        # step(x) -> y: the unrolled FIR, or the loop over the transposed DF-II states
        self.step = _fir_step(self.b, self.z) if self.n and not any(self.a[1:]) else self._step_loop

    def reset(self, value: float = 0.0) -> None:
        """Zero state, or the steady state for a constant input ``value`` (DC gain must exist)."""
        self.z[:] = steady_state(self, value) if value else [0.0] * self.n

    def _step_loop(self, x: float) -> float:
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


def _fir_step(b: list[float], z: list[float]):
    """y = b0 x + z0; z_i = z_{i+1} + b_{i+1} x (the transposed DF-II of an FIR), unrolled."""
    n = len(z)
    lines = ["def step(x):", f"    y = {b[0]!r} * x + z[0]"]
    for i in range(n - 1):
        lines.append(f"    z[{i}] = z[{i + 1}] + {b[i + 1]!r} * x")
    lines.append(f"    z[{n - 1}] = {b[n]!r} * x")
    lines.append("    return y")
    namespace = {"z": z}
    exec("\n".join(lines), namespace)          # coefficients are floats: repr() is exact
    return namespace["step"]


def steady_state(f: Filter, value: float) -> list[float]:
    """The transposed DF-II state of ``f`` held at the constant input ``value``: z_i = sum_{k>i} (b_k x -
    a_k y), y = x sum(b) / sum(a) (the DC gain must exist)."""
    a_sum = sum(f.a)
    if a_sum == 0.0:
        raise DesignError("filter has a pole at z = 1: no steady state")
    y = value * sum(f.b) / a_sum
    z = [0.0] * f.n
    acc = 0.0
    for i in range(f.n - 1, -1, -1):
        acc += f.b[i + 1] * value - f.a[i + 1] * y
        z[i] = acc
    return z


@kernel
def tdf2_step(c, j: int, ob: int, n: int, fir: bool, z, oz: int, x: float) -> float:
    """One step of the filter of lane (row) ``j`` whose b_0..b_n are ``c[j, ob:ob + n + 1]`` and a_0..a_n
    follow (normalised: a_0 = 1), state z_0..z_{n-1} at ``z[j, oz:oz + n]``: transposed direct form II,
    the operations of ``Filter.step`` in its order, y = b0 x + z0, z_i = z_{i+1} + b_{i+1} x - a_{i+1} y
    (an FIR leaves the a-terms out). The per-tick kernels of the controller and the plant step their
    filters with it; it indexes the 2-D arrays itself (a row view costs a compiled kernel about 15 ns)."""
    if n == 0:
        return c[j, ob] * x + 0.0
    y = c[j, ob] * x + z[j, oz]
    if fir:
        for i in range(n - 1):
            z[j, oz + i] = z[j, oz + i + 1] + c[j, ob + i + 1] * x
        z[j, oz + n - 1] = c[j, ob + n] * x
    else:
        oa = ob + n + 1
        for i in range(n - 1):
            z[j, oz + i] = z[j, oz + i + 1] + c[j, ob + i + 1] * x - c[j, oa + i + 1] * y
        z[j, oz + n - 1] = c[j, ob + n] * x - c[j, oa + n] * y
    return y
