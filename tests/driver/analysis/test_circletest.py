"""The circular-test diagnostics recover known errors of synthetic circles within 5 %."""

import math

import numpy as np
import pytest

from driver.analysis.circletest import analyze_direction, bidirectional, diagnose, lsq_circle

R = 30.0
FEED = 5000.0
OMEGA = FEED / 60.0 / R
C = np.array([-30.0, 0.0])


def synthetic(direction, scale_x=0.0, scale_y=0.0, alpha=0.0, tau_x=0.0, tau_y=0.0, spike_um=0.0, n=20000,
              noise_um=0.0, seed=1):
    sign = 1.0 if direction == "ccw" else -1.0
    phi = sign * np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    w = sign * OMEGA
    x = R * np.cos(phi - w * tau_x) * (1 + scale_x)
    y = R * np.sin(phi - w * tau_y) * (1 + scale_y)
    x = x + alpha * y
    p = np.column_stack([x, y])
    if spike_um:
        th = np.degrees(np.arctan2(p[:, 1], p[:, 0])) % 360
        bump = np.zeros(n)
        for q in (0, 90, 180, 270):
            after = sign * ((th - q + 180) % 360 - 180)              # degrees travelled past the quadrant
            a = np.maximum(after, 0.0)
            bump += np.where(after > 0, spike_um * 1e-3 * np.exp(-a / 1.5) * (1 - np.exp(-a / 0.2)), 0)
        p = p * (1 + bump / R)[:, None]
    if noise_um:
        p = p + np.random.default_rng(seed).normal(0, noise_um * 1e-3, p.shape)
    return p + C


def test_lsq_circle_finds_centre_and_radius():
    p = synthetic("ccw") + np.array([0.012, -0.007])
    c, r = lsq_circle(p)
    assert np.allclose(c, C + [0.012, -0.007], atol=1e-9) and r == pytest.approx(R, abs=1e-9)


def test_scaling_mismatch_ppm():
    p = synthetic("ccw", scale_x=200e-6, scale_y=-100e-6)
    d = diagnose([analyze_direction(p, C, R, "ccw")], R, FEED)
    assert d.scaling_mismatch_ppm == pytest.approx(300.0, rel=0.05)


def test_ellipse_amplitude_and_axis():
    p = synthetic("ccw", scale_x=400e-6)
    res = analyze_direction(p, C, R, "ccw")
    d = diagnose([res], R, FEED)
    assert d.ellipse_um == pytest.approx(R * 400e-6 / 2 * 1e3, rel=0.05)
    assert min(d.ellipse_axis_deg, 180 - d.ellipse_axis_deg) < 1.0       # major axis along x
    assert res.circular_deviation_G_um == pytest.approx(R * 400e-6 * 1e3, rel=0.05)


def test_squareness_and_servo_mismatch_separate_with_both_directions():
    alpha, dtau = 50e-6, 1e-3
    ccw = synthetic("ccw", alpha=alpha, tau_x=dtau)
    cw = synthetic("cw", alpha=alpha, tau_x=dtau)
    d = diagnose([analyze_direction(ccw, C, R, "ccw"), analyze_direction(cw, C, R, "cw")], R, FEED)
    assert d.separable
    assert d.squareness_um_per_m == pytest.approx(50.0, rel=0.05)
    assert d.servo_mismatch_ms == pytest.approx(1.0, rel=0.05)


def test_one_direction_reports_the_ambiguity():
    d = diagnose([analyze_direction(synthetic("ccw", tau_x=1e-3), C, R, "ccw")], R, FEED)
    assert not d.separable and "one direction" in d.note
    assert d.servo_mismatch_ms == pytest.approx(1.0, rel=0.05)


def test_reversal_spikes_um():
    p = synthetic("ccw", spike_um=8.0, scale_x=100e-6, noise_um=0.05)
    res = analyze_direction(p, C, R, "ccw")
    truth = max(8.0 * math.exp(-a / 1.5) * (1 - math.exp(-a / 0.2)) for a in np.linspace(0, 5, 5001))
    assert set(res.reversal_spikes_um) == {"0", "90", "180", "270"}
    for v in res.reversal_spikes_um.values():
        assert v == pytest.approx(truth, rel=0.05)
    d = diagnose([res], R, FEED)
    assert d.scaling_mismatch_ppm == pytest.approx(100.0, rel=0.05)      # spikes do not bias the fit


def test_radial_deviation_and_hysteresis():
    ccw = synthetic("ccw", tau_x=0.5e-3)
    cw = synthetic("cw", tau_x=0.5e-3)
    r_ccw = analyze_direction(ccw, C, R, "ccw")
    amp = R * OMEGA * 0.5e-3 / 2 * 1e3
    assert r_ccw.radial_deviation_F_max_um == pytest.approx(amp, rel=0.05)
    assert r_ccw.radial_deviation_F_min_um == pytest.approx(-amp, rel=0.05)
    b = bidirectional(ccw, cw, C, R)
    assert b["hysteresis_H_um"] == pytest.approx(2 * amp, rel=0.05)
    assert b["circular_deviation_Gb_um"] == pytest.approx(2 * amp, rel=0.05)
