"""A machine that mixes card nodes and CiA 402 drives (a retrofit that replaced one servo pack by a
drive): one run drives both on one SYNC, each axis in its own frames; a drive that takes SYNC
without a counter cannot share the bus with card nodes, which echo it: refused before anything moves."""

import json
import os

import pytest

from driver.recording.reader import read_log
from machine.model import default_machine_path
from tests.helpers import localbus_env, motioncard_cli

from .conftest import REPO, EmulatorProcess, start_standin

pytestmark = [pytest.mark.integration]
PAPER = default_machine_path().read_text()


def _machine(tmp_path, text, name):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_card_x_and_drive_y_run_case_c_together_and_replay(tmp_path):
    env = localbus_env(tmp_path)
    mixed = _machine(tmp_path, PAPER.replace("[axes.y]\n", '[axes.y]\nprofile = "cia402"\n', 1), "mixed.toml")
    common = ["run", "-i", "local", "--mode", "lockstep", "--case", "C", "--turns", "0.2", "--json"]
    p = motioncard_cli(env, *common, "--machine", mixed, "--log", str(tmp_path / "mixed.mcap"))
    card = motioncard_cli(env, *common, "--log", str(tmp_path / "card.mcap"))
    assert p.returncode == 0 and card.returncode == 0, p.stderr + card.stderr
    out, ref = json.loads(p.stdout), json.loads(card.stdout)
    assert out["status"] == "completed" and out["stale_samples"] == 0
    # the same plant behind a drive's frames: y's command in inc/s rounds differently from a D/A code
    assert out["contour_rms_mm"] == pytest.approx(ref["contour_rms_mm"], rel=1e-3)
    c = read_log(tmp_path / "mixed.mcap")
    sent = {(f["id"], f["dlc"]) for f in c.decoded("/can") if f["direction"] == "tx"}
    assert (0x201, 8) in sent and (0x202, 6) in sent          # x: card command; y: controlword + target velocity
    configured = [e["message"] for e in c.decoded("/events") if e["name"] == "canopen.configured"]
    assert len(configured) == 1 and configured[0].startswith("node 2: device type 0x00020192")
    check = motioncard_cli(env, "replay", str(tmp_path / "mixed.mcap"), "--check", "--json")
    assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stdout + check.stderr
    home = motioncard_cli(env, "home", "-i", "local", "--machine", mixed, "--attach")
    assert home.returncode == 2 and "mixes node profiles (card, cia402)" in home.stderr


def test_a_drive_without_a_sync_counter_beside_card_nodes_is_refused_before_anything_moves(tmp_path, monkeypatch):
    env = localbus_env(tmp_path)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")     # the stand-in's modules
    bus = {"interface": "local", "channel": "mx" + tmp_path.name[-6:]}
    x_only = _machine(tmp_path, PAPER[:PAPER.index("[axes.y]")], "x.toml")
    mixed = _machine(tmp_path, PAPER.replace("[axes.y]\n", '[axes.y]\nprofile = "cia402"\n', 1), "mixed.toml")
    monkeypatch.setenv("MOTIONCARD_LOCALBUS_DIR", env["MOTIONCARD_LOCALBUS_DIR"])     # the emulator's too
    emulator = EmulatorProcess(bus, machine=x_only)                       # node 1: a card node
    drive, _ = start_standin("thirdparty_drive", bus, "--nodes", "2")
    try:
        p = motioncard_cli(env, "run", "--attach", "-i", "local", "-c", bus["channel"], "--machine", mixed,
                           "--mode", "lockstep", "--turns", "0.1", "--log", str(tmp_path / "refused.mcap"))
        errors = [ln for ln in p.stderr.splitlines() if ln.startswith("motioncard: error:")]
        assert p.returncode == 2 and len(errors) == 1, p.stderr
        assert "node(s) 2: CiA 402 drive(s) that take SYNC without a counter" in errors[0]
        assert "card node(s) 1 echo the counter" in errors[0]
    finally:
        drive.terminate()
        drive.communicate(timeout=30)
        emulator.terminate()
