"""NMT commands, the driver's heartbeat and the nodes' heartbeats, on a simulated clock."""

import pytest

from driver.card.backend import NodeInfo
from driver.card.nmt_master import NmtMaster
from driver.protocol.ids import NmtCommand, NmtState


@pytest.fixture
def rig():
    class Rig:
        now = 0.0
        sent: list = []
        events: list = []
    r = Rig()
    r.sent, r.events = [], []
    r.nodes = [NodeInfo(1), NodeInfo(2)]
    r.nmt = NmtMaster(lambda i, d: r.sent.append((i, bytes(d))), lambda: r.now,
                      lambda n, k, d: r.events.append((n, k)), r.nodes, heartbeat_timeout_s=0.35)
    return r


def test_commands_are_two_bytes_on_identifier_zero(rig):
    rig.nmt.command(NmtCommand.START)
    rig.nmt.command(NmtCommand.RESET_NODE, 2)
    assert rig.sent == [(0x000, bytes([0x01, 0])), (0x000, bytes([0x81, 2]))]


def test_the_drivers_heartbeat_is_sent_once_per_period_and_never_before_it_is_asked_for(rig):
    rig.nmt.tick(5.0)
    assert rig.sent == []
    rig.nmt.produce_heartbeat(100, 0.1)
    for k in range(36):                               # 0 to 0.35 s, ticked every 10 ms
        rig.now = k * 0.01
        rig.nmt.tick(rig.now)
    assert rig.sent == [(0x700 + 100, bytes([0x05]))] * 4        # at 0, 0.1, 0.2, 0.3 s
    rig.nmt.tick(10.0)                                # a long stall: one beat, not a burst
    rig.nmt.tick(10.05)
    assert len(rig.sent) == 5
    assert rig.nmt.consumer_time_ms() == 300


def test_an_expected_boot_up_is_no_reboot_an_unexpected_one_is(rig):
    node = rig.nodes[0]
    node.expect_boot = True
    assert rig.nmt.on_heartbeat(node, int(NmtState.BOOT_UP))
    assert node.boot_count == 1 and not node.rebooted and node.state is NmtState.PRE_OPERATIONAL
    assert rig.nmt.on_heartbeat(node, int(NmtState.OPERATIONAL))
    assert rig.nmt.on_heartbeat(node, int(NmtState.BOOT_UP))
    assert node.rebooted and node.boot_count == 2
    assert rig.events == [(1, "boot_up"), (1, "state"), (1, "boot_up"), (1, "state")]


def test_a_node_whose_heartbeat_stops_is_lost_and_found_when_it_comes_back(rig):
    a, b = rig.nodes
    rig.nmt.on_heartbeat(a, int(NmtState.OPERATIONAL))
    rig.nmt.tick(0.35)
    assert not a.lost and not b.lost                  # b never sent one: not watched
    rig.nmt.tick(0.36)
    assert a.lost and not b.lost and rig.events[-1] == (1, "lost")
    rig.now = 0.4
    rig.nmt.on_heartbeat(a, int(NmtState.OPERATIONAL))
    assert not a.lost and rig.events[-1] == (1, "found")


def test_a_heartbeat_that_is_no_nmt_state_is_refused(rig):
    assert rig.nmt.on_heartbeat(rig.nodes[0], 0x42) is False
    assert rig.nodes[0].state is None
