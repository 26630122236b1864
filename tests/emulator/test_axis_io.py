"""The machine around an axis: switch levels at their positions and the index latch, against a
brute-force count of the pulses passed (including landing exactly on a pulse and leaving it)."""

import math
import random

from emulator.axis_io import HOME_SWITCH, NEGATIVE_LIMIT, POSITIVE_LIMIT, AxisInputs
from machine.model import AxisSwitches

SW = AxisSwitches(negative_limit_mm=-8.0, positive_limit_mm=8.0, home_switch_mm=-5.0, home_switch_side="negative",
                  index_pitch_mm=5.0, index_offset_mm=1.25)


def test_switch_levels_at_and_beyond_their_positions():
    a = AxisInputs(SW, 1000.0)
    assert a.levels(0.0) == 0
    assert a.levels(-8.0) == NEGATIVE_LIMIT | HOME_SWITCH and a.levels(8.0) == POSITIVE_LIMIT
    assert a.levels(-5.0) == 0 and a.levels(-5.001) == HOME_SWITCH          # active below its edge
    above = AxisInputs(AxisSwitches(home_switch_mm=2.0, home_switch_side="positive"), 1000.0)
    assert above.levels(2.001) == HOME_SWITCH and above.levels(1.999) == 0


def test_every_index_pulse_passed_is_latched_once_at_its_exact_count():
    a = AxisInputs(SW, 1000.0)
    rng = random.Random(7)
    x, expected = 0.0, 0
    for _ in range(100000):
        nx = rng.choice([x + rng.uniform(-0.3, 0.3), x + rng.uniform(-0.3, 0.3), 1.25, -3.75])   # onto pulses too
        if nx > x:
            passed = math.floor((nx - 1.25) / 5) - math.floor((x - 1.25) / 5)
        else:
            passed = math.ceil((x - 1.25) / 5) - math.ceil((nx - 1.25) / 5)
        before = a.latches
        a.update(nx)
        assert a.latches - before == min(passed, 1), (x, nx)
        if passed:
            expected += 1
            assert a.index_seen and a.latched_count == round(a.latched_mm * 1000.0)
            assert (a.latched_mm - 1.25) / 5 == round((a.latched_mm - 1.25) / 5)
        x = nx
    assert a.latches == expected > 1000
