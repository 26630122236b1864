"""Homing on card nodes (the driver's sequence, ``driver.control.homing.CardHoming``) through the real
scheduler over the in-process loopback on a simulated clock, checked on the emulator's true plant
state: the same machine zero from three start positions, the phases' events where the machine's
switches and index pulses are, the node's offset and homed flag, and a search that finds nothing."""

import re

import numpy as np
import pytest

from design.document import build_document
from design.machine_design import design_machine
from driver.control.cases import Case
from driver.control.controller import Controller
from driver.control.homing import CardHoming, apply_card_homes, homing_order, read_homed, search_move
from driver.control.scheduler import Mode, RunStatus, Scheduler, SchedulerConfig
from driver.motion.jog import linear_move
from machine.errors import MotionCardError
from machine.model import packaged_machines, parse_machine
from tests.helpers import Rig

CPM = 2000


def _machine(**replace):
    text = packaged_machines()["dyna1007"].read_text()
    text = text.replace("home_switch_mm = -95", "home_switch_mm = -4").replace("home_switch_mm = -70", "home_switch_mm = -4")
    text = text.replace("home_offset_mm = -93.75", "home_offset_mm = 10.0")
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    return parse_machine(text)


@pytest.fixture(scope="module")
def machine():
    return _machine()


@pytest.fixture(scope="module")
def doc(machine):
    return build_document(design_machine(machine))


def _config():
    return SchedulerConfig(mode=Mode.LOCKSTEP, lockstep_timeout_s=0.0005, disable_gc=False)


def _hold(machine, ticks=200):
    from motioncard.commands.home_cmd import hold_trajectory
    return hold_trajectory(machine, ticks * machine.period_s)


def _home(rig, machine, doc, axes=("x",)):
    watch = CardHoming(rig.card, homing_order(machine, list(axes)))
    sched = Scheduler(rig.card, Controller(machine, doc, Case.C), _hold(machine), _config(), clock=rig.clock, watch=watch)
    result = sched.run()
    watch.unfinished(result.ticks)
    return watch, result


@pytest.mark.parametrize("start_mm", [5.0, -3.0, -8.0])       # off the switch, off next to its edge, on it
def test_card_homing_finds_the_same_index_pulse_from_any_start(machine, doc, start_mm):
    rig = Rig(machine)
    move = linear_move(machine, [0.0, 0.0], [start_mm, 0.0], 3000.0, "to the start")
    jog = Scheduler(rig.card, Controller(machine, doc, Case.C), move, _config(), clock=rig.clock).run()
    assert jog.status is RunStatus.COMPLETED
    plant = rig.emulator.nodes[0].plant
    assert plant.position_mm == pytest.approx(start_mm, abs=0.01)

    watch, result = _home(rig, machine, doc)
    assert result.status is RunStatus.COMPLETED, result.message
    x = watch.results[0]
    assert x.ok and x.phases[-1]["event"] == "index pulse"
    events = [p["event"] for p in x.phases]
    assert events == (["home switch on", "home switch off", "index pulse"] if start_mm > -4 else
                      ["home switch off", "home switch on", "home switch off", "index pulse"])
    # the last switch edge is at the switch, to the latch velocity x 1 ms (1 um); the axis rests just past the pulse
    assert x.switch_count / CPM == pytest.approx(-4.0, abs=0.0011)
    assert -3.75 < plant.position_mm < -3.7

    apply_card_homes(rig.backend, machine, watch)
    assert x.home_count == x.index_count == -3.75 * CPM          # the pulse's count from power-on, exactly
    node = rig.emulator.nodes[0]
    assert node.count_offset == -3.75 * CPM - 10 * CPM and read_homed(rig.backend, 0) is True
    assert x.position_mm == pytest.approx(10.0 + plant.position_mm + 3.75, abs=1e-3)   # the home reads home_offset_mm
    assert read_homed(rig.backend, 1) is False                    # y was not homed


def test_a_homed_node_forgets_its_home_when_it_is_reset(machine, doc):
    rig = Rig(machine)
    watch, result = _home(rig, machine, doc, ("x", "y"))
    assert result.status is RunStatus.COMPLETED and [r.axis for r in watch.results] == ["y", "x"]   # sequence 0 first
    apply_card_homes(rig.backend, machine, watch)
    assert read_homed(rig.backend, 0) and read_homed(rig.backend, 1)
    rig.card.reset_nodes()
    rig.card.service(0.2)
    assert read_homed(rig.backend, 0) is False and rig.emulator.nodes[0].count_offset == 0


def test_a_search_that_finds_nothing_within_its_distance_is_a_homing_failure(doc):
    machine = _machine(**{"sequence = 1 ": "search_distance_mm = 2.0\nsequence = 1 "})
    rig = Rig(machine)
    watch, result = _home(rig, machine, doc)
    x = watch.results[0]
    assert result.status is RunStatus.COMPLETED and not x.ok         # the run ends at rest, the axis not homed
    assert x.message == "no home switch on within 2 mm moving negative (search_distance_mm / latch_distance_mm)"
    assert rig.emulator.nodes[0].plant.position_mm == pytest.approx(-2.0, abs=0.01)   # the whole search, no more


def test_homing_refuses_what_it_cannot_do(machine):
    with pytest.raises(MotionCardError, match=r"axis 'z': the machine has x, y"):
        homing_order(machine, ["z"])
    limit = _machine(**{"method = 5\nsearch": "method = 1\nsearch"})
    with pytest.raises(MotionCardError, match=r"axis x: homing method 1 \(a limit-switch method\) is not in the driver's"):
        CardHoming(Rig(limit).card, [0])
    assert homing_order(machine) == [1, 0]
    no_table = parse_machine(re.sub(r"\[axes\.x\.homing\][^\[]*", "", packaged_machines()["dyna1007"].read_text()))
    with pytest.raises(MotionCardError, match=r"axis x: the machine file has no \[axes\.x\.homing\] table"):
        homing_order(no_table)


def test_a_search_move_is_one_axis_rest_to_rest_within_its_distance():
    rows = search_move([1.0, 2.0], 0, -1, 20.0, 10.0, 500.0, 0.001)
    assert rows[0].tolist() == [1.0, 2.0] and rows[-1, 0] == pytest.approx(-9.0) and (rows[:, 1] == 2.0).all()
    v = np.diff(rows[:, 0]) / 0.001
    assert v.min() == pytest.approx(-20.0, rel=1e-3) and v.max() <= 1e-12
    assert np.abs(np.diff(v) / 0.001).max() <= 500.0 * 1.01
