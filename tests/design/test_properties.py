"""Property tests: the design invariants hold on random stable plants with non-minimum-phase zeros."""

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from design import poly
from design.analysis import frequency_grid
from design.dob import design_dob
from design.dpf import design_dpf
from design.position import design_position
from design.stability import closed_loop_stable
from design.timing import velocity_model
from design.zpetc import design_feedforward
from machine.errors import DesignError

T = 1e-3
F = frequency_grid(T, 1501)


@st.composite
def velocity_loops(draw):
    """A stable third-order velocity loop with a leading z^-1 and at least one zero outside |z| = 1."""
    p_real = draw(st.floats(0.5, 0.95))
    r = draw(st.floats(0.05, 0.7))
    ang = draw(st.floats(0.1, 2.5))
    den = poly.from_zeros([p_real, r * np.exp(1j * ang), r * np.exp(-1j * ang)])
    z1 = draw(st.floats(1.2, 40.0)) * draw(st.sampled_from([1.0, -1.0]))
    second_nmp = draw(st.booleans())
    z2 = draw(st.floats(1.2, 40.0) if second_nmp else st.floats(-0.8, 0.8)) * (
        draw(st.sampled_from([1.0, -1.0])) if second_nmp else 1.0)
    shape = poly.from_zeros([z1, z2])
    dc = draw(st.floats(0.6, 1.2))
    num = poly.delay(shape * dc * poly.dc_gain(den) / poly.dc_gain(shape), 1)
    return velocity_model(num, den, T)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@pytest.mark.slow
@given(vx=velocity_loops(), vy=velocity_loops(), damping=st.floats(0.55, 0.85),
       extra_order=st.integers(0, 6), band_hi=st.floats(40.0, 200.0))
def test_matched_zero_phase_unit_dc_and_stable(vx, vy, damping, extra_order, band_hi):
    try:
        pos = design_position(["x", "y"], [vx, vy], damping, "balanced")
        loops = [a.closed_loop for a in pos.axes]
        p = sum(np.sum(np.abs(poly.zeros(t.num)) >= 0.9) for t in loops)
        ff = design_feedforward(["x", "y"], loops, int(p) + extra_order, (0.0, band_hi), 0.9)
    except DesignError:
        assume(False)
    # Realistic feedforwards only: with taps beyond 1e3 (the paper's machine needs < 200) float64
    # rounding in evaluating F alone approaches the 1e-9 tolerance; that is conditioning, not design.
    assume(max(np.max(np.abs(a.num)) for a in ff.axes) < 1e3)
    r = [a.tf(T).freqresp(F) * t.freqresp(F) for a, t in zip(ff.axes, loops)]
    big = np.abs(r[0]) > 1e-6
    assume(big.sum() > 10)
    # Matched and zero phase to 1e-9 relative. Where |R| is tiny, float64 rounding in evaluating F and
    # T (about 1e-14 of R(1)) dominates any relative bound, so an absolute floor of 1e-12 (100x that
    # rounding, 1e9x smaller than R(1)) is allowed on top; a design error shows up as 1e-3 or more.
    assert np.all(np.abs(r[0] - r[1]) <= 1e-9 * np.abs(r[0]) + 1e-12)
    for ri in r:
        assert np.all(np.abs(ri[big].imag) <= 1e-9 * np.abs(ri[big]) + 1e-12)
        solid = ri.real > 1e-3
        assert np.max(np.abs(np.angle(ri[solid]))) < 1e-9
        assert abs(ri[0] - 1.0) < 1e-9                                   # R(1) = 1
    for a, v in zip(pos.axes, (vx, vy)):
        assert a.closed_loop.is_stable()                                 # the closed loop is stable
        dob = design_dob(v, 5, 80.0, 0.9)
        assert dob.q.is_stable()
        # with the nominal plant the observer is transparent (R_eq = 0): stable exactly when case A is
        assert closed_loop_stable(v, a.position_gain, dob.q)
    kv = [a.velocity_gain for a in pos.axes]
    assert abs(kv[0] - kv[1]) <= 1e-9 * kv[0]


@settings(max_examples=40, deadline=None)
@given(v=velocity_loops(), cutoff=st.floats(20.0, 200.0), order=st.integers(1, 6))
def test_dob_q_times_nominal_is_unit_at_dc_and_allpass_shaped(v, cutoff, order):
    dob = design_dob(v, order, cutoff, 0.9)
    qn = dob.q_times_nominal_numerator().freqresp(F)
    # a low-cutoff, high-order filter in transfer-function form evaluates its DC gain with a
    # rounding error of about eps * sum|a| / |sum a|; allow that, no more
    cond = np.sum(np.abs(dob.q.den)) / abs(np.sum(dob.q.den))
    rounding = 64 * np.finfo(float).eps * cond
    assert abs(qn[0] - 1.0) < 1e-12 + rounding
    # the same rounding bounds the in-band magnitude (cond reached 1.3e9 for order 6 at 20 Hz, i.e.
    # 3e-7 relative); a design error is 1e-3 or more
    assert np.allclose(np.abs(qn), np.abs(dob.lpf.freqresp(F)), rtol=max(1e-7, rounding), atol=1e-10)
    assert dob.q.is_stable()


@settings(max_examples=40, deadline=None)
@given(v=velocity_loops(), order=st.integers(0, 8), hi=st.floats(30.0, 250.0))
def test_dpf_constraint_and_symmetry(v, order, hi):
    s = poly.zeros(v.num)
    bu = poly.from_zeros(s[np.abs(s) >= 0.9])
    bu = bu / poly.dc_gain(bu)
    p = bu.size - 1
    try:
        d = design_dpf(bu, p + order, (0.0, hi), T)
    except DesignError:
        assume(False)
    r, lead = poly.laurent_mul(d.coeffs, d.lead, bu, 0)
    assert np.allclose(r, r[::-1], rtol=1e-9, atol=1e-12 * np.max(np.abs(r)))   # zero phase by symmetry
    # R(1) = 1 to the rounding of summing the coefficients (random plants can need large ones)
    assert abs(np.sum(r) - 1.0) < 1e-12 + 64 * np.finfo(float).eps * np.sum(np.abs(r))
