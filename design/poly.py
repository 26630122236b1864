"""Polynomials in z^-1: the one coefficient order used everywhere in motioncard.

A causal polynomial is a 1-D float array ``c`` that means

    c(z^-1) = c[0] + c[1] z^-1 + ... + c[n] z^-n        (ascending powers of z^-1)

which is the order of ``scipy.signal.lfilter``'s ``b`` and ``a``. A non-causal (Laurent) polynomial
is a pair ``(c, lead)`` with ``lead >= 0`` that means z^lead c(z^-1): its coefficients are listed
from z^lead downwards. The zeros of c(z^-1), as points of the z-plane, are the roots of
c[0] z^n + ... + c[n] (leading zero coefficients are pure delays and give no zeros).
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from machine.errors import DesignError


def as_poly(coeffs: Iterable[float] | np.ndarray, name: str = "polynomial") -> np.ndarray:
    """A validated float copy of ``coeffs``: 1-D, non-empty, finite."""
    c = np.array(coeffs, dtype=float).reshape(-1)
    if c.size == 0:
        raise DesignError(f"{name} has no coefficients")
    if not np.all(np.isfinite(c)):
        raise DesignError(f"{name} = {c.tolist()}: coefficients must be finite")
    return c


def trim(c: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Drop trailing (highest power of z^-1) coefficients with |c| <= tol; keep at least one."""
    c = np.asarray(c, dtype=float)
    n = c.size
    while n > 1 and abs(c[n - 1]) <= tol:
        n -= 1
    return c[:n].copy()


def mul(*polys: Sequence[float] | np.ndarray) -> np.ndarray:
    """Product of polynomials in z^-1 (a convolution of the coefficient arrays)."""
    out = np.array([1.0])
    for p in polys:
        out = np.convolve(out, np.asarray(p, dtype=float))
    return out


def add(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> np.ndarray:
    """Sum of two causal polynomials in z^-1."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    out = np.zeros(max(a.size, b.size))
    out[:a.size] += a
    out[:b.size] += b
    return out


def delay(c: Sequence[float] | np.ndarray, samples: int) -> np.ndarray:
    """z^-samples c(z^-1)."""
    if samples < 0:
        raise DesignError(f"delay of {samples} samples: must be >= 0")
    return np.concatenate([np.zeros(samples), np.asarray(c, dtype=float)])


def leading_delay(c: np.ndarray, tol: float = 0.0) -> int:
    """Number of leading zero coefficients (pure delay in samples)."""
    nz = np.flatnonzero(np.abs(np.asarray(c)) > tol)
    if nz.size == 0:
        raise DesignError("the zero polynomial has no delay")
    return int(nz[0])


def zeros(c: np.ndarray) -> np.ndarray:
    """Zeros of c(z^-1) in the z-plane (delays excluded)."""
    c = trim(np.asarray(c, dtype=float))
    c = c[leading_delay(c):]
    return np.roots(c) if c.size > 1 else np.array([], dtype=complex)


def from_zeros(zs: Iterable[complex], gain: float = 1.0) -> np.ndarray:
    """gain * prod (1 - z_i z^-1): real coefficients when the zeros come in conjugate pairs."""
    zs = np.asarray(list(zs), dtype=complex)
    c = np.poly(zs) if zs.size else np.array([1.0 + 0j])
    if np.max(np.abs(c.imag), initial=0.0) > 1e-9 * max(1.0, np.max(np.abs(c.real))):
        raise DesignError(f"zeros {zs.tolist()} are not closed under conjugation")
    return gain * c.real


def evaluate(c: np.ndarray, z: np.ndarray | complex, lead: int = 0) -> np.ndarray:
    """z^lead * sum_k c[k] z^-k at the points ``z``."""
    z = np.asarray(z, dtype=complex)
    zi = 1.0 / z
    acc = np.zeros_like(z)
    for coef in np.asarray(c, dtype=float)[::-1]:      # Horner in z^-1
        acc = acc * zi + coef
    return acc * z ** lead if lead else acc


def dc_gain(c: np.ndarray) -> float:
    """c evaluated at z = 1."""
    return float(np.sum(c))


def conjugate_reversed(c: np.ndarray) -> np.ndarray:
    """The reversed polynomial of eq. (20): for c = z^-m c_hat(z), [c_hat(z)]* in ascending z^-1.

    With c = sum_{k=0}^{m} c_k z^-k the result is sum_k c_k z^-(m-k): the coefficient array
    reversed. A leading delay of c becomes trailing zeros, which are dropped, so for the
    paper's N_n^u = b_1 z^-1 + ... + b_m z^-m this is b_1 z^-(m-1) + ... + b_m, as in eq. (20).
    Its zeros are the reciprocals 1/z_i of the zeros of c: stable when all |z_i| > 1.
    """
    return trim(np.asarray(c, dtype=float)[::-1])


def laurent_mul(a: np.ndarray, a_lead: int, b: np.ndarray, b_lead: int) -> tuple[np.ndarray, int]:
    """Product of two Laurent polynomials (coefficients from z^lead downwards)."""
    return np.convolve(a, b), a_lead + b_lead


def symmetric_from_half(half: np.ndarray) -> tuple[np.ndarray, int]:
    """sum_{k=0}^{M} h_k (z^k + z^-k) as a Laurent polynomial (lead M): eq. (6) and eq. (14) form."""
    half = np.asarray(half, dtype=float)
    m = half.size - 1
    c = np.concatenate([half[:0:-1], [2.0 * half[0]], half[1:]])
    return c, m
