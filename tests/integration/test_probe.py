"""Two terminals: `motioncard emulate` in one, `motioncard probe` in the other."""

import json

import pytest

from tests.integration.conftest import EmulatorProcess, local_bus_only
from tests.helpers import motioncard_cli

pytestmark = [pytest.mark.integration]


def _probe(bus_config, *extra):
    return motioncard_cli(None, "probe", "-i", bus_config["interface"], "-c", bus_config["channel"], *extra)


@local_bus_only
def test_probe_reports_operational_nodes(bus_config):
    emu = EmulatorProcess(bus_config)
    try:
        proc = _probe(bus_config, "--json", "--timeout-s", "3")
        assert proc.returncode == 0, proc.stdout + proc.stderr
        report = json.loads(proc.stdout)
        assert report["cycles"] == 100
        assert [n["state"] for n in report["nodes"]] == ["OPERATIONAL", "OPERATIONAL"]
        assert all(n["fresh_cycles"] == 100 and n["counters"] is not None for n in report["nodes"])
        assert report["rtt_us"]["n"] == 100
        for n in report["nodes"]:                    # read by SDO before the nodes were started
            ident = n["identity"]
            assert ident["sdo"] == "ok" and ident["product_code"] == 0x4D430001 and ident["serial"] == n["node_id"]
            assert ident["name"].endswith(f"axis {n['axis']}")
            assert ident["mapping"]["tpdo1"]["objects"] == ["0x2010:0/32", "0x2011:0/16", "0x2012:0/8", "0x2013:0/8"]
            assert ident["profile"] == "card" and ident["mapping"]["rpdo1"]["cob_id"] == 0x200 + n["node_id"]
        text = _probe(bus_config, "--timeout-s", "3")
        assert text.returncode == 0 and "node 1 (axis x): OPERATIONAL" in text.stdout
        assert "identity: device type 0x00000000 (card), vendor 0x00000000, product 0x4D430001" in text.stdout
        assert "TPDO1: COB-ID 0x181, type 1, maps 0x2010:0/32" in text.stdout
    finally:
        rc, err = emu.terminate()
    assert rc == 0, err


@local_bus_only
def test_probe_without_emulator_exits_non_zero(bus_config):
    proc = _probe(bus_config, "--cycles", "3", "--timeout-s", "0.2")
    assert proc.returncode == 1
    assert "DID NOT ANSWER" in proc.stdout and "identity: no SDO answer" in proc.stdout


def test_probe_configures_and_reports_cia402_drives():
    config = {"interface": "local", "channel": "probe402"}
    emu = EmulatorProcess(config, "--profile", "cia402")
    try:
        proc = _probe(config, "--json", "--timeout-s", "3", "--cycles", "20")
        assert proc.returncode == 0, proc.stdout + proc.stderr
        for n in json.loads(proc.stdout)["nodes"]:
            ident = n["identity"]
            assert ident["profile"] == "cia402" and ident["device_type"] == 0x00020192
            assert ident["mapping"]["rpdo1"]["objects"] == ["0x6040:0/16", "0x60FF:0/32"]
            assert ident["mapping"]["tpdo1"] == {"cob_id": 0x180 + n["node_id"], "valid": True, "transmission": 1,
                                                 "objects": ["0x6041:0/16", "0x6064:0/32"]}
            assert n["fresh_cycles"] == 20 and n["status"] == []                 # never enabled by probe
            assert n["drive_state"] == "READY_TO_SWITCH_ON"
    finally:
        rc, err = emu.terminate()
    assert rc == 0, err


def test_probe_reports_a_machine_that_mixes_card_nodes_and_drives(tmp_path):
    from machine.model import default_machine_path
    mixed = tmp_path / "mixed.toml"
    mixed.write_text(default_machine_path().read_text().replace("[axes.y]\n", '[axes.y]\nprofile = "cia402"\n', 1))
    config = {"interface": "local", "channel": "probemix"}
    emu = EmulatorProcess(config, machine=str(mixed))
    try:
        proc = _probe(config, "--machine", str(mixed), "--json", "--timeout-s", "3", "--cycles", "20")
        assert proc.returncode == 0, proc.stdout + proc.stderr
        card, drive = json.loads(proc.stdout)["nodes"]
        assert card["identity"]["profile"] == "card" and drive["identity"]["profile"] == "cia402"
        assert drive["identity"]["mapping"]["rpdo1"]["objects"] == ["0x6040:0/16", "0x60FF:0/32"]
        assert card["fresh_cycles"] == 20 and drive["fresh_cycles"] == 20
        assert drive["drive_state"] == "READY_TO_SWITCH_ON"
    finally:
        rc, err = emu.terminate()
    assert rc == 0, err
