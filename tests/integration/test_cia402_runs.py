"""`motioncard run --attach --profile cia402` completes case C against a CiA 402 drive that
motioncard did not write (``thirdparty_drive``: python canopen's LocalNode from a vendor-style EDS,
the project's plant behind it), configuring it by SDO and handling what the drive lacks (the
lockstep Table I on the emulated drives is in test_run.py, beside the card's)."""

import json

import pytest

from driver.recording.reader import read_log

from .conftest import start_standin
from tests.helpers import motioncard_cli

pytestmark = [pytest.mark.integration]


def motioncard(env, *args, timeout=900):
    return motioncard_cli(env, *args, timeout=timeout)


def test_the_driver_configures_and_runs_a_third_party_cia402_drive(bus_config, tmp_path):
    slave, env = start_standin("thirdparty_drive", bus_config, "--nodes", "1", "2")
    try:
        log = tmp_path / "xd40.mcap"
        proc = motioncard(env, "run", "--attach", "--case", "C", "--profile", "cia402", "--mode", "lockstep",
                          "--turns", "0.5", "--json", "-i", bus_config["interface"], "-c", bus_config["channel"],
                          "--log", str(log))
        assert proc.returncode == 0, proc.stderr
        out = json.loads(proc.stdout)
        assert out["status"] == "completed" and out["contour_rms_mm"] < 0.005
        events = [e["message"] for e in read_log(log).decoded("/events") if e["name"] == "canopen.configured"]
        assert len(events) == 2
        assert "vendor 0x00000FAB" in events[0] and "SYNC without counter" in events[0]
        assert "0x1400:5" in events[0] and "0x1006:0" in events[0]          # optional, absent on this drive
        sent = [f for f in read_log(log).decoded("/can") if f["direction"] == "tx"]
        assert any(f["id"] == 0x080 and f["dlc"] == 0 for f in sent)            # no 0x1019: SYNC without counter
    finally:
        slave.terminate()
        _, err = slave.communicate(timeout=30)
    assert slave.returncode == 0, err
