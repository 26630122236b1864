"""The DOB Q filter, eqs. (17)-(20): known answers from the paper's Case B."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from design.analysis import frequency_grid
from design.dob import design_dob
from tests import paper

# The LPF that reproduces the published Q_x, Q_y: 5th-order Butterworth, cutoff 500 rad/s.
PAPER_LPF_ORDER = 5
PAPER_LPF_CUTOFF_HZ = 500.0 / (2 * np.pi)


def _significant_digit_error(ours, published):
    return np.max(np.abs(np.asarray(ours) - published) / np.abs(published))


@pytest.mark.parametrize("axis", ["x", "y"])
def test_reproduces_published_q_to_four_significant_digits(axis, vx, vy):
    v, qn, qd = (vx, paper.Q_X_NUM, paper.Q_X_DEN) if axis == "x" else (vy, paper.Q_Y_NUM, paper.Q_Y_DEN)
    dob = design_dob(v, PAPER_LPF_ORDER, PAPER_LPF_CUTOFF_HZ, 0.9)
    assert dob.q.num.size == qn.size and dob.q.den.size == qd.size
    assert _significant_digit_error(dob.q.num, qn) < 5e-5
    assert _significant_digit_error(dob.q.den, qd) < 5e-5


def test_neighbouring_lpfs_do_not_reproduce_q(vx):
    """The pin above is specific: 2 % off in cutoff or one order off misses the published Q."""
    for order, cutoff in ((5, PAPER_LPF_CUTOFF_HZ * 1.02), (4, PAPER_LPF_CUTOFF_HZ)):
        dob = design_dob(vx, order, cutoff, 0.9)
        if dob.q.den.size == paper.Q_X_DEN.size:
            assert _significant_digit_error(dob.q.den, paper.Q_X_DEN) > 5e-4
        else:
            assert dob.q.den.size != paper.Q_X_DEN.size


def test_default_machine_file_pins_the_paper_lpf(machine):
    assert machine.design.dob_lpf_order == PAPER_LPF_ORDER
    assert machine.design.dob_lpf_cutoff_hz == pytest.approx(PAPER_LPF_CUTOFF_HZ, rel=1e-12)


def test_q_times_nominal_is_allpass_times_lowpass(vx, vy):
    f = frequency_grid(1e-3, 2001)
    for v in (vx, vy):
        dob = design_dob(v, 5, PAPER_LPF_CUTOFF_HZ, 0.9)
        qn = dob.q_times_nominal_numerator().freqresp(f)
        assert_allclose(np.abs(qn), np.abs(dob.lpf.freqresp(f)), rtol=1e-9, atol=1e-12)  # |all-pass| = 1
        assert qn[0].real == pytest.approx(1.0, abs=1e-12)                                # eq. (18), low f
        assert np.abs(qn[-1]) < 1e-6                                                       # eq. (18), high f
        assert dob.q.is_stable()


def test_conjugate_has_reciprocal_zeros(vx):
    dob = design_dob(vx, 5, PAPER_LPF_CUTOFF_HZ, 0.9)
    assert_allclose(np.sort(np.abs(np.roots(dob.conjugate))), np.sort(1 / np.abs(dob.split.unacceptable_zeros)))
