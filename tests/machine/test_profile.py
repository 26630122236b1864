"""The device profile as a type: the machine file's text becomes a Profile member, the command line's
--profile too, and a Profile is the same text wherever it is written (logs, JSON, EDS names)."""

from __future__ import annotations

import json

import pytest

from machine.errors import MachineError
from machine.model import AXIS_PROFILES, PROFILES, Profile, load_machine, parse_machine
from machine.overrides import with_overrides
from motioncard.cli import build_parser


def test_a_loaded_axis_has_a_profile_member():
    for axis in load_machine().axes:
        assert axis.profile is Profile.CARD
    drives = with_overrides(load_machine(), {"axes.x.profile": "cia402"}, source="test")
    assert drives.axis("x").profile is Profile.CIA402 and drives.axis("y").profile is Profile.CARD


def test_a_profile_is_its_text_everywhere():
    assert [str(p) for p in Profile] == ["card", "cia402", "cia406"]
    assert json.dumps({"profile": Profile.CIA402}) == '{"profile": "cia402"}'
    assert f"motioncard-{Profile.CIA402}.eds" == "motioncard-cia402.eds"
    assert {Profile.CARD: 1}["card"] == 1 and Profile("cia406") is Profile.CIA406
    assert PROFILES == (Profile.CARD, Profile.CIA402) and AXIS_PROFILES == tuple(Profile)


def test_an_unknown_profile_in_the_file_is_one_line_naming_the_allowed_ones():
    text = open(load_machine().source, encoding="utf-8").read()
    bad = text.replace('[axes.x]\n', '[axes.x]\nprofile = "cia999"\n', 1)
    assert bad != text
    with pytest.raises(MachineError) as exc:
        parse_machine(bad, source="bad.toml")
    message = str(exc.value)
    assert "\n" not in message and "cia999" in message and all(p.value in message for p in AXIS_PROFILES)


@pytest.mark.parametrize("command", ["run", "emulate", "eds"])
def test_the_command_lines_profile_is_a_profile_member(command):
    args = build_parser().parse_args([command, "--profile", "cia402"])
    assert args.profile is Profile.CIA402
    with pytest.raises(SystemExit):
        build_parser().parse_args([command, "--profile", "cia406"])       # an encoder is not a whole axis's node
