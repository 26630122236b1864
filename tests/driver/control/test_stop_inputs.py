"""Limit switches and the E-stop stop a run in a controlled way, on card nodes and on CiA 402 drives
(the in-process emulator, simulated clock), judged by the emulator's true plant state; an active
switch or a pressed E-stop refuses the start."""

import numpy as np
import pytest

from driver.control.scheduler import RunStatus
from driver.motion.jog import jog_trajectory
from machine.model import load_machine
from machine.overrides import with_overrides
from tests.driver.card.test_cia402_backend import DriveRig
from tests.helpers import Rig, TickSpy, at_call, ideal, run_scheduler

# the circle (r 30 mm from the origin, ccw) spans x -48.07 .. 11.93 mm: a negative limit switch at -20 mm
SWITCHED = {"axes.x.emulator.negative_limit_mm": -20.0, "axes.x.emulator.home_switch_mm": -15.0}


def _rig(profile: str, **extra):
    m = ideal(with_overrides(load_machine(), {**SWITCHED, **{f"axes.{a}.profile": profile for a in "xy"}, **extra}))
    if profile == "card":
        return Rig(m)
    rig = DriveRig(m)
    rig.emulator = rig.bus.emulator
    return rig


def _run(rig, **kw):
    if isinstance(rig, DriveRig):
        rig.prepare()                                          # as every run does: configure, read 0x60FD
    truth = []
    spy = TickSpy(lambda r: truth.append([n.plant.position_mm for n in rig.emulator.nodes]))
    _, sched, result, _ = run_scheduler(rig=rig, sink=spy, **kw)
    return sched, result, np.array(truth)


@pytest.mark.parametrize("profile", ["card", "cia402"])
def test_a_limit_switch_inside_the_circle_stops_every_axis_within_the_deceleration_distance(profile):
    rig = _rig(profile)
    sched, result, p = _run(rig)
    assert result.status is RunStatus.LIMIT, result.message
    stop = result.stopped_by
    assert stop["reason"] == "limit" and stop["axis"] == "x" and stop["input"] == "negative_limit"
    assert "negative limit switch on axis x" in result.message
    reached = int(np.argmax(p[:, 0] <= -20.0))                # the true tick the carriage reached the switch
    assert reached > 0 and stop["tick"] - reached <= 1         # seen with that tick's feedback (or the next)
    T = rig.machine.period_s
    v = np.diff(p, axis=0) / T
    speed = np.linalg.norm(v[reached])
    travelled = np.sum(np.linalg.norm(np.diff(p[reached:], axis=0), axis=1))
    # the distance the deceleration gives: the tick it is seen, the preview, then v t_s / 2; the loop lags
    allowed = speed * ((stop["tick"] - reached + sched.controller.preview + 1) * T + stop["ramp_s"] / 2) * 1.1 + 0.05
    assert travelled < allowed
    assert np.all(np.ptp(p[-20:], axis=0) < 0.001)             # every axis at rest (< 1 um in 20 ms) before disabling
    assert all(not n.enabled if profile == "card" else n.drive_state.name != "OPERATION_ENABLED"
               for n in rig.emulator.nodes)
    if profile == "cia402":                                     # the drive stopped itself too (quick stop, EMCY)
        assert rig.emulator.nodes[0].error_history[0] == 0x8612


@pytest.mark.parametrize("profile", ["card", "cia402"])
def test_the_e_stop_stops_every_axis_and_a_pressed_e_stop_refuses_the_next_start(profile):
    rig = _rig(profile, **{"axes.x.emulator.negative_limit_mm": -100.0, "axes.x.emulator.home_switch_mm": -95.0})
    sched, result, p = _run(rig, should_stop=at_call(800, lambda: rig.emulator.set_estop(True)))
    assert result.status is RunStatus.ESTOP, result.message
    assert result.stopped_by["input"] == "estop" and result.stopped_by["tick"] in (798, 799)
    assert np.all(np.ptp(p[-20:], axis=0) < 0.001)
    _, again, q = _run(rig)                                   # still pressed
    assert again.status is RunStatus.REFUSED and "the E-stop is pressed" in again.message and again.ticks == 0
    assert np.allclose(q, q[0]) if len(q) else True
    rig.emulator.set_estop(False)                             # released: no fault to reset, it runs again
    _, third, _ = _run(rig, turns=0.1, radius=5.0)        # the axes stand far out now: a small circle
    assert third.status is RunStatus.COMPLETED, third.message


@pytest.mark.parametrize("profile", ["card", "cia402"])
def test_an_axis_left_on_a_limit_switch_is_jogged_off_it_only_away_from_it(profile):
    rig = _rig(profile)
    _, result, _ = _run(rig)
    assert result.status is RunStatus.LIMIT
    x = rig.emulator.nodes[0].plant.position_mm
    assert x <= -20.0                                           # it stopped on the switch
    _, again, _ = _run(rig)
    assert again.status is RunStatus.REFUSED
    assert "axis x is on its negative limit switch" in again.message and "positive direction" in again.message
    here = [n.plant.position_mm for n in rig.emulator.nodes]
    _, into, _ = _run(rig, trajectory=jog_trajectory(rig.machine, "x", here, by_mm=-1.0))
    assert into.status is RunStatus.REFUSED and rig.emulator.nodes[0].plant.position_mm == pytest.approx(x, abs=1e-6)
    by = -20.0 - x + 2.0                                        # to 2 mm inside the travel
    _, off, p = _run(rig, trajectory=jog_trajectory(rig.machine, "x", here, by_mm=by))
    assert off.status is RunStatus.COMPLETED, off.message
    assert p[-1, 0] == pytest.approx(-18.0, abs=0.01)           # off the switch
    here = [n.plant.position_mm for n in rig.emulator.nodes]
    _, other, _ = _run(rig, trajectory=jog_trajectory(rig.machine, "y", here, by_mm=3.0))   # and it runs again
    assert other.status is RunStatus.COMPLETED, other.message
