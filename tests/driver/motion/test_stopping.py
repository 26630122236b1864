"""The controlled stop's reference (driver/motion/stopping.py): along the path, within every axis's
acceleration limit, at rest at the end, and refused for bad input."""

import math

import numpy as np
import pytest

from driver.motion.stopping import controlled_stop
from driver.motion.trajectory import circle_test
from machine.errors import MotionCardError
from machine.model import load_machine

M = load_machine()
T = M.period_s
LIMITS = [a.limits.max_acceleration_mm_s2 for a in M.axes]


def _circle(feed=5000.0, radius=30.0):
    traj = circle_test(M, radius, feed)
    return traj, traj.circle


def test_a_stop_at_full_feed_stays_on_the_circle_within_the_limits_and_ends_at_rest():
    traj, circle = _circle()
    k = traj.ticks // 2
    plan = controlled_stop(traj.ref_mm, k, T, LIMITS, hold_ticks=50)
    ref = plan.ref_mm
    assert np.allclose(ref[0], traj.ref_mm[k])                         # it starts where the reference is
    assert np.max(np.abs(circle.signed_error(ref))) < 1e-4             # on the path (linear interpolation: < 0.1 um)
    path = np.vstack([traj.ref_mm[k - 1], ref])
    accel = np.abs(np.diff(path, 2, axis=0)) / T ** 2
    assert np.all(accel.max(axis=0) <= LIMITS) and np.allclose(accel.max(axis=0), plan.peak_accel_mm_s2)
    assert np.all(np.abs(np.diff(ref[-51:], axis=0)) == 0.0)           # at rest for the hold
    v = np.linalg.norm(traj.ref_mm[k] - traj.ref_mm[k - 1]) / T        # 83.3 mm/s
    travelled = np.sum(np.linalg.norm(np.diff(ref, axis=0), axis=1))
    # raised-cosine rate: the path travelled is v t_s / 2, t_s at least what braking needs
    assert travelled == pytest.approx(v * plan.ramp_s / 2, rel=0.02)
    assert plan.ramp_s >= math.pi * v / (2 * max(LIMITS)) * 0.99
    assert plan.source_ticks[0] == k and plan.source_ticks[-1] == round(k + travelled / (v * T))


def test_lower_limits_make_a_longer_stop_and_a_stop_at_rest_is_short():
    traj, _ = _circle()
    k = traj.ticks // 2
    fast = controlled_stop(traj.ref_mm, k, T, LIMITS)
    slow = controlled_stop(traj.ref_mm, k, T, [a / 4 for a in LIMITS])
    assert slow.ramp_s > 3 * fast.ramp_s
    still = np.zeros((100, 2))
    assert controlled_stop(still, 50, T, LIMITS).ramp_s == pytest.approx(0.005)


def test_a_stop_near_the_end_rests_at_the_last_point():
    traj, _ = _circle()
    plan = controlled_stop(traj.ref_mm, traj.ticks - 3, T, LIMITS)
    assert np.allclose(plan.ref_mm[-1], traj.ref_mm[-1])


@pytest.mark.parametrize("tick, limits, message", [
    (-1, LIMITS, "must be in"), (10 ** 6, LIMITS, "must be in"), (5, [2000.0], "one per axis"),
    (5, [2000.0, 0.0], "each > 0")])
def test_bad_input_is_refused_by_name(tick, limits, message):
    traj, _ = _circle()
    with pytest.raises(MotionCardError, match=message):
        controlled_stop(traj.ref_mm, tick, T, limits)
