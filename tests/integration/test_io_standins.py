"""`motioncard run --attach --machine dyna1007-io` completes case C against a CiA 401 module and CiA
406 encoders that motioncard did not write (``thirdparty_io``: python canopen's LocalNode from
vendor-style EDS files, the project's plant behind it), configuring them by SDO: on the local bus
and, in vcan-vm, on vcan0."""

import json

import pytest

from driver.recording.reader import read_log
from tests.helpers import motioncard_cli

from .conftest import start_standin

pytestmark = [pytest.mark.integration]


def test_the_driver_configures_and_runs_third_party_cia401_and_cia406_devices(bus_config, tmp_path):
    devices, env = start_standin("thirdparty_io", bus_config)
    try:
        log = tmp_path / "aio8.mcap"
        p = motioncard_cli(env, "run", "--attach", "--machine", "dyna1007-io", "--case", "C", "--mode", "lockstep",
                           "--turns", "0.5", "--json", "-i", bus_config["interface"], "-c", bus_config["channel"],
                           "--log", str(log), timeout=900)
        assert p.returncode == 0, p.stderr
        out = json.loads(p.stdout)
        assert out["status"] == "completed" and out["contour_rms_mm"] < 0.005 and out["stale_samples"] == 0
        configured = [e["message"] for e in read_log(log).decoded("/events") if e["name"] == "canopen.configured"]
        assert [m.split(":")[0] for m in configured] == ["node 10", "node 1", "node 2"]
        assert "vendor 0x00000E5A" in configured[0] and "vendor 0x00000B17" in configured[1]
    finally:
        devices.terminate()
        _, err = devices.communicate(timeout=30)
    assert devices.returncode == 0, err


def test_the_driver_homes_on_third_party_cia401_inputs_and_sets_the_cia406_preset(tmp_path):
    """Local bus only (a homing in vcan-vm takes minutes; the bus is the one case C proved above). The
    home switches are moved to -4 mm so the searches are short; the stand-in encoder's EDS has no
    homed flag (0x2019), so only the preset and the position after it are checked."""
    from tests.integration.test_io_homing import EDGE_COUNTS, HOME_MM, _machine
    machine = _machine(tmp_path)
    bus = {"interface": "local", "channel": "sth" + tmp_path.name[-5:]}
    devices, env = start_standin("thirdparty_io", bus, "--machine", machine)
    try:
        p = motioncard_cli(env, "home", "--attach", "--machine", machine, "--mode", "lockstep", "--json",
                           "-i", bus["interface"], "-c", bus["channel"], "--log", str(tmp_path / "home.mcap"), timeout=900)
        assert p.returncode == 0, p.stdout + p.stderr
        axes = {a["axis"]: a for a in json.loads(p.stdout)["axes"]}
        for a in axes.values():
            assert a["ok"] and a["phases"][-1]["event"] == "home switch off", a
            assert HOME_MM * 2000 <= a["home_count"] <= HOME_MM * 2000 + EDGE_COUNTS, a
            assert abs(a["position_mm"] - HOME_MM) < 0.1, a                # the preset took
    finally:
        devices.terminate()
        _, err = devices.communicate(timeout=30)
    assert devices.returncode == 0, err
