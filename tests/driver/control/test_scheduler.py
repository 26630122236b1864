"""The scheduler on the in-process loopback (lockstep, simulated clock): cases, trips, losses, stops."""

import dataclasses

import numpy as np
import pytest

from driver.control import scheduler as scheduler_module
from driver.control.scheduler import Mode, RunStatus, SchedulerConfig, StopRequest
from driver.protocol import codec
from driver.protocol.ids import CW_ENABLE, NmtState
from machine.model import load_machine
from machine.paper import TABLE_I, PaperCase
from tests.helpers import Rig, TickSpy, WallClock, at_call, ideal, run_scheduler


@pytest.fixture(scope="module")
def table():
    out = {}
    for feed in (5000.0, 600.0):
        for case in "ABC":
            _, _, result, errors = run_scheduler(case=case, feed=feed)
            assert result.status is RunStatus.COMPLETED
            out[(feed, case)] = errors
    return out


@pytest.mark.slow
def test_case_a_reproduces_table_i_within_30_percent(table):
    for feed in (5000.0, 600.0):
        contour, tracking = TABLE_I[(feed, PaperCase.A)]
        e = table[(feed, "A")]
        assert e.contour_rms_mm == pytest.approx(contour, rel=0.3)
        assert e.tracking_rms_mm == pytest.approx(tracking, rel=0.3)


@pytest.mark.slow
def test_paper_orderings_hold(table):
    a5, b5, c5 = (table[(5000.0, c)] for c in "ABC")
    assert c5.contour_rms_mm < b5.contour_rms_mm < a5.contour_rms_mm
    assert c5.tracking_rms_mm <= 0.01 * a5.tracking_rms_mm
    a6, b6, c6 = (table[(600.0, c)] for c in "ABC")
    assert b6.contour_rms_mm < 0.2 * a6.contour_rms_mm and c6.contour_rms_mm < 0.2 * a6.contour_rms_mm


@pytest.mark.slow
def test_case_c_beyond_the_paper(table):
    assert table[(5000.0, "C")].contour_rms_mm <= 0.002
    assert table[(600.0, "C")].contour_rms_mm <= 0.0016


def test_lockstep_is_bit_identical_run_to_run():
    _, _, r1, _ = run_scheduler(case="C", feed=5000.0, turns=0.25)
    _, _, r2, _ = run_scheduler(case="C", feed=5000.0, turns=0.25)
    assert (r1.positions_mm == r2.positions_mm).all()


def test_integration_invariant_through_the_scheduler():
    """With every effect off, the positions the scheduler saw are the loop model's response to the
    commands it applied (docs/architecture.md, the timing contract), to 1e-9 mm."""
    import numpy as np

    from design.timing import loop_model, velocity_model

    codes, pos = [], []
    spy = TickSpy(lambda r: (codes.append(list(r.codes)), pos.append(list(r.positions_mm))))
    rig, sched, result, _ = run_scheduler(ideal(), case="C", feed=5000.0, turns=0.25, sink=spy)
    codes, pos = np.array(codes), np.array(pos)
    for i, spec in enumerate(rig.machine.axes):
        u = codes[:, i] * spec.dac.lsb_v * spec.velocity_scale_mm_s_per_v
        model = loop_model(velocity_model(spec.velocity_num, spec.velocity_den, rig.machine.period_s))
        # the priming cycle commanded zero, so tick k's position answers the commands of ticks < k
        expected = model.simulate(u)
        assert np.max(np.abs(pos[:, i] - pos[0, i] - expected)) < 1e-9


def test_following_error_trip_disables_and_zeroes():
    m = load_machine()
    axes = tuple(dataclasses.replace(a, limits=dataclasses.replace(a.limits, following_error_mm=0.5)) for a in m.axes)
    rig, sched, result, _ = run_scheduler(dataclasses.replace(m, axes=axes), case="A", feed=5000.0)
    assert result.status is RunStatus.FOLLOWING_ERROR and "following error on axis" in result.message
    assert all(n.code == 0 and not n.enabled for n in rig.emulator.nodes)
    assert all(n.state is NmtState.PRE_OPERATIONAL for n in rig.emulator.nodes)


def test_lost_node_ends_the_run():
    rig = Rig()
    def silence():
        rig.bus.connected = False                 # the emulator goes silent mid-run
    _, _, result, _ = run_scheduler(rig=rig, should_stop=at_call(200, silence))
    assert result.status is RunStatus.NODE_LOST
    assert result.ticks == 198 + 3                 # silent from tick 198 on: detected within three cycles


def test_rebooted_node_refuses_to_continue():
    rig = Rig()
    # node 2 power-cycles
    _, _, result, _ = run_scheduler(rig=rig, should_stop=at_call(100, rig.emulator.nodes[1].boot))
    assert result.status is RunStatus.NODE_REBOOTED and "re-home" in result.message


