"""`motioncard identify` against the emulator (lockstep, seeded, real processes on the local bus): its
accuracy targets. The emulated plant differs from the file's nominal model (x gain 1.12, y pole radii
0.97) with friction, offsets, encoder noise and quantization on; the identified model must match the
emulated plant, not the nominal one, and a design from it must do as well as one from the truth."""

import json
import subprocess
import sys
import time

import pytest

from driver.recording.runlog import RunLog
from emulator.plant import actual_velocity_loop
from machine.model import load_machine
from machine.toml_edit import edited_text
from tests.helpers import localbus_env, motioncard_cli

pytestmark = [pytest.mark.integration]

MISMATCH = {"axes.x.emulator.mismatch_gain": 1.12, "axes.y.emulator.mismatch_pole_factor": 0.97,
            "axes.x.emulator.encoder_noise_mm": 0.0005, "axes.y.emulator.encoder_noise_mm": 0.0005}


motioncard = motioncard_cli


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    return localbus_env(tmp_path_factory.mktemp("bus"))


@pytest.fixture(scope="module")
def identified(env, tmp_path_factory):
    d = tmp_path_factory.mktemp("identify")
    real = d / "real.toml"
    real.write_text(edited_text(load_machine().text, MISMATCH), encoding="utf-8")
    proc = motioncard(env, "identify", "--machine", str(real), "--mode", "lockstep", "--out", str(d / "id.toml"),
                      "--log", str(d / "id.mcap"), "--plot", str(d / "plots"), "--json")
    assert proc.returncode == 0, proc.stderr
    return d, json.loads(proc.stdout)


def test_the_model_matches_the_emulated_plant_not_the_nominal_one(identified):
    d, report = identified
    real = load_machine(d / "real.toml")
    for axis in report["axes"]:
        t = axis["truth"]
        assert t["magnitude_error_max"] <= 0.02, axis
        assert t["phase_error_max_deg"] <= 2.0, axis
        assert abs(t["dc_gain_error"]) <= 0.01, axis
        assert t["band_hz"] == [0.1, 100.0]
        assert axis["stable"] and axis["validation_fit_percent"] > 50.0
        # friction and the command offset, estimated with the model
        assert axis["coulomb_friction_mm_s"] == pytest.approx(t["coulomb_friction_mm_s"], abs=0.05)
        assert axis["command_offset_mm_s"] == pytest.approx(t["command_offset_mm_s"], abs=0.05)
    x = next(a for a in report["axes"] if a["axis"] == "x")
    nominal_dc = sum(real.axis("x").velocity_num) / sum(real.axis("x").velocity_den)
    assert x["dc_gain"] == pytest.approx(1.12 * nominal_dc, rel=0.01)     # it saw the mismatch


def test_the_experiment_stays_within_the_machine_limits(identified):
    d, report = identified
    real = load_machine(d / "real.toml")
    log = RunLog.open(d / "id.mcap")
    assert log.run["kind"] == "identify"
    plans = log.params["plans"]
    for axis in report["axes"]:
        spec = real.axis(axis["axis"])
        assert plans[axis["axis"]]["seconds"] <= 30.0
        assert axis["travel_max_mm"] < spec.limits.travel_mm / 2
        assert axis["following_error_max_mm"] < spec.limits.following_error_mm
        assert axis["dac_saturated_share"] <= 0.01
    ticks = log.ticks
    assert ticks * real.period_s <= 30.0 * len(report["axes"]) + 2.0


def test_the_written_file_is_the_input_with_the_identified_models(identified):
    d, report = identified
    out = load_machine(d / "id.toml")
    real = load_machine(d / "real.toml")
    text = (d / "id.toml").read_text()
    for axis in report["axes"]:
        a = out.axis(axis["axis"])
        assert list(a.velocity_num) == pytest.approx(axis["velocity_num"], rel=1e-8)
        assert a.emulation.mismatch_gain == 1.0 and a.emulation.mismatch_pole_factor == 1.0
        assert a.emulation.coulomb_friction_mm_s == real.axis(axis["axis"]).emulation.coulomb_friction_mm_s
    assert "identify: the identified model is the plant (was 1.12)" in text
    assert "Identified velocity loop V_x (paper)" in text                     # the file's comments stay
    assert sorted(p.name for p in (d / "plots").iterdir()) == ["identify-x-bode.png", "identify-y-bode.png"]
    again = json.loads((d / "id.identify.json").read_text())
    assert again["axes"][0]["velocity_num"] == report["axes"][0]["velocity_num"]


