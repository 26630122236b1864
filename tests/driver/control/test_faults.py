"""Fault tolerance on the simulated clock: a bad bus, a dead controller, a rebooting node."""

import pytest

from driver.bus.fault_injection import FaultBus
from driver.control.scheduler import RunStatus
from driver.protocol.ids import EmcyCode
from machine.model import load_machine
from tests.helpers import FaultRig, Rig, at_call, run_scheduler


@pytest.fixture(scope="module")
def baseline():
    _, _, result, errors = run_scheduler(case="C", feed=5000.0)
    assert result.status is RunStatus.COMPLETED
    return errors


def test_one_percent_loss_case_c_completes_within_twice_the_contour_error(baseline):
    rig = FaultRig(drop=0.01, seed=11)
    _, _, result, errors = run_scheduler(rig=rig, case="C", feed=5000.0)
    assert result.status is RunStatus.COMPLETED, result.message
    assert errors.contour_rms_mm < 2 * baseline.contour_rms_mm
    lost = rig.bus.stats["tx_drop"] + rig.bus.stats["rx_drop"]
    assert lost > 50 and len([f for f in rig.faults if f[0] == "drop"]) == lost     # every loss counted and reported
    assert errors.stale > 0                                                         # and felt


def test_a_20_ms_outage_trips_the_watchdog_and_the_driver_reports_it():
    # as in a real-time run: silence must last 100 ms before a node counts as lost, so the 20 ms
    # outage is seen for what it is, a watchdog trip reported by EMCY when the bus comes back
    rig = FaultRig(lost_after_s=0.1)
    rig.bus.outage(rig.clock() + 0.5, 0.020)
    _, _, result, _ = run_scheduler(rig=rig, case="C", feed=5000.0)
    assert result.status is RunStatus.NODE_FAULT and "drive fault" in result.message
    assert rig.bus.stats["tx_outage"] > 0 and rig.bus.stats["rx_outage"] > 0
    assert all(n.trips == 1 for n in rig.emulator.nodes)            # tripped by the SYNC timeout
    # the trip's EMCY went out during the outage and was lost with it: the status word tells instead
    assert {e.kind for e in rig.backend.events} >= {"fault"}
    assert result.ticks * rig.machine.period_s < 0.5 + 0.02 + 0.05    # reported right after the outage


@pytest.mark.parametrize("fault", ["delay", "duplicate", "reorder", "corrupt"])
def test_other_faults_are_survived_and_counted(fault):
    rig = FaultRig(**{fault: 0.005}, seed=5)
    _, _, result, errors = run_scheduler(rig=rig, case="C", feed=5000.0, turns=0.5)
    injected = rig.bus.stats[f"tx_{fault}"] + rig.bus.stats[f"rx_{fault}"]
    assert injected > 5 and len(rig.faults) == sum(rig.bus.stats.values())
    assert result.status in (RunStatus.COMPLETED, RunStatus.NODE_FAULT), result.message
    if fault == "corrupt":
        malformed = sum(n.malformed for n in rig.emulator.nodes) + rig.backend.malformed_in
        assert malformed > 0


def test_fault_rates_are_validated():
    with pytest.raises(ValueError, match="drop rate 1.5"):
        FaultBus(Rig().bus, drop=1.5)


def test_controller_gone_every_axis_ramps_to_zero_within_the_watchdog_time():
    """The controller stops sending (killed): no SYNC arrives. The nodes trip after the SYNC timeout,
    send EMCY 0x8250 and ramp their output to zero within watchdog_ramp_s."""
    m = load_machine()
    rig = Rig(m)
    rig.start()
    for _ in range(200):
        rig.cycle([2.0, -1.5])
    assert all(abs(n.plant.command_mm_s) > 1.0 for n in rig.emulator.nodes)
    t_dead = rig.clock()
    em = m.emulator
    step = m.period_s
    trip_at = ramp_done_at = None
    while rig.clock() < t_dead + em.sync_timeout_s + em.watchdog_ramp_s + 0.05:
        rig.card.service(step)                      # time passes; nothing is sent
        nodes = rig.emulator.nodes
        if trip_at is None and all(n.trips for n in nodes):
            trip_at = rig.clock()
        if ramp_done_at is None and trip_at and all(n.plant.command_mm_s == 0.0 for n in nodes):
            ramp_done_at = rig.clock()
    assert trip_at - t_dead <= em.sync_timeout_s + 2 * step
    assert ramp_done_at - t_dead <= em.sync_timeout_s + em.watchdog_ramp_s + 2 * step
    assert [n.last_emcy[0] for n in rig.backend.nodes] == [EmcyCode.RPDO_TIMEOUT] * 2
    v = [n.plant.velocity_mm_s for n in rig.emulator.nodes]
    rig.card.service(0.2)
    assert all(abs(n.plant.velocity_mm_s) <= abs(x) + 1e-12 for n, x in zip(rig.emulator.nodes, v))


def test_emulator_restart_is_refused_then_re_homed_and_resumed():
    rig = Rig()
    # node 1 power-cycles: its encoder restarts at zero
    _, sched, result, _ = run_scheduler(rig=rig, case="C", feed=5000.0,
                                        should_stop=at_call(1000, rig.emulator.nodes[0].boot))
    assert result.status is RunStatus.NODE_REBOOTED and result.ticks < 1010
    stopped = result.ticks
    resumed = sched.resume()
    assert resumed.status is RunStatus.COMPLETED, resumed.message
    assert resumed.ticks == sched.ref.shape[0]
    # the re-homed axis carries on from where it was: no jump in the recorded positions at the resume
    x = resumed.positions_mm[:, 0]
    assert abs(x[stopped] - x[stopped - 1]) < 0.5
    assert rig.card.offset_mm[0] != 0.0 and rig.card.offset_mm[1] == 0.0


def test_a_node_held_up_itself_does_not_take_on_time_syncs_for_a_dead_controller():
    """The emulator process stalls (reads its frames 20 ms late) while the controller's SYNCs were
    stamped 1 ms apart by the bus: no SYNC-timeout trip. SYNCs whose own stamps are 20 ms apart do
    trip it, as before."""
    import can

    from driver.protocol import codec
    from driver.protocol.ids import NmtCommand
    from emulator.server import Emulator

    class Discard(can.BusABC):
        def __init__(self):
            self.channel_info = "discard"
            super().__init__(channel="discard")

        def send(self, msg, timeout=None):
            pass

        def _recv_internal(self, timeout):
            return None, False

    m = load_machine()
    for stamp_gap_s, trips in ((0.001, 0), (0.020, 1)):
        emu = Emulator(Discard(), m, clock=lambda: 0.0)
        emu.handle(can.Message(arbitration_id=0, data=codec.encode_nmt(NmtCommand.START, 0), is_extended_id=False), 0.0)
        now, stamp = 0.0, 1000.0
        for k in range(1, 30):
            now += 0.020 if k == 15 else 0.001           # this process held up 20 ms before reading SYNC 15
            stamp += stamp_gap_s if k == 15 else 0.001
            emu.handle(can.Message(arbitration_id=0x080, data=bytes([k]), timestamp=stamp, is_extended_id=False), now)
            for node in emu.nodes:
                emu.handle(can.Message(arbitration_id=0x200 + node.node_id, data=codec.encode_command(10, 1, k),
                                       timestamp=stamp, is_extended_id=False), now)
        assert emu.sync_timeouts == trips and sum(n.trips for n in emu.nodes) == 2 * trips, stamp_gap_s