def _stop_after(n, second_at=None):
    """A ``should_stop`` asking for a controlled stop before tick ``n`` (and for an immediate one
    before tick ``second_at``: a second Ctrl-C). The scheduler asks once before the start, then
    before every tick."""
    calls = {"n": 0}

    def stop():
        calls["n"] += 1
        tick = calls["n"] - 2
        if second_at is not None and tick >= second_at:
            return StopRequest.IMMEDIATE
        return tick >= n
    return stop


def test_a_stop_request_slows_the_axes_down_along_the_circle_within_their_limits():
    """Ctrl-C at full feed on the circle, judged by the emulator's true plant state: the axes leave the
    circle by no more than the run's own contour error, decelerate within (about) the limits, come to
    rest, and end with zero outputs and disabled drives."""
    rig = Rig(ideal())
    truth = []
    spy = TickSpy(lambda r: truth.append([n.plant.position_mm for n in rig.emulator.nodes]))
    _, sched, result, _ = run_scheduler(rig=rig, should_stop=_stop_after(1200), sink=spy)
    assert result.status is RunStatus.INTERRUPTED and "controlled stop from tick 1200" in result.message
    stop = result.stopped_by
    assert stop["reason"] == "signal" and stop["tick"] == 1200 and stop["ramp_s"] > 0
    p = np.array(truth)
    circle = sched.trajectory.circle
    off = sched.ref[0] - sched.trajectory.ref_mm[0]
    after = p[1200:] - off
    assert np.max(np.abs(circle.signed_error(after))) < 0.01          # stays on the circle (ideal plant: < 10 um)
    T = rig.machine.period_s
    v = np.diff(p, axis=0) / T
    a = np.diff(v, axis=0) / T
    limits = np.array([ax.limits.max_acceleration_mm_s2 for ax in rig.machine.axes])
    assert np.all(np.abs(a[1200:]).max(axis=0) <= 1.1 * limits)       # the plant follows the planned deceleration
    assert np.all(np.abs(v[-20:]) < 0.05)                              # at rest before it is disabled
    speed = np.linalg.norm(v[1199])
    travelled = np.sum(np.linalg.norm(np.diff(p[1200:], axis=0), axis=1))
    # what the plan gives: the preview's ticks at speed, then v t_s / 2; the loop's lag adds a little
    planned = speed * ((sched.controller.preview + 1) * T + stop["ramp_s"] / 2)
    assert planned * 0.9 < travelled < planned * 1.1 + 0.05
    assert all(n.code == 0 and not n.enabled for n in rig.emulator.nodes)


def test_a_circle_beyond_a_soft_limit_is_refused_before_anything_moves():
    m = load_machine()
    m = dataclasses.replace(m, axes=(dataclasses.replace(m.axes[0], limits=dataclasses.replace(
        m.axes[0].limits, min_mm=-40.0)),) + m.axes[1:])
    rig = Rig(m)
    commands = []
    rig.backend.tap = lambda msg, out: commands.append(codec.decode_command(bytes(msg.data))) if (
        out and msg.arbitration_id in rig.backend.command_ids) else None
    _, _, result, errors = run_scheduler(rig=rig)
    assert result.status is RunStatus.REFUSED and result.ticks == 0 and errors.samples == 0
    assert result.message.startswith("axis x: the circle (") and "spans -48.073 .. 11.927 mm" in result.message
    assert "beyond limits.min_mm = -40 mm (the axis stands at 0.000 mm); nothing moved" in result.message
    assert commands and all(code == 0 and not control & CW_ENABLE for code, control, _ in commands)
    assert all(n.plant.position_mm == 0.0 and not n.enabled for n in rig.emulator.nodes)


def test_a_dry_run_sends_the_controller_s_commands_but_enables_no_drive():
    rig = Rig()
    commands = []
    rig.backend.tap = lambda msg, out: commands.append(codec.decode_command(bytes(msg.data))) if (
        out and msg.arbitration_id in rig.backend.command_ids) else None
    config = SchedulerConfig(mode=Mode.LOCKSTEP, lockstep_timeout_s=0.0005, disable_gc=False, enable_drives=False)
    _, _, result, _ = run_scheduler(rig=rig, config=config, turns=0.25)
    assert result.status is RunStatus.COMPLETED and result.ticks > 1000     # no following-error trip at rest
    assert max(abs(code) for code, _, _ in commands) > 1000                 # the controller asked for motion ...
    assert not any(control & CW_ENABLE for _, control, _ in commands)       # ... and no drive was enabled
    assert all(n.plant.position_mm == 0.0 for n in rig.emulator.nodes)      # the plant never moved


