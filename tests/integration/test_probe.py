"""Two terminals: `motioncard emulate` in one, `motioncard probe` in the other."""

import json
import subprocess
import sys

import pytest

from tests.integration.conftest import EmulatorProcess

pytestmark = [pytest.mark.integration]


def _probe(bus_config, *extra):
    return subprocess.run([sys.executable, "-m", "motioncard.cli", "probe", "-i", bus_config["interface"],
                           "-c", bus_config["channel"], *extra], capture_output=True, text=True, timeout=600)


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
            assert ident["tpdo1_mapping"] == ["0x20100020", "0x20110010", "0x20120008", "0x20130008"]
        text = _probe(bus_config, "--timeout-s", "3")
        assert text.returncode == 0 and "node 1 (axis x): OPERATIONAL" in text.stdout
        assert "identity: device type 0x00000000, vendor 0x00000000, product 0x4D430001" in text.stdout
    finally:
        rc, err = emu.terminate()
    assert rc == 0, err


def test_probe_without_emulator_exits_non_zero(bus_config):
    proc = _probe(bus_config, "--cycles", "3", "--timeout-s", "0.2")
    assert proc.returncode == 1
    assert "DID NOT ANSWER" in proc.stdout and "identity: no SDO answer" in proc.stdout
