"""A card that is not on CAN, added as a plug-in: the example package examples/vendor_card_backend
(installed by the README's test command) runs the paper's case C circle through `motioncard run`
exactly as the CAN card over the local bus with the emulator process does: the same plant behind
another backend, the same scheduler, controller and log."""

import json

import pytest

from driver.card.plugins import backend_plugins
from driver.recording.reader import read_log
from tests.helpers import localbus_env, motioncard_cli

pytestmark = [pytest.mark.integration]


def test_the_example_plugin_runs_case_c_exactly_as_the_can_card(tmp_path):
    assert "vendor-example" in backend_plugins(), \
        "the example backend is not installed: pip install -e examples/vendor_card_backend"
    env = localbus_env(tmp_path)
    common = ["--mode", "lockstep", "--case", "C", "--turns", "0.2", "--json"]
    plugin = motioncard_cli(env, "run", "--backend", "vendor-example", *common, "--log", str(tmp_path / "p.mcap"))
    can = motioncard_cli(env, "run", "-i", "local", *common, "--log", str(tmp_path / "c.mcap"))
    assert plugin.returncode == 0 and can.returncode == 0, plugin.stderr + can.stderr
    a, b = json.loads(plugin.stdout), json.loads(can.stdout)
    for key in ("contour_rms_mm", "contour_max_mm", "tracking_rms_mm", "samples", "stale_samples"):
        assert a[key] == b[key], key
    p, c = read_log(tmp_path / "p.mcap"), read_log(tmp_path / "c.mcap")
    assert [m["position_mm"] for m in p.decoded("/axis/x")] == [m["position_mm"] for m in c.decoded("/axis/x")]
    assert p.metadata["backend"]["distribution"] == "motioncard-vendor-example"
    assert p.metadata["run"]["bus"] == "backend:vendor-example" and "backend" not in c.metadata
    assert not list(p.decoded("/can")) and list(c.decoded("/can"))          # no frames: it is not on CAN
