"""The optimal zero-phase digital pre-filter, eqs. (5)-(14), with eq. (8) in closed form.

Given the product B_u of all unacceptable zero polynomials (unit DC gain), the filter is

    DPF = DPF_M * DPF_P,   DPF_P = B_u(z) / B_u(1)^2                               (5), (7)
    DPF_M = sum_{k=0}^{N-P} alpha_k (z^k + z^-k)                                   (6)
    R = DPF B_u(z^-1) = (sum_k alpha_k (z^k + z^-k)) (sum_{i=0}^{P} gamma_i (z^i + z^-i))   (14)

On the unit circle R(theta) = gamma^T A(theta) alpha with A[i, k] = 4 cos(i theta) cos(k theta)
(eq. 11). alpha minimises (1/2 pi) int_{theta_1}^{theta_2} (1 - R)^2 d theta subject to
R(1) = beta^T alpha = 1 (eq. 10); the Lagrange solution is eq. (8) with the Gram matrices A_1 (12)
and A_2 (13). Both integrals are sums of int cos(m theta) d theta, evaluated here exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from machine.errors import DesignError

from . import poly


@dataclass(frozen=True, eq=False)
class OptimalDpf:
    order: int                   # N
    unacceptable_count: int      # P
    band_rad: tuple[float, float]  # (theta_1, theta_2), rad/sample
    gamma: np.ndarray            # eq. (11), length P + 1
    alpha: np.ndarray            # eq. (9), length N - P + 1
    coeffs: np.ndarray           # DPF as a Laurent polynomial from z^N downwards
    lead: int                    # = N


def gamma_of(bu: np.ndarray) -> np.ndarray:
    """gamma_i: B_u(z) B_u(z^-1) / B_u(1)^2 = sum_{i=0}^{P} gamma_i (z^i + z^-i) (eq. 14)."""
    bu = np.asarray(bu, dtype=float)
    p = bu.size - 1
    g = np.convolve(bu, bu[::-1]) / poly.dc_gain(bu) ** 2   # Laurent, z^P .. z^-P
    gamma = g[p:].copy()
    gamma[0] *= 0.5
    return gamma


def _cos_integral(m: np.ndarray, th1: float, th2: float) -> np.ndarray:
    """int_{th1}^{th2} cos(m theta) d theta for integer arrays m (m = 0 gives th2 - th1)."""
    m = np.asarray(m, dtype=float)
    out = np.full(m.shape, th2 - th1)
    nz = m != 0
    out[nz] = (np.sin(m[nz] * th2) - np.sin(m[nz] * th1)) / m[nz]
    return out


def gram_matrices(gamma: np.ndarray, n_free: int, th1: float, th2: float) -> tuple[np.ndarray, np.ndarray]:
    """A_1 (eq. 12) and A_2 (eq. 13) in closed form; ``n_free`` = N - P + 1 columns."""
    p1 = gamma.size
    i = np.arange(p1)
    k = np.arange(n_free)
    # A_2[i, k] = (1/2pi) int 4 cos(i t) cos(k t) = (1/pi) [C(i + k) + C(i - k)]
    a2 = (_cos_integral(i[:, None] + k[None, :], th1, th2)
          + _cos_integral(i[:, None] - k[None, :], th1, th2)) / np.pi
    # A_1[k, l] = (16/2pi) sum_ij g_i g_j int cos(i t) cos(j t) cos(k t) cos(l t)
    #           = (1/pi) sum_ij g_i g_j sum_{signs} C(i +- j +- k +- l)      (product of four cosines)
    ii, jj, kk, ll = np.meshgrid(i, i, k, k, indexing="ij")
    acc = np.zeros(ii.shape)
    for sj in (1, -1):
        for sk in (1, -1):
            for sl in (1, -1):
                acc += _cos_integral(ii + sj * jj + sk * kk + sl * ll, th1, th2)
    a1 = np.einsum("i,j,ijkl->kl", gamma, gamma, acc) / np.pi
    return a1, a2


def optimal_alpha(gamma: np.ndarray, n_free: int, th1: float, th2: float) -> np.ndarray:
    """Eq. (8): alpha = A_1^-1 {A_2^T gamma + (1 - beta^T A_1^-1 A_2^T gamma)/(beta^T A_1^-1 beta) beta}."""
    beta = np.full(n_free, 2.0)                                                   # eq. (10)
    a1, a2 = gram_matrices(gamma, n_free, th1, th2)
    rhs = a2.T @ gamma
    try:
        x = np.linalg.solve(a1, rhs)
        y = np.linalg.solve(a1, beta)
    except np.linalg.LinAlgError:
        raise DesignError(f"DPF Gram matrix A_1 is singular for {n_free - 1 + gamma.size - 1} taps "
                          f"over [{th1:.4g}, {th2:.4g}] rad: widen the band or lower the DPF order") from None
    alpha = x + (1.0 - beta @ x) / (beta @ y) * y
    # A_1 is badly conditioned for wide bands and high orders; remove the rounding left in the
    # constraint so that R(1) = 1 holds to machine precision (a shift along beta, O(eps) in size).
    return alpha + (1.0 - beta @ alpha) / (beta @ beta) * beta


def design_dpf(bu: np.ndarray, order: int, band_hz: tuple[float, float], dt_s: float) -> OptimalDpf:
    """The optimal DPF of order N for the unacceptable-zero product ``bu`` (eqs. 5-13)."""
    bu = poly.trim(np.asarray(bu, dtype=float))
    p = bu.size - 1
    if order < p:
        raise DesignError(f"DPF order {order}: must be >= the number of unacceptable zeros P = {p}")
    nyq = 0.5 / dt_s
    lo, hi = band_hz
    if not (0.0 <= lo < hi <= nyq):
        raise DesignError(f"DPF band {band_hz} Hz: must satisfy 0 <= low < high <= {nyq:g} Hz")
    th1, th2 = 2 * np.pi * lo * dt_s, 2 * np.pi * hi * dt_s
    gamma = gamma_of(bu)
    alpha = optimal_alpha(gamma, order - p + 1, th1, th2)
    dpf_m, m_lead = poly.symmetric_from_half(alpha)                               # eq. (6)
    dpf_p = bu[::-1] / poly.dc_gain(bu) ** 2                                      # eq. (7), z^P .. z^0
    coeffs, lead = poly.laurent_mul(dpf_m, m_lead, dpf_p, p)                      # eq. (5)
    return OptimalDpf(order=order, unacceptable_count=p, band_rad=(th1, th2), gamma=gamma,
                      alpha=alpha, coeffs=coeffs, lead=lead)


def r_on_circle(gamma: np.ndarray, alpha: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """R(theta) = gamma^T A(theta) alpha (eq. 11, 14): real by construction."""
    theta = np.asarray(theta, dtype=float)
    ci = np.cos(np.outer(theta, np.arange(gamma.size)))
    ck = np.cos(np.outer(theta, np.arange(alpha.size)))
    return 4.0 * (ci @ gamma) * (ck @ alpha)