def test_a_second_request_disables_at_once():
    rig = Rig()
    _, _, result, _ = run_scheduler(rig=rig, should_stop=_stop_after(300, second_at=320))
    assert result.status is RunStatus.INTERRUPTED and result.ticks == 320
    assert result.stopped_by["immediate"] and "disabled at once" in result.message
    assert all(n.code == 0 and not n.enabled for n in rig.emulator.nodes)


def test_the_reference_is_clamped_at_a_soft_limit_and_the_run_stops_in_a_controlled_way(monkeypatch):
    """The last line of defence: a run whose circle crosses a soft limit (its check before the start
    switched off, as if it had a bug) never commands beyond it; it stops with status soft_limit."""
    monkeypatch.setattr(scheduler_module, "soft_limit_violation", lambda *a: None)
    m = ideal()
    m = dataclasses.replace(m, axes=(dataclasses.replace(m.axes[0], limits=dataclasses.replace(
        m.axes[0].limits, min_mm=-40.0)),) + m.axes[1:])
    rig = Rig(m)
    truth = []
    spy = TickSpy(lambda r: truth.append(rig.emulator.nodes[0].plant.position_mm))
    _, sched, result, _ = run_scheduler(rig=rig, sink=spy)            # circle r 30 from x = 0: x reaches -48.07
    assert result.status is RunStatus.SOFT_LIMIT and result.stopped_by["axis"] == "x"
    assert result.stopped_by["input"] == "min_mm" and "limits.min_mm = -40" in result.message
    assert min(sched._ref_lists[0]) >= -40.0
    # the clamp stops x without a ramp (a velocity step): the plant overshoots it by 65 um, not more
    assert min(truth) >= -40.0 - 0.1
    v = np.diff(truth[-30:]) / m.period_s
    assert np.all(np.abs(v) < 0.05)


def test_realtime_mode_measures_lateness_and_skips_slots_without_bursting():
    """A simulated clock whose sleeps overshoot: late ticks are measured and the grid is not caught up."""
    clock = WallClock(overshoot={3: 2.5e-3, 7: 0.4e-3})       # sleep number -> how late it wakes up
    _, _, result, _ = run_scheduler(rig=Rig(clock=clock), case="A", feed=600.0, turns=0.01, sleep=clock.sleep,
                                    config=SchedulerConfig(mode=Mode.REALTIME, spin_s=50e-6, disable_gc=False))
    assert result.status is RunStatus.COMPLETED
    late = result.lateness_s
    assert late[2] > 2e-3 and 0.3e-3 < late[6] < 1e-3       # the overshooting sleeps show up
    assert result.missed_slots == 2                           # 2.5 ms late: two whole slots skipped
    assert (late[7:] < 1e-4).all()                            # and no burst: back on the grid


def test_reference_is_shifted_to_where_the_axes_start():
    """Axes parked away from the trajectory's start: the loop follows the trajectory moved there, and
    the reference it fed the controller (what is logged) is exactly trajectory + (start - ref[0])."""
    import numpy as np

    used = []
    spy = TickSpy(lambda r: used.append([a.reference for a in r.axes]))
    rig = Rig(ideal())
    parked = (12.5, -7.25)
    for node, p in zip(rig.emulator.nodes, parked):
        node.plant.position_mm = node.plant.measured_mm = p
    _, sched, result, errors = run_scheduler(rig=rig, case="C", feed=5000.0, turns=0.25, sink=spy)
    assert result.status is RunStatus.COMPLETED, result.message
    shift = np.array(parked) - sched.trajectory.ref_mm[0]
    assert np.abs(shift).min() > 1.0                  # the start really was elsewhere
    assert (sched.ref == sched.trajectory.ref_mm + shift).all()
    assert (np.array(used) == sched.ref).all()
    assert errors.contour_rms_mm < 0.002


def test_a_host_stall_past_the_sync_timeout_is_named_as_such():
    """Realtime mode, simulated clock: one sleep wakes 15 ms late, past the nodes' 10 ms SYNC timeout.
    The nodes trip (EMCY), the run ends with NODE_FAULT, and the result says it was a stall of this
    process (host_stall_s, the message), not a control fault. A 5 ms stall trips nothing."""
    def run_with_stall(stall_s):
        clock = WallClock(overshoot={50: stall_s})
        rig, _, result, _ = run_scheduler(rig=Rig(clock=clock), case="C", feed=600.0, turns=0.02, sleep=clock.sleep,
                                          config=SchedulerConfig(mode=Mode.REALTIME, spin_s=50e-6, disable_gc=False))
        return rig, result

    rig, result = run_with_stall(15e-3)
    assert rig.machine.emulator.sync_timeout_s == 0.01
    assert result.status is RunStatus.NODE_FAULT
    assert 0.015 < result.host_stall_s < 0.0175
    assert "host stall" in result.message and "SYNC timeout (10 ms)" in result.message
    _, ok = run_with_stall(5e-3)
    assert ok.status is RunStatus.COMPLETED and ok.host_stall_s == 0.0


