"""`motioncard identify` refuses what it cannot identify with one clear error line, and writes nothing:
an axis that does not move, a log without an identify run, a machine without travel or without
time for the legs (orders that do not fit the data: test_identify_emulator.py, on its log)."""

import pytest

from machine.model import load_machine
from machine.toml_edit import edited_text
from tests.helpers import localbus_env, motioncard_cli

pytestmark = [pytest.mark.integration]


@pytest.fixture
def env(tmp_path):
    return localbus_env(tmp_path)


motioncard = motioncard_cli


def _error_lines(proc):
    return [line for line in proc.stderr.splitlines() if line.startswith("motioncard: error:")]


def test_an_axis_that_does_not_move_is_an_error_and_nothing_is_written(env, tmp_path):
    dead = tmp_path / "dead.toml"
    dead.write_text(edited_text(load_machine().text, {"axes.x.emulator.mismatch_gain": 1e-6}))
    out = tmp_path / "id.toml"
    proc = motioncard(env, "identify", "--machine", str(dead), "--axes", "x", "--mode", "lockstep",
                      "--out", str(out), "--log", str(tmp_path / "dead.mcap"))
    assert proc.returncode == 1
    (line,) = _error_lines(proc)
    assert "following_error" in line and "cannot be identified" in line and "nothing written" in line
    assert not out.exists()


def test_a_log_without_an_identify_run_is_refused(env, tmp_path):
    circle = tmp_path / "circle.mcap"
    assert motioncard(env, "run", "--mode", "lockstep", "--turns", "0.1", "--log", str(circle)).returncode == 0
    out = tmp_path / "id.toml"
    proc = motioncard(env, "identify", "--from", str(circle), "--out", str(out))
    assert proc.returncode == 2
    (line,) = _error_lines(proc)
    assert "holds no identify run" in line and not out.exists()


def test_a_machine_without_travel_or_time_for_the_legs_is_refused_before_anything_runs(env, tmp_path):
    proc = motioncard(env, "identify", "--seconds", "12", "--out", str(tmp_path / "id.toml"))
    assert proc.returncode == 2
    (line,) = _error_lines(proc)
    assert "seconds 12: gives 1 full legs of 160 mm, identification needs 3: at least 17 s per axis" in line
    text = load_machine().text.replace("travel_mm = 200.0", "# no travel")
    bare = tmp_path / "bare.toml"
    bare.write_text(text)
    proc = motioncard(env, "identify", "--machine", str(bare), "--out", str(tmp_path / "id.toml"))
    assert proc.returncode == 2
    (line,) = _error_lines(proc)
    assert "axes.x.limits.travel_mm is not set" in line
