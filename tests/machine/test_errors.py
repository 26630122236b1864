"""The error classes under MotionCardError: a caller tells a bus that cannot be used, a device that is not
what the machine file says, a broken plug-in and a run that cannot start from a bad argument (the base
class), and the command line still prints each as one line."""

from __future__ import annotations

from dataclasses import replace

import pytest

from driver.bus.config import BusChoice, choose_bus, open_bus
from driver.card.configuration import read_position_counts
from machine import errors as E
from machine.model import Profile, load_machine
from motioncard.run.runner import emulator_machine_file


def test_every_class_is_a_motioncard_error_and_the_families_are_apart():
    families = (E.BusError, E.DeviceError, E.PluginError, E.RunError, E.MachineError, E.DesignError)
    for cls in (*families, E.BusInitializationError):
        assert issubclass(cls, E.MotionCardError)
    assert issubclass(E.BusInitializationError, E.BusError)
    for a in families:
        assert [b for b in families if issubclass(a, b)] == [a]


def test_a_bus_configuration_that_names_no_interface_is_a_bus_initialization_error():
    with pytest.raises(E.BusInitializationError, match=r"^bus configuration: "):
        choose_bus(interface="no-such-interface", channel="x")


def test_a_bus_that_cannot_be_opened_is_a_bus_initialization_error(tmp_path):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    choice = BusChoice(config={"interface": "local", "channel": "mc-err", "directory": str(blocker)}, reason="test")
    with pytest.raises(E.BusInitializationError, match=r"^cannot open bus \(interface local, channel mc-err\): "):
        open_bus(choice)


class _Silent:
    """A backend whose node never answers its SDO (and one that refuses)."""
    node_ids = [7]

    def __init__(self, abort=None):
        self.abort = abort

    def sdo_upload(self, axis, index, sub, timeout_s):
        if self.abort:
            raise self.abort
        return None


def test_a_node_that_does_not_answer_is_a_device_error_naming_it():
    with pytest.raises(E.DeviceError, match=r"^node 7 does not answer SDO \(its position 0x6064\)"):
        read_position_counts(_Silent(), 0, Profile.CIA402, timeout_s=0.0)


def test_a_machine_changed_after_loading_is_a_run_error(tmp_path):
    machine = load_machine()
    path = tmp_path / "m.toml"
    path.write_text(open(machine.source, encoding="utf-8").read(), encoding="utf-8")
    loaded = load_machine(path)
    assert emulator_machine_file(loaded) == str(path)
    with pytest.raises(E.RunError, match=r"the machine in memory differs from this file"):
        emulator_machine_file(replace(loaded, name="changed"))
