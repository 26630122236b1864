"""MotionCard over the real protocol to an in-process emulator, on a simulated clock."""

import dataclasses

import pytest

from driver.card.motion_card import FeedbackStatus
from driver.protocol.ids import EmcyCode, NmtState, StatusWord
from machine.model import load_machine
from tests.helpers import Rig, ideal


def test_start_reaches_operational_and_feedback_is_fresh():
    rig = Rig()
    rig.start()
    assert rig.card.all_in_state(NmtState.OPERATIONAL)
    for _ in range(10):
        assert rig.cycle() is FeedbackStatus.FRESH
    assert rig.card.fresh == [True, True]
    assert all(fb.echo == rig.card.cycle for fb in rig.backend.feedback)


def test_volts_move_the_axis_and_mm_follow_counts():
    rig = Rig(ideal(load_machine(), encoder_quantization=True))
    rig.start()
    for _ in range(200):
        rig.cycle([1.0, -0.5])
    x, y = rig.card.position_mm
    assert x > 0 > y
    assert rig.card.counts[0] / rig.machine.axes[0].counts_per_mm == x


def test_exact_positions_with_quantization_off():
    rig = Rig(ideal())
    rig.start()
    for _ in range(50):
        rig.cycle([0.3, 0.3])
    assert all(fb.has_exact for fb in rig.backend.feedback)
    assert rig.card.position_mm[0] == rig.emulator.nodes[0].plant.measured_mm


def test_clamping_is_counted_and_nan_is_zero():
    rig = Rig()
    rig.start()
    assert rig.card.write_volts(0, 25.0) == rig.machine.axes[0].dac.max_code
    assert rig.card.write_volts(0, -25.0) == rig.machine.axes[0].dac.min_code
    assert rig.card.write_volts(0, float("nan")) == 0
    assert rig.card.clamped[0] == 3
    assert rig.card.write_volts(0, 1.0) == round(1.0 / rig.machine.axes[0].dac.lsb_v)
    assert rig.card.clamped[0] == 3


def test_timeout_is_a_status_and_stale_values_are_marked():
    rig = Rig()
    rig.start()
    rig.cycle()
    rig.bus.connected = False                   # the emulator stops answering
    status = rig.cycle()
    assert status is FeedbackStatus.TIMEOUT and rig.card.fresh == [False, False]
    assert rig.card.timeouts == 1


def test_lost_node_is_reported_within_three_cycles():
    rig = Rig()
    rig.start()
    for _ in range(5):
        rig.cycle()
    rig.bus.connected = False
    for k in range(1, 4):
        rig.cycle()
        assert (rig.card.lost_nodes() == [1, 2]) == (k >= 3)
    events = [e.kind for e in rig.backend.events]
    assert events.count("lost") == 2


def test_watchdog_trip_is_seen_and_fault_reset_recovers():
    m = load_machine()
    rig = Rig(m)
    rig.start()
    for _ in range(20):
        rig.cycle([0.5, 0.5])
    for _ in range(m.emulator.watchdog_misses + 1):     # the driver stops commanding
        rig.card.sync()
        rig.card.read_feedback(0.0005)
    rig.cycle()
    assert all(fb.status & StatusWord.FAULT for fb in rig.backend.feedback)
    assert [n.last_emcy[0] for n in rig.backend.nodes] == [EmcyCode.RPDO_TIMEOUT] * 2
    rig.card.fault_reset()
    rig.cycle()
    rig.cycle()
    assert not any(fb.status & StatusWord.FAULT for fb in rig.backend.feedback)
    assert [e.kind for e in rig.backend.events].count("emcy_reset") == 2


def test_unwrapping_across_int32():
    m = ideal(load_machine(), encoder_quantization=True)
    rig = Rig(m)
    rig.start()
    rig.cycle()
    plant = rig.emulator.nodes[0].plant
    cpm = m.axes[0].counts_per_mm
    plant.position_mm = (2**31 - 10) / cpm
    rig.cycle([0.0, 0.0])
    rig.card.rehome()
    rig.cycle([0.0, 0.0])
    before = rig.card.counts[0]
    plant.position_mm = (2**31 + 10) / cpm             # crosses the int32 boundary
    rig.cycle([0.0, 0.0])
    assert rig.backend.feedback[0].count < 0             # the raw counter wrapped...
    assert rig.card.counts[0] - before == pytest.approx(20, abs=1)   # ...the position did not


def test_boot_up_is_detected_after_reset():
    rig = Rig()
    rig.start()
    rig.cycle()
    assert [n.boot_count for n in rig.backend.nodes] == [1, 1]       # the power-on boot-up
    rig.card.reset_nodes()
    rig.card.service(0.0)
    assert [n.boot_count for n in rig.backend.nodes] == [2, 2]
    assert rig.card.rebooted_nodes() == []                # reset_nodes re-homes on purpose
    rig.emulator.nodes[0].boot()                           # an unexpected reboot
    rig.card.service(0.0)
    assert rig.card.rebooted_nodes() == [1]


def test_stop_zeroes_outputs_and_leaves_pre_operational():
    rig = Rig()
    rig.start()
    for _ in range(10):
        rig.cycle([1.0, 1.0])
    rig.card.stop()
    assert all(n.code == 0 for n in rig.emulator.nodes)
    assert all(n.state is NmtState.PRE_OPERATIONAL for n in rig.emulator.nodes)


def test_backend_and_machine_must_agree():
    from driver.card.can_backend import CanBackend
    from driver.card.motion_card import MotionCard
    from machine.errors import MotionCardError
    rig = Rig()
    with pytest.raises(MotionCardError, match="1 nodes, machine 2 axes"):
        MotionCard(CanBackend(rig.bus, [1], rig.clock), rig.machine)


def test_single_axis_machine_works():
    m = load_machine()
    m = dataclasses.replace(m, axes=m.axes[:1])
    rig = Rig(m)
    rig.start()
    assert rig.cycle() is FeedbackStatus.FRESH
