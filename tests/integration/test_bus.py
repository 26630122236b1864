"""The emulator as a real process, driven through the driver over a real bus. In vcan-vm: the NMT
life cycle and the malformed frames (what SocketCAN carries differently); the rest on the local bus."""

import time

import can
import pytest

from driver.card.motion_card import FeedbackStatus
from driver.protocol import codec as protocol
from driver.protocol import ids
from driver.protocol.ids import EmcyCode, NmtCommand, NmtState, StatusWord
from tests.integration.conftest import local_bus_only

pytestmark = [pytest.mark.integration]


def test_lifecycle_boot_start_stop_reset(session_factory):
    s = session_factory()
    assert [n.boot_count for n in s.backend.nodes] == [1, 1]          # boot-up messages seen
    assert s.card.wait_for_state(NmtState.PRE_OPERATIONAL, 30.0)
    s.start()
    for _ in range(10):
        assert s.cycle() is FeedbackStatus.FRESH
    s.backend.nmt(NmtCommand.STOP)
    assert s.card.wait_for_state(NmtState.STOPPED, 30.0)
    s.card.sync()
    assert s.card.read_feedback(0.3) is FeedbackStatus.TIMEOUT       # no PDOs when stopped
    s.card.reset_nodes()
    deadline = time.monotonic() + 30
    while any(n.boot_count < 2 for n in s.backend.nodes) and time.monotonic() < deadline:
        s.card.service(0.05)
    assert [n.boot_count for n in s.backend.nodes] == [2, 2]
    assert s.card.rebooted_nodes() == []                               # expected boot-ups
    s.start()
    assert s.cycle() is FeedbackStatus.FRESH


@local_bus_only
def test_feedback_freshness_by_sync_counter(session_factory):
    s = session_factory()
    s.start()
    for _ in range(5):
        assert s.cycle() is FeedbackStatus.FRESH
        assert all(fb.echo == s.card.cycle for fb in s.backend.feedback)
    # two SYNCs before reading: the answers to the first are stale for the second
    s.card.sync()
    s.card.sync()
    assert s.card.read_feedback(2.0) is FeedbackStatus.FRESH
    assert all(fb.echo == s.card.cycle for fb in s.backend.feedback)


@local_bus_only
def test_watchdog_trip_emcy_and_fault_reset(session_factory):
    s = session_factory("--watchdog-misses", "4")
    s.start()
    s.card.enable()
    for _ in range(20):
        s.cycle([300, 300])
    for _ in range(6):                          # stop commanding
        s.card.sync()
        s.card.read_feedback(2.0)
    s.cycle()
    assert all(fb.status & StatusWord.FAULT for fb in s.backend.feedback)
    assert all(n.last_emcy is not None and n.last_emcy[0] == EmcyCode.RPDO_TIMEOUT for n in s.backend.nodes)
    frozen = list(s.card.counts)
    for _ in range(60):                         # refused while faulted; output has ramped to zero
        s.cycle([3000, 3000])
    moved = [abs(a - b) for a, b in zip(s.card.counts, frozen)]
    for _ in range(20):
        s.cycle([3000, 3000])
    settled = list(s.card.counts)
    for _ in range(20):
        s.cycle([3000, 3000])
    assert s.card.counts == settled, moved     # at rest: the refused commands move nothing
    s.card.fault_reset()
    s.cycle([0, 0])
    s.cycle([3000, 3000])
    s.cycle([3000, 3000])
    assert not any(fb.status & StatusWord.FAULT for fb in s.backend.feedback)
    assert all(fb.status & StatusWord.ENABLED for fb in s.backend.feedback)


def test_malformed_frames_are_counted_and_move_nothing(session_factory):
    s = session_factory("--ideal")
    s.start()
    for _ in range(3):
        s.cycle()
    bad = [(ids.cob_id(ids.RPDO1_BASE, 1), b"\x01\x02\x03"),                      # wrong length
           (ids.cob_id(ids.RPDO1_BASE, 2), protocol.encode_command(5000, 0x4001, s.card.cycle)),  # unknown bit
           (ids.NMT_ID, b"\x55\x00"),                                             # unknown NMT command
           (ids.SYNC_ID, b"\x01\x02\x03")]                                        # SYNC too long
    for can_id, data in bad:
        s.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        s.card.service(0.05)
    for _ in range(5):
        assert s.cycle() is FeedbackStatus.FRESH
    assert s.card.position_mm == [0.0, 0.0]
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(n.counters and n.counters[0] >= 3 for n in s.backend.nodes):
        s.card.service(0.05)
    assert s.backend.nodes[0].counters[0] == 3 and s.backend.nodes[1].counters[0] == 3
    assert s.emulator.proc.poll() is None                     # still alive


@local_bus_only
def test_emulator_killed_mid_run_is_reported_within_three_cycles(session_factory):
    s = session_factory()
    s.start()
    for _ in range(10):
        assert s.cycle() is FeedbackStatus.FRESH
    s.emulator.kill()
    cycles = 0
    while not s.card.lost_nodes():
        s.card.sync()
        s.card.read_feedback(0.2)
        cycles += 1
        assert cycles <= 3
    assert s.card.lost_nodes() == [1, 2]
    assert {e.kind for e in s.backend.events} >= {"lost"}


@local_bus_only
def test_sigterm_shuts_down_cleanly(session_factory):
    s = session_factory()
    s.start()
    s.card.enable()
    for _ in range(20):
        s.cycle([2000, 2000])
    rc, err = s.emulator.terminate()
    assert rc == 0, err
    s.card.service(0.3)
    assert all(n.state is NmtState.STOPPED for n in s.backend.nodes)
