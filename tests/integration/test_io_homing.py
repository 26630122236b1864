"""Homing, limit switches and the E-stop of the paper's mill on a CiA 401 module with CiA 406
encoders (dyna1007-io), end to end with the emulator as a real process on the local bus: the
switches come over the module's digital inputs (0x6000:1), the zero is the encoders' preset
(0x6003). From two start positions (off the switch, on it) `motioncard home` finds one machine zero to the latch
velocity's resolution (1 mm/s x 1 ms = 2 counts: the first sample past the edge lies up to one step
beyond it, and each preset can shift the encoder's counting by that much, so a home reads within 2
counts of the edge either way); require_homing holds until an encoder is reset;
a limit switch wired to the module stops a jog (exit 4) and the E-stop on its input is reported by
`motioncard status`. The home switches are moved next to the power-on position (-4 mm) and x's
positive limit switch to +3 mm so that every move is short."""

import signal
import time

import pytest

from driver.recording.reader import read_log
from machine.model import packaged_machines
from tests.integration.conftest import EmulatorProcess
from tests.integration.test_homing import _home, _motioncard, _reset_node, _status, _wait_for_nodes

pytestmark = [pytest.mark.integration]

HOME_MM = -4.0                  # the home switch edges (method 21: home is where the switch goes inactive)
COUNTS_PER_MM = 2000
EDGE_COUNTS = 2                 # latch velocity (1 mm/s) x 1 ms, in counts: where the edge is seen


def _machine(tmp_path) -> str:
    text = packaged_machines()["dyna1007-io"].read_text()
    text = text.replace("home_switch_mm = -95", "home_switch_mm = -4").replace("home_switch_mm = -70", "home_switch_mm = -4")
    text = text.replace("home_offset_mm = -95.0", f"home_offset_mm = {HOME_MM}").replace(
        "home_offset_mm = -70.0", f"home_offset_mm = {HOME_MM}")
    text = text.replace("positive_limit_mm = 105", "positive_limit_mm = 3", 1)     # x only
    text = text.replace("# require_homing = true", "require_homing = true", 1)
    path = tmp_path / "io-near.toml"
    path.write_text(text)
    return str(path)


def test_homing_limits_and_estop_on_the_module_inputs_and_the_encoder_preset(tmp_path):
    bus = {"interface": "local", "channel": "hio" + tmp_path.name[-5:]}
    machine = _machine(tmp_path)
    emulator = EmulatorProcess(bus, "--idle-poll-us", "300", "--sync-timeout-ms", "100000", machine=machine)
    common = ["--attach", "-i", bus["interface"], "-c", bus["channel"], "--machine", machine, "--mode", "lockstep"]
    try:
        _wait_for_nodes(bus, machine, None)
        refused = _motioncard("jog", "x", "--to", "1", *common, "--log", str(tmp_path / "refused.mcap"))
        assert refused.returncode == 2 and "require_homing: axis x, y not homed" in refused.stderr, refused.stderr

        zeros, positions = [], []
        for move in (["--by", "2"], ["--to", "-8"]):      # off the switch (search it first), on it (leave it)
            jog = _motioncard("jog", "x", *move, *common, "--json", "--log", str(tmp_path / f"jog{move[1]}.mcap"))
            assert jog.returncode == 0, jog.stdout + jog.stderr
            log = tmp_path / f"home{move[1]}.mcap"
            axes = _home(common, log)
            x = axes["x"]
            assert x["phases"][-1]["event"] == "home switch off"          # no index: the switch edge is home
            assert x["home_count"] == x["switch_count"]
            zeros.append(x["home_count"])
            positions.append(x["position_mm"])
            assert abs(axes["y"]["home_count"] - HOME_MM * COUNTS_PER_MM) <= EDGE_COUNTS
            events = read_log(log).decoded("/events")
            assert sum(e["name"] == "homed" for e in events) == 2
        # before the first preset the counting is the power-on one: home just past the edge
        assert HOME_MM * COUNTS_PER_MM <= zeros[0] <= HOME_MM * COUNTS_PER_MM + EDGE_COUNTS, zeros
        assert all(abs(z - HOME_MM * COUNTS_PER_MM) <= EDGE_COUNTS for z in zeros), zeros
        assert all(abs(p - HOME_MM) < 0.1 for p in positions), positions     # at rest just past home

        status = _status(bus, machine, None)
        assert [(n["axis"], n["homed"]) for n in status["nodes"]] == [("x", True), ("y", True)]
        here = status["nodes"][0]["position_mm"]
        assert abs(here - positions[-1]) < 0.01                              # the preset holds between runs

        # x's positive limit switch (module input 1) at +3 mm: a jog past it stops there (exit 4)
        hit = _motioncard("jog", "x", "--to", "5", *common, "--json", "--log", str(tmp_path / "limit.mcap"))
        assert hit.returncode == 4, hit.stdout + hit.stderr
        c = read_log(tmp_path / "limit.mcap")
        assert any(e["name"] == "limit" for e in c.decoded("/events")), [e["name"] for e in c.decoded("/events")]
        assert 3.0 <= c.decoded("/axis/x")[-1]["position_mm"] < 3.5
        status = _status(bus, machine, None)
        assert status["nodes"][0]["inputs"] == ["positive_limit"]
        back = _motioncard("jog", "x", "--by", "-1", *common, "--log", str(tmp_path / "back.mcap"))
        assert back.returncode == 0, back.stdout + back.stderr

        # the E-stop (module input 7) on every axis
        emulator.proc.send_signal(signal.SIGUSR1)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            status = _status(bus, machine, None)
            if status and all(n["inputs"] == ["estop"] for n in status["nodes"]):
                break
            time.sleep(0.3)
        assert all(n["inputs"] == ["estop"] and "release the E-stop" in n["needs"] for n in status["nodes"]), status
        stopped = _motioncard("jog", "y", "--by", "1", *common, "--log", str(tmp_path / "estop.mcap"))
        assert stopped.returncode in (2, 5), stopped.stdout + stopped.stderr
        emulator.proc.send_signal(signal.SIGUSR2)

        _reset_node(bus, 1)                             # x's encoder forgets its preset
        after = _motioncard("jog", "x", "--to", "0", *common, "--log", str(tmp_path / "after.mcap"))
        assert after.returncode == 2 and "require_homing: axis x not homed" in after.stderr, after.stderr
        status = _status(bus, machine, None)
        assert [(n["axis"], n["homed"]) for n in status["nodes"]] == [("x", False), ("y", True)]
    finally:
        emulator.terminate()
