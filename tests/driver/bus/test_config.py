"""Bus selection follows python-can: flags, then can.rc / environment / config files, then our default."""

import argparse

import can
import pytest

from driver.bus.config import add_bus_args, choose_bus, socketcan_available


@pytest.fixture(autouse=True)
def clean_config(monkeypatch, tmp_path):
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))          # no ~/.canrc of the developer's
    monkeypatch.setattr(can, "rc", {})
    monkeypatch.setattr("can.util.CONFIG_FILES", [str(tmp_path / ".canrc")])


def parse(*argv):
    p = argparse.ArgumentParser()
    add_bus_args(p)
    return p.parse_args(list(argv))


@pytest.mark.vcan
def test_nothing_configured_uses_vcan0_if_present_else_local():
    choice = choose_bus(parse())
    if socketcan_available():
        assert (choice.interface, choice.channel) == ("socketcan", "vcan0")
    else:
        assert (choice.interface, choice.channel) == ("local", "mc0")
        assert "no SocketCAN vcan0" in choice.describe()


def test_command_line_flags_win(monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "socketcan")
    choice = choose_bus(parse("-i", "virtual", "-c", "x1", "-b", "500000"))
    assert (choice.interface, choice.channel, choice.config["bitrate"]) == ("virtual", "x1", 500000)
    assert "command line" in choice.reason


def test_environment_is_honoured(monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "envchan")
    choice = choose_bus(parse())
    assert (choice.interface, choice.channel) == ("virtual", "envchan")
    assert "python-can configuration" in choice.reason


def test_canrc_file_is_honoured(tmp_path):
    (tmp_path / ".canrc").write_text("[default]\ninterface = virtual\nchannel = fromfile\n")
    choice = choose_bus(parse())
    assert (choice.interface, choice.channel) == ("virtual", "fromfile")


def test_local_without_channel_gets_the_default_channel():
    choice = choose_bus(parse("-i", "local"))
    assert choice.channel == "mc0"