def test_offline_estimation_from_the_log_gives_the_same_model(identified, env):
    d, report = identified
    proc = motioncard(env, "identify", "--from", str(d / "id.mcap"), "--out", str(d / "again.toml"), "--json")
    assert proc.returncode == 0, proc.stderr
    again = json.loads(proc.stdout)
    assert [a["velocity_num"] for a in again["axes"]] == [a["velocity_num"] for a in report["axes"]]
    # and the experiment's controller is reproduced from the log, bit for bit
    proc = motioncard(env, "replay", str(d / "id.mcap"), "--check")
    assert proc.returncode == 0 and "every D/A code and voltage reproduced bit for bit" in proc.stdout, proc.stderr


def test_orders_that_do_not_fit_the_data_are_refused_and_nothing_is_written(identified, env):
    d, _ = identified
    out = d / "bad-orders.toml"
    proc = motioncard(env, "identify", "--from", str(d / "id.mcap"), "--orders", "13,3", "--out", str(out))
    errors = [line for line in proc.stderr.splitlines() if line.startswith("motioncard: error:")]
    assert proc.returncode == 2 and len(errors) == 1 and "need 1 <= nb <= 12" in errors[0]
    proc = motioncard(env, "identify", "--from", str(d / "id.mcap"), "--orders", "2,1", "--out", str(out))
    errors = [line for line in proc.stderr.splitlines() if line.startswith("motioncard: error:")]
    assert proc.returncode == 1 and len(errors) == 1
    assert "departs from the measured one" in errors[0] and "try other --orders" in errors[0]
    assert not out.exists()


def _wait_for_nodes(env, channel, machine, timeout_s=120.0):
    """Until every node of the emulator just started answers (`motioncard status`): a busy host may
    start the emulator process after the command that attaches to it."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        proc = motioncard(env, "status", "-i", "local", "-c", channel, "--machine", str(machine), "--cycles", "3",
                          "--json")
        if proc.returncode == 0 and proc.stdout and all(n["answered"] for n in json.loads(proc.stdout)["nodes"]):
            return
        time.sleep(0.5)
    raise AssertionError(f"the emulator's nodes did not answer within {timeout_s:g} s")


def test_a_design_from_the_identified_file_does_as_well_as_one_from_the_true_plant(identified, env):
    """Both designs run against the same emulated plant (the real machine, attached), case C."""
    d, _ = identified
    real = load_machine(d / "real.toml")
    values = {}
    for a in real.axes:
        num, den = actual_velocity_loop(a, real.emulator)
        values.update({f"axes.{a.name}.velocity_num": num, f"axes.{a.name}.velocity_den": den,
                       f"axes.{a.name}.emulator.mismatch_gain": 1.0, f"axes.{a.name}.emulator.mismatch_pole_factor": 1.0})
    (d / "truth.toml").write_text(edited_text(real.text, values), encoding="utf-8")
    channel = "idtable1"
    emulator = subprocess.Popen([sys.executable, "-m", "motioncard.cli", "emulate", "-i", "local", "-c", channel,
                                 "--machine", str(d / "real.toml"), "--idle-poll-us", "300", "--sync-timeout-ms", "10000"],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_nodes(env, channel, d / "real.toml")       # table1 --attach reads their positions first
        contour = {}
        for name in ("truth", "id"):
            proc = motioncard(env, "table1", "--attach", "-i", "local", "-c", channel, "--mode", "lockstep",
                              "--turns", "0.5", "--cases", "C", "--machine", str(d / f"{name}.toml"), "--json",
                              "--log-dir", str(d / f"table1-{name}"))
            assert proc.returncode == 0, proc.stdout + proc.stderr
            # one attached machine: back to the table's start before the second case and after the last
            assert sorted(p.name for p in (d / f"table1-{name}").glob("return-*")) == ["return-C-600.mcap",
                                                                                     "return-end-0.mcap"]
            contour[name] = {r["feed_mm_min"]: r["contour_rms_mm"] for r in json.loads(proc.stdout)["results"]
                             if r["case"] == "C"}
    finally:
        emulator.terminate()
        emulator.communicate(timeout=30)
    for feed in (5000.0, 600.0):
        assert contour["id"][feed] == pytest.approx(contour["truth"][feed], rel=0.10), contour
