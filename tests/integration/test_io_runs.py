"""The paper's mill retrofitted with standard CANopen I/O (dyna1007-io: a CiA 401 analog output
module and two CiA 406 encoders, emulated as separate nodes around the same servo packs): case C
runs over the local bus exactly as on card nodes, configured by SDO, six frames per SYNC; a node
that is not what the machine file says is refused with one line before anything moves."""

import json

import pytest

from driver.recording.reader import read_log
from machine.model import default_machine_path
from tests.helpers import localbus_env, motioncard_cli

from .conftest import EmulatorProcess

pytestmark = [pytest.mark.integration]
IO_TEXT = (default_machine_path().parent / "dyna1007-io.toml").read_text()


def test_case_c_on_cia401_406_io_is_the_card_profiles_run_and_replays(tmp_path):
    env = localbus_env(tmp_path)
    common = ["run", "-i", "local", "--mode", "lockstep", "--case", "C", "--turns", "0.2", "--json"]
    io = motioncard_cli(env, *common, "--machine", "dyna1007-io", "--log", str(tmp_path / "io.mcap"))
    card = motioncard_cli(env, *common, "--log", str(tmp_path / "card.mcap"))
    assert io.returncode == 0 and card.returncode == 0, io.stderr + card.stderr
    a, b = json.loads(io.stdout), json.loads(card.stdout)
    for key in ("contour_rms_mm", "contour_max_mm", "tracking_rms_mm", "samples", "stale_samples"):
        assert a[key] == b[key], key
    c = read_log(tmp_path / "io.mcap")
    configured = [e["message"] for e in c.decoded("/events") if e["name"] == "canopen.configured"]
    assert [m.split(":")[0] for m in configured] == ["node 10", "node 1", "node 2"]
    assert "device type 0x000B0191" in configured[0] and "device type 0x00080196" in configured[1]
    # per SYNC: the module's analog outputs (8 bytes) and servo-on (1), its inputs, each encoder's position
    frames = {}
    for f in c.decoded("/can"):
        frames[(f["id"], f["direction"], f["dlc"])] = frames.get((f["id"], f["direction"], f["dlc"]), 0) + 1
    syncs = frames[(0x080, "tx", 1)]
    for key in ((0x30A, "tx", 8), (0x20A, "tx", 1), (0x18A, "rx", 1), (0x181, "rx", 4), (0x182, "rx", 4)):
        assert abs(frames[key] - syncs) <= 3, (key, frames[key], syncs)
    check = motioncard_cli(env, "replay", str(tmp_path / "io.mcap"), "--check", "--json")
    assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stdout + check.stderr
    eds = motioncard_cli(env, "eds", "--machine", "dyna1007-io", "--module")
    assert eds.returncode == 0 and "CiA 401 analog output module" in eds.stdout


def _mixed(tmp_path, y_profile: str) -> str:
    """dyna1007-io with y moved off the module onto a node of ``y_profile`` (x stays on the module)."""
    text = IO_TEXT.replace('[axes.y]\nprofile = "cia406"', f'[axes.y]\nprofile = "{y_profile}"', 1)
    text = text[:text.index("[axes.y.io]")] + text[text.index("[axes.y.dac]"):]
    path = tmp_path / f"io-{y_profile}.toml"
    path.write_text(text)
    return str(path)


def _refused(tmp_path, monkeypatch, emulated: str) -> str:
    """`motioncard run --attach` with dyna1007-io against an emulator of the machine file ``emulated``:
    the one error line it must stop with (exit 2)."""
    env = localbus_env(tmp_path)
    monkeypatch.setenv("MOTIONCARD_LOCALBUS_DIR", env["MOTIONCARD_LOCALBUS_DIR"])
    bus = {"interface": "local", "channel": "iow" + tmp_path.name[-5:]}
    emulator = EmulatorProcess(bus, machine=emulated)
    try:
        p = motioncard_cli(env, "run", "--attach", "-i", "local", "-c", bus["channel"], "--machine", "dyna1007-io",
                           "--mode", "lockstep", "--turns", "0.1", "--log", str(tmp_path / "refused.mcap"))
    finally:
        emulator.terminate()
    errors = [ln for ln in p.stderr.splitlines() if ln.startswith("motioncard: error:")]
    assert p.returncode == 2 and len(errors) == 1, p.stderr
    return errors[0]


def test_a_card_node_where_the_machine_file_has_an_encoder_is_refused_before_anything_moves(tmp_path, monkeypatch):
    # on the bus: the module and x's encoder, but y is still a card node
    error = _refused(tmp_path, monkeypatch, _mixed(tmp_path, "card"))
    assert "node 2 (axis y): device type 0x00000000 is not a CiA 406 encoder" in error


def test_a_module_whose_output_range_differs_from_the_file_is_refused_before_anything_moves(tmp_path, monkeypatch):
    # on the bus: a module whose output 1 is +-9 V (its 0x6447:1 says 9000 mV); the file says +-10 V
    start = IO_TEXT.index("[axes.x.dac]")
    path = tmp_path / "nine.toml"
    path.write_text(IO_TEXT[:start] + IO_TEXT[start:].replace("range_v = 10.0", "range_v = 9.0", 1))
    error = _refused(tmp_path, monkeypatch, str(path))
    assert error.endswith("node 10 ([io] module_node_id): analog output 1 (axis x): the module's range is +-9 V "
                          "(0x6447:1 = 9000), the machine file's axes.x.dac.range_v is 10 V"), error


@pytest.mark.parametrize("y_profile", ["card", "cia402"])
def test_an_axis_on_the_module_beside_a_card_node_or_a_drive_runs_case_c_on_one_sync(tmp_path, y_profile):
    env = localbus_env(tmp_path)
    common = ["run", "-i", "local", "--mode", "lockstep", "--case", "C", "--turns", "0.2", "--json"]
    p = motioncard_cli(env, *common, "--machine", _mixed(tmp_path, y_profile), "--log", str(tmp_path / "mixed.mcap"))
    card = motioncard_cli(env, *common, "--log", str(tmp_path / "card.mcap"))
    assert p.returncode == 0 and card.returncode == 0, p.stderr + card.stderr
    out, ref = json.loads(p.stdout), json.loads(card.stdout)
    assert out["status"] == "completed" and out["stale_samples"] == 0
    if y_profile == "card":                  # the same plants behind the same D/A codes: the same run
        for key in ("contour_rms_mm", "contour_max_mm", "tracking_rms_mm", "samples"):
            assert out[key] == ref[key], key
    else:                                    # y's command in inc/s rounds differently from a D/A code
        assert out["contour_rms_mm"] == pytest.approx(ref["contour_rms_mm"], rel=1e-3)
    c = read_log(tmp_path / "mixed.mcap")
    sent = {(f["id"], f["dlc"]) for f in c.decoded("/can") if f["direction"] == "tx"}
    assert (0x30A, 8) in sent and (0x20A, 1) in sent          # x: the module's analog outputs and servo-on
    assert ((0x202, 8) if y_profile == "card" else (0x202, 6)) in sent
    assert (0x201, 8) not in sent and (0x201, 6) not in sent   # nothing to x's encoder
    configured = [e["message"].split(":")[0] for e in c.decoded("/events") if e["name"] == "canopen.configured"]
    assert configured == (["node 10", "node 1"] if y_profile == "card" else ["node 10", "node 1", "node 2"])
    check = motioncard_cli(env, "replay", str(tmp_path / "mixed.mcap"), "--check", "--json")
    assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stdout + check.stderr
