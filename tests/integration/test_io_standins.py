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