def test_a_stall_just_under_the_sync_timeout_that_tripped_the_nodes_is_named_apart():
    """The nodes measure the gap on their own clock, after their own delivery delay: here they time out
    at 8 ms while the driver knows 10 ms, and a 7.5 ms late SYNC (a gap of 8.5 ms) trips them. The
    result names it a stall just under the timeout ("near_sync_gap"), which is retried once."""
    from driver.card.motion_card import MotionCard
    from machine.model import load_machine as load
    nodes = load()
    nodes = dataclasses.replace(nodes, emulator=dataclasses.replace(nodes.emulator, sync_timeout_s=0.008))
    clock = WallClock(overshoot={50: 7.5e-3})
    rig = Rig(nodes, clock=clock, lost_after_s=0.1)
    rig.card = MotionCard(rig.backend, load())                  # the driver's machine file: 10 ms
    _, _, result, _ = run_scheduler(rig=rig, case="C", feed=600.0, turns=0.02, sleep=clock.sleep,
                                    config=SchedulerConfig(mode=Mode.REALTIME, spin_s=50e-6, disable_gc=False))
    assert result.status is RunStatus.NODE_FAULT and result.stall_kind == "near_sync_gap"
    assert 0.0084 <= result.host_stall_s < 0.0095 and "just under the machine's SYNC timeout (10 ms)" in result.message


def test_a_fault_that_is_not_a_watchdog_trip_is_never_a_stall():
    """A drive fault of another kind (here a following-error EMCY) a few ticks after a SYNC gap longer
    than the driver's SYNC timeout (the nodes, at 20 ms, did not trip on it) is a fault, not a stall."""
    from driver.card.motion_card import MotionCard
    from machine.model import load_machine as load
    nodes = load()
    nodes = dataclasses.replace(nodes, emulator=dataclasses.replace(nodes.emulator, sync_timeout_s=0.02))
    clock = WallClock(overshoot={50: 15e-3})
    rig = Rig(nodes, clock=clock, lost_after_s=0.1)
    rig.card = MotionCard(rig.backend, load())
    node = rig.emulator.nodes[0]
    _, _, result, _ = run_scheduler(rig=rig, case="C", feed=600.0, turns=0.02, sleep=clock.sleep,
                                    should_stop=at_call(58, lambda: node.emergency(0x8611, 1)),
                                    config=SchedulerConfig(mode=Mode.REALTIME, spin_s=50e-6, disable_gc=False))
    assert max(result.lateness_s) > 0.01                      # the gap was there, inside the window
    assert result.status is RunStatus.NODE_FAULT and "EMCY 0x8611" in result.message
    assert result.host_stall_s == 0.0 and result.stall_kind == "" and "host stall" not in result.message


def test_lockstep_is_bit_identical_whatever_the_host_stalls():
    """Lockstep on a simulated clock, the feedback of one tick held up 100 ms (an emulator process stalled
    by the host): the run is bit-identical to an undisturbed one and every tick is fresh. Only with
    expected losses (fault injection) does lockstep cut its wait short, and that tick goes stale."""
    def run(stall_s, expect_losses):
        rig = Rig(ideal(sync_timeout_s=10.0))
        held = {"left": 0.0}
        recv = rig.bus.recv

        def stalled_recv(timeout=None):
            if held["left"] > 0.0:
                dt = min(held["left"], timeout or 0.0)
                rig.clock.advance(dt)
                held["left"] -= dt
                if held["left"] > 0.0:
                    return None
            return recv(timeout)
        rig.bus.recv = stalled_recv

        stall = TickSpy(lambda r: held.update(left=stall_s) if r.tick == 300 else None)
        config = SchedulerConfig(mode=Mode.LOCKSTEP, lockstep_timeout_s=1.0, disable_gc=False,
                                 lockstep_expect_losses=expect_losses)
        return run_scheduler(rig=rig, case="C", feed=5000.0, turns=0.2, sink=stall, config=config)[2]

    calm, stalled = run(0.0, False), run(0.1, False)
    assert calm.status is stalled.status is RunStatus.COMPLETED
    assert calm.fresh.all() and stalled.fresh.all()
    assert (calm.positions_mm == stalled.positions_mm).all()
    lossy = run(0.1, True)                          # waits 50 round trips (here 1 simulated ms each)
    assert not lossy.fresh[301] and lossy.fresh[:301].all()
