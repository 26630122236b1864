"""Matched ZPETC invariants on the paper's machine (eqs. 1-4, 14)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from design.analysis import frequency_grid

F = frequency_grid(1e-3, 4001)


def _r_axes(d):
    return [a.feedforward.tf(d.dt_s).freqresp(F) * a.position.closed_loop.freqresp(F) for a in d.axes]


def test_r_identical_across_axes(machine_design):
    rx, ry = _r_axes(machine_design)
    assert np.max(np.abs(rx - ry) / np.abs(rx)) < 1e-9


def test_r_is_zero_phase_and_unit_dc(machine_design):
    for r in _r_axes(machine_design):
        big = np.abs(r) > 1e-6
        assert np.max(np.abs(np.angle(r[big]))) < 1e-9
        assert r[0].real == pytest.approx(1.0, abs=1e-12)


def test_product_equals_designed_r_of_eq14(machine_design):
    designed = machine_design.feedforward.r_tf(1e-3).freqresp(F)
    for r in _r_axes(machine_design):
        assert_allclose(r, designed, rtol=1e-9, atol=1e-12)


def test_r_coefficients_symmetric(machine_design):
    r = machine_design.feedforward.r_coeffs
    assert_allclose(r, r[::-1], atol=1e-15)
    assert machine_design.feedforward.r_lead == (r.size - 1) // 2


def test_preview_is_dpf_order_plus_loop_delay(machine_design):
    n = machine_design.settings.dpf_order
    for a in machine_design.axes:
        assert a.feedforward.preview == n + 1
        assert a.position.closed_loop.is_stable()


def test_unmatched_feedforward_would_fail_the_match(machine_design):
    """Sanity of the check itself: F_x applied to T_y does not give R."""
    d = machine_design
    fx = d.axes[0].feedforward.tf(d.dt_s).freqresp(F)
    ty = d.axes[1].position.closed_loop.freqresp(F)
    rx = _r_axes(d)[0]
    assert np.max(np.abs(fx * ty - rx) / np.abs(rx)) > 1e-3


def test_bandwidths_are_reported_and_wide(machine_design):
    assert machine_design.tracking_band_r_hz > 100.0
    assert machine_design.bandwidth_r_hz > machine_design.tracking_band_r_hz
    for a in machine_design.axes:
        assert 5.0 < a.bandwidth_t_hz < machine_design.tracking_band_r_hz
