import numpy as np
import pytest
from numpy.testing import assert_allclose

from design import poly
from design.timing import loop_model, velocity_from_positions, velocity_model
from design.zeros import split_zeros
from machine.errors import DesignError
from tests import paper

T = 1e-3


def test_loop_model_is_T_V_over_integrator_pointwise():
    v = velocity_model(paper.V_X_NUM, paper.V_X_DEN, T)
    p = loop_model(v)
    f = np.linspace(1.0, 499.0, 41)
    z = np.exp(1j * 2 * np.pi * f * T)
    assert_allclose(p.freqresp(f), T * v.freqresp(f) / (1 - 1 / z), rtol=1e-12)


def test_loop_model_integrates_velocity_with_no_extra_delay():
    v = velocity_model(paper.V_Y_NUM, paper.V_Y_DEN, T)
    u = np.cos(np.arange(300) * 0.05) * 40.0
    pos = loop_model(v).simulate(u)
    assert_allclose(velocity_from_positions(pos, T), v.simulate(u), rtol=1e-10, atol=1e-9)
    assert pos[0] == 0.0            # V has a leading z^-1: u_0 moves nothing at sample 0
    assert pos[1] != 0.0            # ... and something at sample 1 (no extra delay)


def test_split_of_paper_vx_has_two_unacceptable_zeros():
    s = split_zeros(paper.V_X_NUM, 0.9)
    assert s.delay == 1
    assert s.acceptable_zeros.size == 0
    assert_allclose(np.sort(s.unacceptable_zeros.real), [-1.90146655, 11.55056188], rtol=1e-6)
    assert poly.dc_gain(s.unacceptable) == pytest.approx(1.0)
    assert_allclose(s.recombined()[:4], paper.V_X_NUM, atol=1e-15)


def test_split_radius_threshold_moves_stable_zeros():
    num = poly.delay(poly.from_zeros([0.5, 0.95, 3.0]), 1)
    default = split_zeros(num)          # radius 0.9: 0.95 is nearly unstable -> unacceptable
    assert_allclose(np.sort(default.acceptable_zeros.real), [0.5])
    assert_allclose(np.sort(default.unacceptable_zeros.real), [0.95, 3.0])
    loose = split_zeros(num, radius=0.99)
    assert_allclose(np.sort(loose.acceptable_zeros.real), [0.5, 0.95])
    assert loose.acceptable[0] == 1.0   # monic


def test_split_refuses_zero_at_one_and_bad_radius():
    with pytest.raises(DesignError, match="zero DC gain"):
        split_zeros(poly.delay(poly.from_zeros([1.0, 2.0]), 1))
    with pytest.raises(DesignError, match="radius"):
        split_zeros(paper.V_X_NUM, 1.5)
