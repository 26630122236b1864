import pytest

from driver.protocol.busload import bus_load, check_bus_load, frame_bits_worst_case
from machine.errors import MotionCardError


def test_worst_case_frame_lengths():
    assert frame_bits_worst_case(0) == 55
    assert frame_bits_worst_case(1) == 65
    assert frame_bits_worst_case(8) == 135


def test_two_and_three_axes_at_1mbit_per_ms():
    two = bus_load(2, 1e-3, 1_000_000)
    three = bus_load(3, 1e-3, 1_000_000)
    # SYNC 65 + axes x (command 135 + feedback 135) + heartbeat/counters amortised (65 + 135) / 100
    assert two.bits_per_cycle == pytest.approx(65 + 2 * (270 + 2.0))
    assert two.percent == pytest.approx(60.9)
    assert three.percent == pytest.approx(88.1)
    assert check_bus_load(two) is None
    assert "warning" in check_bus_load(three)


def test_overload_is_refused_with_the_figures():
    with pytest.raises(MotionCardError, match=r"exceeds 100 %"):
        check_bus_load(bus_load(4, 1e-3, 1_000_000))
    with pytest.raises(MotionCardError, match="bitrate"):
        bus_load(2, 1e-3, 0)


def test_high_resolution_position_frames_count():
    assert bus_load(2, 1e-3, 1_000_000, high_resolution_position=True).bits_per_cycle == pytest.approx(
        bus_load(2, 1e-3, 1_000_000).bits_per_cycle + 2 * 135)


def test_cia402_profile_load_is_its_6_byte_pdos_and_heartbeats():
    two = bus_load(2, 1e-3, 1_000_000, profile="cia402")
    heartbeat = 8 + 47 + (34 + 8 - 1) // 4
    assert two.bits_per_cycle == pytest.approx(65 + 2 * (2 * (48 + 47 + (34 + 48 - 1) // 4) + heartbeat * 1e-3 / 0.1))
    assert two.bits_per_cycle < bus_load(2, 1e-3, 1_000_000).bits_per_cycle
    assert "cia402 profile" in two.describe()
    assert check_bus_load(bus_load(3, 1e-3, 1_000_000, profile="cia402")) is not None    # 3 axes: above 70 %
    with pytest.raises(MotionCardError, match="profile 'x'"):
        bus_load(2, 1e-3, 1_000_000, profile="x")
