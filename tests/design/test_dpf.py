"""Eq. (8) in closed form against a generic constrained least-squares solution."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from design import poly
from design.dpf import _quadrature, conditioning, design_dpf, gamma_of, gram_matrices, optimal_alpha, r_on_circle
from machine.errors import DesignError
from tests import paper
from tests.design.dpf_reference import reference_dpf


def _bu():
    ux = paper.V_X_NUM[1:] / paper.V_X_NUM.sum()
    uy = paper.V_Y_NUM[1:] / paper.V_Y_NUM.sum()
    return poly.mul(ux, uy)


def generic_constrained_lstsq(gamma, n_free, th1, th2, points=40001):
    """min int (1 - R)^2 s.t. R(1) = 1, by dense quadrature and the KKT system (independent of eq. 8)."""
    th = np.linspace(th1, th2, points)
    w = np.full(points, (th2 - th1) / (points - 1))
    w[0] *= 0.5
    w[-1] *= 0.5                                     # trapezoid weights
    basis = np.stack([2 * np.cos(k * th) for k in range(n_free)], axis=1)      # DPF_M columns
    g = 2 * np.cos(np.outer(th, np.arange(gamma.size))) @ gamma               # sum gamma_i 2 cos(i th)
    x = basis * g[:, None]
    h = x.T @ (x * w[:, None])
    f = x.T @ w
    c = np.full(n_free, 2.0)
    kkt = np.block([[2 * h, c[:, None]], [c[None, :], np.zeros((1, 1))]])
    sol = np.linalg.solve(kkt, np.concatenate([2 * f, [1.0]]))
    return sol[:n_free]


def _cost_and_response(gamma, alpha, th1, th2, points=20001):
    th = np.linspace(th1, th2, points)
    r = r_on_circle(gamma, alpha, th)
    return np.trapezoid((1 - r) ** 2, th) / (2 * np.pi), r


@pytest.mark.parametrize("order,band_hz", [(4, (0.0, 100.0)), (6, (0.0, 100.0)), (8, (0.0, 150.0)),
                                           (10, (0.0, 150.0)), (10, (20.0, 200.0)), (12, (0.0, 250.0))])
def test_closed_form_eq8_matches_generic_solution(order, band_hz):
    gamma = gamma_of(_bu())
    th1, th2 = (2 * np.pi * f * 1e-3 for f in band_hz)
    n_free = order - 4 + 1
    closed = optimal_alpha(gamma, n_free, th1, th2)
    generic = generic_constrained_lstsq(gamma, n_free, th1, th2)
    # both meet the constraint R(1) = beta^T alpha = 1 (eq. 10)
    assert 2 * closed.sum() == pytest.approx(1.0, abs=1e-12)
    assert 2 * generic.sum() == pytest.approx(1.0, abs=1e-9)
    # the closed form is at least as good as the generic optimum, and gives the same response
    j_closed, r_closed = _cost_and_response(gamma, closed, th1, th2)
    j_generic, r_generic = _cost_and_response(gamma, generic, th1, th2)
    assert j_closed <= j_generic * (1 + 1e-6) + 1e-15
    assert_allclose(r_closed, r_generic, atol=2e-6)
    # where the Gram matrix is well conditioned the coefficients themselves agree
    a1, _ = gram_matrices(gamma, n_free, th1, th2)
    if np.linalg.cond(a1) < 1e8:
        assert_allclose(closed, generic, rtol=1e-6, atol=1e-9)


def test_generic_check_can_fail_on_a_wrong_solution():
    """The comparison above is not vacuous: a perturbed alpha is measurably worse."""
    gamma = gamma_of(_bu())
    th2 = 2 * np.pi * 0.1
    closed = optimal_alpha(gamma, 3, 0.0, th2)
    wrong = closed + np.array([1e-3, -1e-3, 0.0])
    assert _cost_and_response(gamma, wrong, 0.0, th2)[0] > 10 * _cost_and_response(gamma, closed, 0.0, th2)[0]


def test_gamma_reproduces_bu_times_reversed():
    bu = _bu()
    gamma = gamma_of(bu)
    th = np.linspace(0, np.pi, 33)
    z = np.exp(1j * th)
    direct = poly.evaluate(bu, z) * poly.evaluate(bu, 1 / z) / poly.dc_gain(bu) ** 2
    via_gamma = 2 * np.cos(np.outer(th, np.arange(gamma.size))) @ gamma
    assert_allclose(via_gamma, direct.real, rtol=1e-12, atol=1e-15)
    assert_allclose(direct.imag, 0.0, atol=1e-15)


def test_dpf_laurent_form_agrees_with_eq11_form_and_unit_dc():
    bu = _bu()
    d = design_dpf(bu, 10, (0.0, 150.0), 1e-3)
    assert d.lead == 10 and d.coeffs.size == 10 + (10 - 4) + 1
    th = np.linspace(0, np.pi, 101)
    z = np.exp(1j * th)
    r = poly.evaluate(d.coeffs, z, d.lead) * poly.evaluate(bu, z)
    assert_allclose(r.real, r_on_circle(d.gamma, d.alpha, th), rtol=1e-10, atol=1e-12)
    assert r_on_circle(d.gamma, d.alpha, np.array([0.0]))[0] == pytest.approx(1.0, abs=1e-12)


def test_wider_band_widens_accurate_tracking():
    bu = _bu()
    th = np.linspace(0, np.pi, 20001)

    def band(hi):
        d = design_dpf(bu, 10, (0.0, hi), 1e-3)
        err = np.abs(1 - r_on_circle(d.gamma, d.alpha, th))
        return th[np.argmax(err > 0.01)]
    assert band(150.0) > band(50.0)


def test_order_below_unacceptable_count_is_refused():
    with pytest.raises(DesignError, match="DPF order 3"):
        design_dpf(_bu(), 3, (0.0, 100.0), 1e-3)
    with pytest.raises(DesignError, match="band"):
        design_dpf(_bu(), 10, (100.0, 50.0), 1e-3)


# --- the solve against eq. (8) in 60 digits: a property of the result, whatever the BLAS kernel ---

REFERENCE_CASES = [(6, (0.0, 100.0)), (8, (0.0, 150.0)), (10, (0.0, 150.0)), (10, (20.0, 200.0)),
                   (12, (0.0, 250.0)), (20, (0.0, 450.0)), (16, (0.0, 500.0))]


@pytest.mark.parametrize("order,band_hz", [pytest.param(*c, marks=pytest.mark.slow) if c[0] >= 16 else c
                                           for c in REFERENCE_CASES])     # the two longest: not in the fast subset
def test_alpha_is_eq8_solved_in_60_digits_and_its_cost_is_the_optimum(order, band_hz):
    """eq. (8) through A_1 in double precision missed this by 2-3 % (cond A_1 3.3e14 at N = 10,
    0-150 Hz), a different alpha for each OpenBLAS kernel, at 4.7-8.4 times the optimum's cost;
    measured now: <= 2.5e-10 of the largest coefficient, cost within 2.4e-9 of the optimum."""
    gamma = gamma_of(_bu())
    th1, th2 = (2 * np.pi * f * 1e-3 for f in band_hz)
    n_free = order - 4 + 1
    alpha = optimal_alpha(gamma, n_free, th1, th2)
    ref = reference_dpf(gamma, n_free, th1, th2)
    assert np.max(np.abs(alpha - ref.alpha)) <= 1e-8 * np.max(np.abs(ref.alpha))
    assert ref.cost(alpha) - ref.optimum <= 1e-6 * ref.optimum + 1e-30


def test_a_perturbed_alpha_fails_the_reference_check():
    """The check above can fail: alpha moved along A_1's weakest direction by 1e-3 of its size costs
    nearly nothing in double precision but is refused by both assertions."""
    gamma = gamma_of(_bu())
    th2 = 2 * np.pi * 0.15
    alpha = optimal_alpha(gamma, 7, 0.0, th2)
    a1, _ = gram_matrices(gamma, 7, 0.0, th2)
    weakest = np.linalg.eigh(a1)[1][:, 0]
    weakest -= weakest.mean()                                    # keep beta^T alpha = 1
    moved = alpha + 1e-3 * np.max(np.abs(alpha)) * weakest / np.max(np.abs(weakest))
    ref = reference_dpf(gamma, 7, 0.0, th2)
    assert np.max(np.abs(moved - ref.alpha)) > 1e-8 * np.max(np.abs(ref.alpha))
    assert ref.cost(moved) - ref.optimum > 1e-6 * ref.optimum


def test_the_solve_is_conditioned_like_the_problem_not_like_a1():
    gamma = gamma_of(_bu())
    cond_a1, cond_ls = conditioning(gamma, 7, 0.0, 2 * np.pi * 0.15)        # the paper's settings
    assert cond_a1 > 1e13 and cond_ls < 10                                   # 3.3e14 and 4.6
    for order, band_hz in REFERENCE_CASES:
        th1, th2 = (2 * np.pi * f * 1e-3 for f in band_hz)
        assert conditioning(gamma, order - 3, th1, th2)[1] < 1e3


def test_the_quadrature_integrates_every_cosine_of_the_cost_exactly():
    """(1 - R)^2 holds cosines up to 2 N; the rule must integrate them to rounding, up to Nyquist."""
    for order, (th1, th2) in ((10, (0.0, 0.15 * 2 * np.pi)), (30, (0.0, np.pi)), (30, (0.3, 2.9))):
        nodes, weights = _quadrature(order, th1, th2)
        m = np.arange(2 * order + 1)
        by_rule = np.cos(np.outer(m, nodes)) @ weights * 2 * np.pi
        exact = np.array([th2 - th1] + [(np.sin(k * th2) - np.sin(k * th1)) / k for k in m[1:]])
        assert_allclose(by_rule, exact, rtol=0, atol=1e-13)        # rounding: ~100 nodes x eps x pi
    # and it can fail: a third of the nodes leaves the highest cosine of the full band unintegrated
    x, w = np.polynomial.legendre.leggauss(_quadrature(30, 0.0, np.pi)[0].size // 3)
    half = np.cos(60 * (x + 1) * np.pi / 2) @ w * np.pi / 2
    assert abs(half - np.sin(60 * np.pi) / 60) > 1e-6


def test_the_packaged_machines_dpf_is_its_own_eq8_optimum():
    """The guard for every CPU: the DPF the design hands to case C is eq. (8)'s optimum of its own
    unacceptable zeros, to 1e-8 (a last-bit change in gamma moves alpha by ~1e-10)."""
    for name, dpf in _packaged_dpfs().items():
        if "tuned" not in name:
            ref = reference_dpf(dpf.gamma, dpf.alpha.size, *dpf.band_rad)
            assert np.max(np.abs(dpf.alpha - ref.alpha)) <= 1e-8 * np.max(np.abs(ref.alpha)), name


def test_the_twins_tuned_dpf_is_its_eq8_optimum_to_what_its_conditioning_allows():
    """Case CCFT's DPF (0-100 Hz) is worse conditioned (cond A_1 1.5e16): from data rounded to double
    no solve can place alpha closer than about sqrt(cond A_1) eps of its size (one ulp of gamma
    moves the exact optimum by 5.4e-9 of it). Measured: 1.3e-8, 0.48 of that bound; numpy's
    Chebyshev.convert in place of _chebyshev_in_cos gave 7e-8 and fails it."""
    dpf = _packaged_dpfs()["dyna1007-twin tuned"]
    cond_a1, _ = conditioning(dpf.gamma, dpf.alpha.size, *dpf.band_rad)
    ref = reference_dpf(dpf.gamma, dpf.alpha.size, *dpf.band_rad)
    bound = np.sqrt(cond_a1) * np.finfo(float).eps * np.max(np.abs(ref.alpha))
    assert np.max(np.abs(dpf.alpha - ref.alpha)) <= bound


def _packaged_dpfs() -> dict:
    """name -> OptimalDpf of the packaged machines: each design's, and a tuned design's (case CCFT)."""
    from design.machine_design import design_machine
    from machine.model import load_machine
    dpfs = {}
    for name in ("dyna1007", "dyna1007-twin"):
        md = design_machine(load_machine(name))
        dpfs[name] = md.feedforward.dpf
        if md.tuned is not None:
            dpfs[f"{name} tuned"] = md.tuned.feedforward.dpf
    assert set(dpfs) == {"dyna1007", "dyna1007-twin", "dyna1007-twin tuned"}
    return dpfs
