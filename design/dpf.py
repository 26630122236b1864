"""The optimal zero-phase digital pre-filter, eqs. (5)-(14), with eq. (8) in closed form.

Given the product B_u of all unacceptable zero polynomials (unit DC gain), the filter is

    DPF = DPF_M * DPF_P,   DPF_P = B_u(z) / B_u(1)^2                               (5), (7)
    DPF_M = sum_{k=0}^{N-P} alpha_k (z^k + z^-k)                                   (6)
    R = DPF B_u(z^-1) = (sum_k alpha_k (z^k + z^-k)) (sum_{i=0}^{P} gamma_i (z^i + z^-i))   (14)

On the unit circle R(theta) = gamma^T A(theta) alpha with A[i, k] = 4 cos(i theta) cos(k theta)
(eq. 11). alpha minimises (1/2 pi) int_{theta_1}^{theta_2} (1 - R)^2 d theta subject to
R(1) = beta^T alpha = 1 (eq. 10); the Lagrange solution is eq. (8) with the Gram matrices A_1 (12)
and A_2 (13). ``gram_matrices`` evaluates both exactly (sums of int cos(m theta) d theta), but
``optimal_alpha`` finds the same minimiser without solving with A_1, which is too badly conditioned
for double precision at the paper's settings (its docstring says why and how).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from machine.errors import DesignError

from . import poly


@dataclass(frozen=True, eq=False)
class OptimalDpf:
    """The optimal digital pre-filter of eqs. (5)-(13): its order N, the unacceptable zeros P it
    compensates, the band it is optimal over and its coefficients.
    """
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
    """Eq. (8)'s minimiser alpha, computed without forming the Gram matrix A_1.

    Eq. (8) is the Lagrange solution of min (1/2 pi) int_{th1}^{th2} (1 - R)^2 s.t. beta^T alpha = 1
    (eq. 10). Solved as written, through A_1 (eq. 12), it is hopeless for the paper's band: A_1 is
    the Gram matrix of the functions G(theta) cos(k theta) on a short arc, where they are almost
    dependent (cond A_1 = 3.3e14 for N = 10, P = 4, 0-150 Hz; its smallest singular value is at the
    level of A_1's own rounding), and each BLAS kernel returned a different alpha, 2-3 % from the
    optimum and from each other. Their costs, evaluated in 60 digits, were 4.7 to 8.4 times the
    optimum of 5.8e-18: a difference the quadratic form cannot resolve in double precision.

    Here the same integral is taken by Gauss-Legendre quadrature (exact to rounding for this trig
    polynomial) and minimised as a least-squares problem, not through its normal equations, in a
    basis that is well conditioned on the band: DPF_M(theta) = sum_j c_j T_j(u), Chebyshev
    polynomials of u, the affine map of x = cos theta from [cos th2, cos th1] onto [-1, 1]
    (cos k theta = T_k(x), so this spans the same space as eq. 6). The constraint DPF_M(0) = 1 is
    eliminated by a Householder reflection, and c is mapped back to eq. (6)'s alpha exactly in
    form (a Chebyshev series in x). The least-squares matrix has condition 4.6 for the case above
    (``conditioning``). alpha agrees with eq. (8) solved in 60-digit arithmetic to 2.5e-10 of its
    largest coefficient, and its cost is the optimum's to 2.4e-9 (tests/design/test_dpf.py). That
    is what the rounding of the data (cos at the nodes) allows: the map from R on the band to the
    coefficients has condition sqrt(cond A_1). The BLAS kernels now agree to 4e-10 in alpha.
    """
    reduced = _reduced_problem(gamma, n_free, th1, th2)
    y = np.zeros(0)
    if n_free > 1:
        y, _, rank, _ = np.linalg.lstsq(reduced.matrix, reduced.rhs, rcond=None)
        if rank < n_free - 1:
            raise DesignError(f"DPF least squares is rank deficient ({rank} of {n_free - 1}) for "
                              f"{reduced.order} taps over [{th1:.4g}, {th2:.4g}] rad: widen the band or "
                              f"lower the DPF order")
    hy = np.concatenate([[reduced.y0], y])
    v = reduced.reflector
    c = hy - 2.0 * v * (v @ hy)                                             # H [y0, y]
    alpha = 0.5 * _chebyshev_in_cos(c, reduced.x_lo, reduced.x_hi)          # DPF_M = sum 2 alpha_k T_k(x)
    # remove the rounding left in the constraint so that R(1) = 1 holds to machine precision
    # (a shift along beta, O(eps) in size)
    beta = np.full(n_free, 2.0)                                                    # eq. (10)
    return alpha + (1.0 - beta @ alpha) / (beta @ beta) * beta


def conditioning(gamma: np.ndarray, n_free: int, th1: float, th2: float) -> tuple[float, float]:
    """(cond A_1, cond of the least squares ``optimal_alpha`` solves), 2-norm condition numbers.

    The first is what eq. (8) as written inverts; the second what the solve here depends on.
    """
    a1, _ = gram_matrices(np.asarray(gamma, dtype=float), n_free, th1, th2)
    reduced = _reduced_problem(gamma, n_free, th1, th2)
    ls = float(np.linalg.cond(reduced.matrix)) if n_free > 1 else 1.0
    return float(np.linalg.cond(a1)), ls


@dataclass(frozen=True, eq=False)
class _Reduced:
    """min |matrix y - rhs| over y; then c = H [y0, y] with H = I - 2 v v^T meets DPF_M(0) = 1."""
    matrix: np.ndarray
    rhs: np.ndarray
    reflector: np.ndarray       # v
    y0: float
    x_lo: float                 # cos th2
    x_hi: float                 # cos th1
    order: int                  # N


def _reduced_problem(gamma: np.ndarray, n_free: int, th1: float, th2: float) -> _Reduced:
    gamma = np.asarray(gamma, dtype=float)
    p = gamma.size - 1
    order = n_free - 1 + p
    x_lo, x_hi = math.cos(th2), math.cos(th1)
    nodes, weights = _quadrature(order, th1, th2)
    g = 2.0 * np.cos(np.outer(nodes, np.arange(p + 1))) @ gamma           # B_u B_u(z^-1) / B_u(1)^2
    root_w = np.sqrt(weights)
    a = _band_chebyshev(nodes, n_free, x_lo, x_hi) * (g * root_w)[:, None]   # R = a c on the nodes
    r0 = _band_chebyshev(np.array([0.0]), n_free, x_lo, x_hi)[0]            # DPF_M(theta = 0) = r0 c
    # H r0 = -s |r0| e_1, so r0 c = 1 fixes y0 = -s / |r0| and y is free
    norm = float(np.linalg.norm(r0))
    sign = 1.0 if r0[0] >= 0.0 else -1.0
    v = r0.copy()
    v[0] += sign * norm
    v /= np.linalg.norm(v)
    ah = a - 2.0 * np.outer(a @ v, v)                                      # a H
    y0 = -sign / norm
    return _Reduced(matrix=ah[:, 1:], rhs=root_w - ah[:, 0] * y0, reflector=v, y0=y0,
                    x_lo=x_lo, x_hi=x_hi, order=order)


def _quadrature(order: int, th1: float, th2: float) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights / (2 pi) on [th1, th2], exact to rounding for (1 - R)^2.

    (1 - R)^2 is a cosine polynomial of degree 2 N; on a half-width h the rule's error falls like
    (e N h / n)^(2 n), so n = e N h + N + 20 nodes leave it below 1e-20 up to the Nyquist band.
    """
    half = 0.5 * (th2 - th1)
    n = int(math.ceil(math.e * order * half)) + order + 20
    x, w = np.polynomial.legendre.leggauss(n)
    return th1 + half * (x + 1.0), w * half / (2.0 * np.pi)


def _band_chebyshev(theta: np.ndarray, n: int, x_lo: float, x_hi: float) -> np.ndarray:
    """T_j(u), j < n, at u = (2 cos theta - x_lo - x_hi) / (x_hi - x_lo): columns per j."""
    u = (2.0 * np.cos(theta) - (x_lo + x_hi)) / (x_hi - x_lo)
    t = np.empty((theta.size, n))
    t[:, 0] = 1.0
    if n > 1:
        t[:, 1] = u
    for j in range(2, n):
        t[:, j] = 2.0 * u * t[:, j - 1] - t[:, j - 2]
    return t


def _chebyshev_in_cos(c: np.ndarray, x_lo: float, x_hi: float) -> np.ndarray:
    """sum_j c_j T_j(s x + o) as a Chebyshev series in x (coefficients of T_k(x) = cos k theta).

    numpy's ``Chebyshev(c, domain=[x_lo, x_hi]).convert()`` is the same map, but loses more on a
    narrow band: 7e-8 of the twin's tuned 0-100 Hz alpha against 1.3e-8 by this recurrence, where
    the data's own rounding allows 2.7e-8 (tests/design/test_dpf.py)."""
    n = c.size
    s = 2.0 / (x_hi - x_lo)
    o = -(x_lo + x_hi) / (x_hi - x_lo)
    prev = np.zeros(n)
    prev[0] = 1.0                                                            # T_0(u) = 1
    out = c[0] * prev
    if n == 1:
        return out
    cur = s * _times_x(prev)
    cur[0] += o                                                              # T_1(u) = s x + o
    out = out + c[1] * cur
    for j in range(2, n):                                                    # T_j = 2 u T_{j-1} - T_{j-2}
        prev, cur = cur, 2.0 * s * _times_x(cur) + 2.0 * o * cur - prev
        out = out + c[j] * cur
    return out


def _times_x(p: np.ndarray) -> np.ndarray:
    """x times a Chebyshev series (x T_0 = T_1, x T_k = (T_{k+1} + T_{k-1}) / 2), same length."""
    out = np.zeros(p.size)
    out[1:] += 0.5 * p[:-1]
    if p.size > 1:
        out[1] += 0.5 * p[0]
    out[:-1] += 0.5 * p[1:]
    return out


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
