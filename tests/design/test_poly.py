import numpy as np
import pytest
from numpy.testing import assert_allclose

from design import poly
from machine.errors import DesignError


def test_mul_is_convolution_in_z_inverse():
    # (1 + 2 z^-1)(3 - z^-1) = 3 + 5 z^-1 - 2 z^-2
    assert_allclose(poly.mul([1, 2], [3, -1]), [3, 5, -2])


def test_add_pads_shorter_polynomial():
    assert_allclose(poly.add([1, 2, 3], [1]), [2, 2, 3])


def test_zeros_ignore_leading_delay():
    # z^-1 (1 - 0.5 z^-1) has one zero at 0.5
    assert_allclose(poly.zeros([0.0, 1.0, -0.5]), [0.5])


def test_from_zeros_round_trip_with_gain():
    zs = [0.5, -2.0, 0.3 + 0.4j, 0.3 - 0.4j]
    c = poly.from_zeros(zs, gain=3.0)
    assert c[0] == pytest.approx(3.0)
    assert_allclose(np.sort_complex(poly.zeros(c)), np.sort_complex(np.array(zs)), atol=1e-12)


def test_from_zeros_rejects_unpaired_complex_zero():
    with pytest.raises(DesignError, match="conjugation"):
        poly.from_zeros([0.3 + 0.4j])


def test_evaluate_matches_direct_sum_with_lead():
    c = np.array([1.0, -2.0, 0.5])
    z = np.exp(1j * np.linspace(0.1, 3.0, 7))
    direct = z ** 2 * (c[0] + c[1] / z + c[2] / z ** 2)
    assert_allclose(poly.evaluate(c, z, lead=2), direct, rtol=1e-13)


def test_conjugate_reversed_is_eq20_and_reflects_zeros():
    # N_u = b1 z^-1 + b2 z^-2 + b3 z^-3 -> b1 z^-2 + b2 z^-1 + b3, i.e. [b3, b2, b1]
    b = [0.0, -0.00437948, 0.04225802, 0.09618655]
    conj = poly.conjugate_reversed(b)
    assert_allclose(conj, [0.09618655, 0.04225802, -0.00437948])
    assert_allclose(np.sort(np.abs(poly.zeros(conj))), np.sort(1.0 / np.abs(poly.zeros(b))), rtol=1e-10)
    # |N_u / conj| = 1 on the unit circle (the all-pass of eq. 19)
    z = np.exp(1j * np.linspace(0.0, np.pi, 50))
    assert_allclose(np.abs(poly.evaluate(b, z) / poly.evaluate(conj, z)), 1.0, rtol=1e-12)


def test_symmetric_from_half_is_eq6_form():
    c, lead = poly.symmetric_from_half([0.25, 0.1, -0.05])
    assert lead == 2
    assert_allclose(c, [-0.05, 0.1, 0.5, 0.1, -0.05])


def test_as_poly_rejects_non_finite_and_empty():
    with pytest.raises(DesignError, match="finite"):
        poly.as_poly([1.0, float("nan")])
    with pytest.raises(DesignError, match="no coefficients"):
        poly.as_poly([])
