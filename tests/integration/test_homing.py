"""Homing, end to end with the emulator as a real process, on both device profiles: `motioncard home`
from three start positions (off the home switch far away, off it next to its edge, on it) finds the
same machine zero to within one encoder count, measured on the node's own count; a machine file with
require_homing = true refuses `jog --to` before homing and after a node reset (exit 2, nothing moves)
and allows it in between. The home switches are moved next to the power-on position (-4 mm, the first
index pulse above the edge at -3.75 mm) so the searches are short.
On the local bus only: homing is the same over any bus, and in vcan-vm one homing took over 10 min."""

import json
import time

import can
import pytest

from driver.recording.reader import read_log
from machine.model import packaged_machines
from tests.integration.conftest import START_TIMEOUT_S, EmulatorProcess
from tests.helpers import motioncard_cli

pytestmark = [pytest.mark.integration]

HOME_MM = -3.75                 # the first index pulse above the home switch edge at -4 mm (pitch 5, offset 1.25)
COUNTS_PER_MM = 2000
G28_MM = {"x": 2.5, "y": -1.5}
MACHINE_PROGRAM = "G21 G90 (machine coordinates)\nG53 G0 X1 Y-2\nG1 X3 F1200\nG28\nM2\n"


def _machine(tmp_path, require: bool) -> str:
    text = packaged_machines()["dyna1007"].read_text()
    text = text.replace("home_switch_mm = -95", "home_switch_mm = -4").replace("home_switch_mm = -70", "home_switch_mm = -4")
    text = text.replace("home_offset_mm = -93.75", f"home_offset_mm = {HOME_MM}").replace(
        "home_offset_mm = -68.75", f"home_offset_mm = {HOME_MM}")
    for axis, g28 in G28_MM.items():                   # where a program's G28 goes (machine coordinates)
        text = text.replace(f"[axes.{axis}.dac]", f"g28_mm = {g28}\n\n[axes.{axis}.dac]", 1)
    if require:
        text = text.replace("# require_homing = true", "require_homing = true", 1)
    path = tmp_path / ("required.toml" if require else "near.toml")
    path.write_text(text)
    return str(path)


def _motioncard(*args, timeout=START_TIMEOUT_S + 300):
    return motioncard_cli(None, *args, timeout=timeout)


def _home(common, log):
    proc = _motioncard("home", *common, "--json", "--log", str(log))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads(proc.stdout)
    assert [a["axis"] for a in result["axes"]] == ["y", "x"] and all(a["ok"] for a in result["axes"]), result
    return {a["axis"]: a for a in result["axes"]}


def _status(bus, machine, profile):
    proc = _motioncard("status", "-i", bus["interface"], "-c", bus["channel"], "--machine", machine,
                       "--cycles", "5", "--json")
    return json.loads(proc.stdout) if proc.returncode == 0 and proc.stdout else None


def _wait_for_nodes(bus, machine, profile):
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        status = _status(bus, machine, profile)
        if status and all(n["answered"] for n in status["nodes"]):
            return
        time.sleep(0.5)
    raise AssertionError("the emulator's nodes did not answer")


def _reset_node(bus_config, node_id):
    with can.Bus(**bus_config) as bus:                 # NMT reset node (CiA 301), with python-can
        bus.send(can.Message(arbitration_id=0x000, data=[0x81, node_id], is_extended_id=False))


