"""Section III stability of the DOB loop, and the robustness margins."""

import numpy as np

from design import poly
from design.dob import design_dob
from design.stability import closed_loop_stable, margins, observer_char_poly
from tests.design.test_dob import PAPER_LPF_CUTOFF_HZ


def test_nominal_plant_makes_equivalent_plant_vanish(vx):
    dob = design_dob(vx, 5, PAPER_LPF_CUTOFF_HZ, 0.9)
    # R_eq = D_n N / D - N_n = 0 for N/D = N_n/D_n, so S's characteristic polynomial is Q_d D
    cp = observer_char_poly(dob.q, vx, vx.num, vx.den)
    assert np.allclose(poly.trim(cp, 1e-15), poly.mul(dob.q.den, vx.den), atol=1e-14)


def test_margins_bracket_a_stability_boundary(machine_design):
    for a in machine_design.axes:
        for q, m in ((None, a.margins_case_a), (a.dob.q, a.margins_case_b)):
            kp = a.position.position_gain
            assert m.stable and m.gain_high > 1.0 and m.delay_samples >= 1
            assert closed_loop_stable(a.velocity, kp, q, gain=m.gain_high * 0.999)
            assert not closed_loop_stable(a.velocity, kp, q, gain=m.gain_high * 1.01)
            assert closed_loop_stable(a.velocity, kp, q, extra_delay=m.delay_samples)
            assert not closed_loop_stable(a.velocity, kp, q, extra_delay=m.delay_samples + 1)


def test_dob_trades_robustness_for_disturbance_rejection(machine_design):
    for a in machine_design.axes:
        assert a.margins_case_b.gain_high < a.margins_case_a.gain_high
        assert a.margins_case_b.delay_samples < a.margins_case_a.delay_samples


def test_lower_dob_cutoff_is_more_robust(vx, machine_design):
    kp = machine_design.axes[0].position.position_gain
    fast = margins(vx, kp, design_dob(vx, 5, 150.0, 0.9).q)
    slow = margins(vx, kp, design_dob(vx, 5, 30.0, 0.9).q)
    # dead time is what a fast observer cannot stand (its gain margin stays near 2 either way)
    assert slow.delay_samples > fast.delay_samples
    assert 1.5 < fast.gain_high < 2.5 and 1.5 < slow.gain_high < 2.5
