"""Eq. (8) solved in 60-digit arithmetic (mpmath): the optimum the double-precision DPF is held to.

A_1 (eq. 12) and A_2 (eq. 13) are summed exactly as in ``design.dpf.gram_matrices``, from the same
double inputs taken as exact, and eq. (8) is solved by LU at 60 digits: cond A_1 ~ 3e14 at the
paper's settings costs 15 of them, so the result is the optimum to far below double precision, on
any CPU (mpmath is pure Python: no BLAS, no LAPACK).
"""

from __future__ import annotations

from dataclasses import dataclass

import mpmath as mp
import numpy as np

DIGITS = 60


@dataclass(frozen=True)
class ReferenceDpf:
    alpha: np.ndarray            # rounded to double
    optimum: float               # (1/2 pi) int (1 - R)^2 at alpha, in 60 digits, rounded
    _a1: object
    _b: object
    _c0: object

    def cost(self, alpha) -> float:
        """(1/2 pi) int (1 - R)^2 for any alpha, evaluated at 60 digits (eq. 10's objective)."""
        with mp.workdps(DIGITS):
            return float(_cost(self._a1, self._b, self._c0, [mp.mpf(float(v)) for v in alpha]))


def _cost(a1, b, c0, a):
    """c0 - 2 a^T A_2^T gamma + a^T A_1 a, in the working precision."""
    n = len(a)
    return c0 - 2 * mp.fsum(a[k] * b[k] for k in range(n)) + mp.fsum(a[k] * a1[k, m] * a[m]
                                                                      for k in range(n) for m in range(n))


def reference_dpf(gamma, n_free: int, th1: float, th2: float) -> ReferenceDpf:
    with mp.workdps(DIGITS):
        g = [mp.mpf(float(v)) for v in gamma]
        t1, t2 = mp.mpf(float(th1)), mp.mpf(float(th2))

        def c(m: int):                                   # int_{t1}^{t2} cos(m theta) d theta
            m = abs(m)
            return t2 - t1 if m == 0 else (mp.sin(m * t2) - mp.sin(m * t1)) / m

        p1 = len(g)
        a1 = mp.matrix(n_free, n_free)
        for k in range(n_free):
            for m in range(n_free):
                a1[k, m] = mp.fsum(g[i] * g[j] * c(i + sj * j + sk * k + sl * m)
                                   for i in range(p1) for j in range(p1)
                                   for sj in (1, -1) for sk in (1, -1) for sl in (1, -1)) / mp.pi
        b = mp.matrix([mp.fsum(g[i] * (c(i + k) + c(i - k)) for i in range(p1)) / mp.pi
                       for k in range(n_free)])                                   # A_2^T gamma
        beta = mp.matrix([2] * n_free)
        x, y = mp.lu_solve(a1, b), mp.lu_solve(a1, beta)
        bx = mp.fsum(beta[k] * x[k] for k in range(n_free))
        by = mp.fsum(beta[k] * y[k] for k in range(n_free))
        alpha = x + (1 - bx) / by * y                                             # eq. (8)
        c0 = (t2 - t1) / (2 * mp.pi)
        return ReferenceDpf(alpha=np.array([float(v) for v in alpha]), optimum=float(_cost(a1, b, c0, alpha)),
                            _a1=a1, _b=b, _c0=c0)
