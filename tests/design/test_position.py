import numpy as np
import pytest

from design.position import closed_loop, damping, damping_of_pole, design_position, gain_for_damping
from machine.errors import DesignError


def test_damping_of_pole_known_values():
    T = 1e-3
    s = -0.707 * 100 + 1j * 100 * np.sqrt(1 - 0.707 ** 2)
    assert damping_of_pole(np.exp(s * T), T) == pytest.approx(0.707, abs=1e-12)
    assert damping_of_pole(0.9, T) == pytest.approx(1.0)


def test_exact_gain_gives_target_damping_on_each_paper_axis(vx, vy):
    for v in (vx, vy):
        kp = gain_for_damping(v, 0.707)
        assert damping(v, kp) == pytest.approx(0.707, abs=1e-9)
        assert damping(v, kp * 0.9) > 0.707 > damping(v, kp * 1.1)   # monotone around it
        assert closed_loop(v, kp).is_stable()


def test_balanced_matching_equalises_kv_and_brackets_damping(vx, vy):
    d = design_position(["x", "y"], [vx, vy], 0.707, "balanced")
    kv = [a.velocity_gain for a in d.axes]
    assert kv[0] == pytest.approx(kv[1], rel=1e-12)
    assert d.velocity_gain == pytest.approx(kv[0])
    # the target lies between the two achieved dampings and the deviations are balanced
    dev = [a.damping - 0.707 for a in d.axes]
    assert min(dev) < 0 < max(dev)
    assert abs(dev[0]) == pytest.approx(abs(dev[1]), rel=1e-4)
    # zero-frequency gain of every closed loop is 1 (type-1 loop)
    for a in d.axes:
        assert a.closed_loop.dc_gain() == pytest.approx(1.0, rel=1e-12)


def test_min_damping_keeps_every_axis_at_or_above_target(vx, vy):
    d = design_position(["x", "y"], [vx, vy], 0.707, "min_damping")
    assert all(a.damping >= 0.707 - 1e-9 for a in d.axes)
    assert min(a.damping for a in d.axes) == pytest.approx(0.707, abs=1e-9)


def test_unmatched_design_gives_exact_damping_and_different_kv(vx, vy):
    d = design_position(["x", "y"], [vx, vy], 0.707, "none")
    assert [a.damping for a in d.axes] == pytest.approx([0.707, 0.707], abs=1e-9)
    assert d.velocity_gain is None
    assert abs(d.axes[0].velocity_gain - d.axes[1].velocity_gain) > 1.0


def test_paper_consistency_of_case_a_velocity_gain(machine_design):
    """Table I, case A at 5000 mm/min: tracking RMS 1.2028 mm = v / Kv -> Kv ~ 69 1/s.

    The matched Kv this design finds must give a following error within 30 % of that (friction and
    mismatch are absent from v / Kv)."""
    kv = machine_design.position.velocity_gain
    lag_mm = (5000.0 / 60.0) / kv
    assert lag_mm == pytest.approx(1.2028, rel=0.3)


def test_bad_inputs_raise_clear_errors(vx):
    with pytest.raises(DesignError, match="damping target"):
        gain_for_damping(vx, 1.5)
    with pytest.raises(DesignError, match="gain_matching"):
        design_position(["x"], [vx], 0.707, "loose")
