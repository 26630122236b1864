"""Jog trajectories (driver/motion/jog.py): one axis, rest to rest, within its limits; bad input refused."""

import math

import numpy as np
import pytest

from driver.motion.jog import jog_trajectory
from machine.errors import MotionCardError
from machine.model import load_machine

M = load_machine()
T = M.period_s


def _accel(ref):
    return np.abs(np.diff(ref, 2, axis=0)) / T ** 2


def test_a_jog_by_moves_one_axis_by_exactly_that_much_within_its_limits():
    traj = jog_trajectory(M, "y", [1.0, 2.0], by_mm=-7.5)
    ref = traj.ref_mm
    assert np.allclose(ref[0], [1.0, 2.0]) and np.allclose(ref[-1], [1.0, -5.5])
    assert np.all(ref[:, 0] == 1.0)                                  # the other axis is held
    lim = M.axes[1].limits
    assert np.max(np.abs(np.diff(ref[:, 1]))) / T <= 0.1 * lim.max_velocity_mm_s * (1 + 1e-9)   # default feed
    assert _accel(ref[:, 1]).max() <= lim.max_acceleration_mm_s2 * 1.001
    assert np.all(np.diff(ref[:, 1]) <= 0)                          # one direction only
    assert not traj.params["absolute"] and traj.description == "jog y by -7.5 mm at 1200 mm/min"


def test_a_jog_to_is_absolute_and_a_velocity_jog_cruises_for_its_time():
    to = jog_trajectory(M, "x", [4.0, 0.0], to_mm=-2.0, feed_mm_min=600)
    assert to.params["absolute"] and np.isclose(to.ref_mm[-1, 0], -2.0)
    vel = jog_trajectory(M, "x", [0.0, 0.0], velocity_mm_min=-300, seconds=2.0)
    v = np.diff(vel.ref_mm[:, 0]) / T
    assert np.isclose(v.min(), -5.0) and np.sum(np.isclose(v, -5.0, atol=1e-6)) * T == pytest.approx(2.0, abs=0.01)
    ramp = math.pi * 5.0 / (2 * M.axes[0].limits.max_acceleration_mm_s2)
    assert vel.ref_mm[-1, 0] == pytest.approx(-5.0 * (2.0 + ramp))


@pytest.mark.parametrize("kw, message", [
    ({}, "exactly one of --by, --to, --velocity"), ({"by_mm": 1.0, "to_mm": 2.0}, "exactly one"),
    ({"velocity_mm_min": 600.0}, "needs a duration"), ({"velocity_mm_min": 60000.0, "seconds": 1.0}, "must be in \\(0, 12000\\]"),
    ({"by_mm": 1.0, "seconds": 1.0}, "--seconds goes with --velocity"), ({"by_mm": 1.0, "feed_mm_min": -5.0}, "--feed -5"),
    ({"velocity_mm_min": 60.0, "seconds": 1.0, "feed_mm_min": 60.0}, "a velocity jog has --velocity")])
def test_bad_jogs_are_refused_by_name(kw, message):
    with pytest.raises(MotionCardError, match=message):
        jog_trajectory(M, "x", [0.0, 0.0], **kw)
    with pytest.raises(MotionCardError, match="axis 'z': the machine has x, y"):
        jog_trajectory(M, "z", [0.0, 0.0], by_mm=1.0)