@pytest.mark.parametrize("profile", ["card", "cia402"])
def test_homing_from_three_start_positions_finds_one_machine_zero_and_require_homing_holds(tmp_path, profile):
    bus = {"interface": "local", "channel": "hm" + profile[:2] + tmp_path.name[-5:]}
    machine = _machine(tmp_path, require=True)
    emulator = EmulatorProcess(bus, "--idle-poll-us", "300", "--sync-timeout-ms", "100000", "--profile", profile,
                               machine=machine)
    common = ["--attach", "-i", bus["interface"], "-c", bus["channel"], "--machine", machine, "--profile", profile,
              "--mode", "lockstep"]
    try:
        _wait_for_nodes(bus, machine, profile)
        refused = _motioncard("jog", "x", "--to", "5", *common, "--log", str(tmp_path / "refused.mcap"))
        assert refused.returncode == 2, refused.stdout + refused.stderr
        assert "require_homing: axis x, y not homed" in refused.stderr
        c = read_log(tmp_path / "refused.mcap")
        assert c.recovery.complete and any(e["name"] == "refused" for e in c.decoded("/events"))
        assert not c.topic("/timing")                  # not one tick: nothing moved

        zeros, positions = [], []
        for move in (["--by", "5"], ["--to", "-3.0"], ["--to", "-8"]):   # off far, off next to the edge, on the switch
            jog = _motioncard("jog", "x", *move, *common, "--json", "--log", str(tmp_path / f"jog{move[1]}.mcap"))
            assert jog.returncode == 0, jog.stdout + jog.stderr      # --by before homing; --to once homed
            log = tmp_path / f"home{move[1]}.mcap"
            axes = _home(common, log)
            zeros.append(axes["x"]["home_count"])
            positions.append(axes["x"]["position_mm"])
            assert axes["y"]["home_count"] == pytest.approx(HOME_MM * COUNTS_PER_MM, abs=1)
            events = read_log(log).decoded("/events")
            assert sum(e["name"] == "homed" for e in events) == 2
            if profile == "card":                       # the driver's own phases, each an event
                assert [p["event"] for p in axes["x"]["phases"]][-1] == "index pulse"
                assert axes["x"]["index_count"] == axes["x"]["home_count"]
        assert max(zeros) - min(zeros) <= 1, zeros      # one machine zero, to one count
        assert zeros[0] == pytest.approx(HOME_MM * COUNTS_PER_MM, abs=1)   # the emulated machine's index pulse
        assert all(abs(p - HOME_MM) < 0.1 for p in positions), positions  # at rest just past home

        # homed: a program in machine coordinates starts where the axes stand and ends at G28's position
        program = tmp_path / "machine.ngc"
        program.write_text(MACHINE_PROGRAM)
        g28 = _motioncard("run", "--gcode", str(program), "--case", "C", *common, "--json", "--log",
                          str(tmp_path / "g28.mcap"))
        assert g28.returncode == 0, g28.stdout + g28.stderr
        c = read_log(tmp_path / "g28.mcap")
        for axis, where in G28_MM.items():
            signals = c.decoded(f"/axis/{axis}")
            assert signals[-1]["reference_mm"] == pytest.approx(where, abs=1e-9)
            assert signals[-1]["position_mm"] == pytest.approx(where, abs=0.01)
        y = [m["reference_mm"] for m in c.decoded("/axis/y")]
        assert abs(y[0] - HOME_MM) < 0.1                      # not shifted: from where y stood after homing
        assert min(abs(v + 2.0) for v in y) < 1e-9              # G53 Y-2, held along G1 X3
        check = _motioncard("replay", str(tmp_path / "g28.mcap"), "--check", "--json")
        assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stdout + check.stderr

        _reset_node(bus, 1)                             # x's node forgets its home
        after = _motioncard("jog", "x", "--to", "0", *common, "--log", str(tmp_path / "after.mcap"))
        assert after.returncode == 2 and "require_homing: axis x not homed" in after.stderr, after.stderr
        again = _motioncard("run", "--gcode", str(program), *common, "--log", str(tmp_path / "unhomed.mcap"))
        assert again.returncode == 2, again.stdout + again.stderr
        assert "the program addresses machine coordinates: axis x not homed" in again.stderr
        status = _status(bus, machine, profile)
        assert [(n["axis"], n["homed"]) for n in status["nodes"]] == [("x", False), ("y", True)]
        assert status["nodes"][0]["needs"] == ["home axis x (require_homing): motioncard home --attach"]
        assert status["nodes"][1]["needs"] == []
    finally:
        emulator.terminate()

