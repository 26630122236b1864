"""`motioncard run` and `motioncard table1` end to end: emulator process, local bus, MCAP file."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from design.timing import loop_model, velocity_model
from driver.recording.reader import read_log
from tests.helpers import default_sigint, localbus_env, motioncard_cli
from machine.model import load_machine

pytestmark = [pytest.mark.integration]


@pytest.fixture
def env(tmp_path):
    return localbus_env(tmp_path)


motioncard = motioncard_cli


def test_lockstep_runs_are_deterministic_and_print_json(env, tmp_path):
    logs = []
    for name in ("a", "b"):
        log = tmp_path / f"{name}.mcap"
        proc = motioncard(env, "run", "-i", "local", "--case", "C", "--feed", "5000", "--turns", "0.3",
                          "--mode", "lockstep", "--json", "--log", str(log))
        assert proc.returncode == 0, proc.stderr
        out = json.loads(proc.stdout)
        assert set(out) >= {"contour_rms_mm", "contour_max_mm", "tracking_rms_mm", "tracking_max_mm", "log"}
        assert out["log"] == str(log) and out["contour_rms_mm"] < 0.01
        logs.append(read_log(log))
    for topic in ("/axis/x", "/axis/y", "/path"):
        assert [m.data for m in logs[0].topic(topic)] == [m.data for m in logs[1].topic(topic)]


def test_a_program_one_block_beyond_a_soft_limit_is_refused_before_anything_moves(env, tmp_path):
    from machine.model import packaged_machines
    text = packaged_machines()["dyna1007"].read_text()
    machine_file = tmp_path / "limited.toml"
    assert "min_mm = -100.0" in text and "max_mm = 100.0" in text                  # x's soft limits
    machine_file.write_text(text.replace("min_mm = -100.0", "min_mm = -50.0", 1).replace("max_mm = 100.0", "max_mm = 50.0", 1))
    program = tmp_path / "part.ngc"
    program.write_text("G21 G90\nG1 X10 Y5 F600\nG1 X45\nG1 X55 (one block too far)\nG1 X0 Y0\nM2\n")
    log = tmp_path / "refused.mcap"
    proc = motioncard(env, "run", "-i", "local", "--machine", str(machine_file), "--gcode", str(program),
                      "--mode", "lockstep", "--log", str(log))
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("motioncard: error:")]
    # the planned reference blends the corner after X55 within the 0.02 mm tolerance: it reaches 54.98 mm
    assert len(lines) == 1 and re.search(re.escape(f"axis x: {program}:4 (move 3) reaches ") + r"54\.9[89]\d mm, "
                                         r"beyond limits\.max_mm = 50 mm", lines[0]), lines
    c = read_log(log)
    commands = [bytes.fromhex(m["data"]) for m in c.decoded("/can") if m["direction"] == "tx" and m["id"] in (0x201, 0x202)]
    assert commands and all(int.from_bytes(d[:4], "little", signed=True) == 0 and d[4] & 1 == 0 for d in commands)
    assert any(e["name"] == "refused" and "limits.max_mm" in e["message"] for e in c.decoded("/events"))


def test_table1_lockstep_orderings_and_json(env, tmp_path):
    proc = motioncard(env, "table1", "--mode", "lockstep", "--json", "--turns", "0.5", "--log-dir", str(tmp_path / "t1"))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["radius_mm"] == 30.0
    r = {(x["feed_mm_min"], x["case"]): x for x in out["results"]}
    assert len(r) == 6 and all({"case", "feed_mm_min", "contour_rms_mm", "tracking_rms_mm"} <= set(x) for x in r.values())
    c = {k: v["contour_rms_mm"] for k, v in r.items()}
    t = {k: v["tracking_rms_mm"] for k, v in r.items()}
    assert c[(5000.0, "C")] < c[(5000.0, "B")] < c[(5000.0, "A")]
    assert t[(5000.0, "C")] <= 0.01 * t[(5000.0, "A")]
    assert c[(600.0, "B")] < 0.2 * c[(600.0, "A")] and c[(600.0, "C")] < 0.2 * c[(600.0, "A")]
    assert sorted(p.name for p in (tmp_path / "t1").iterdir()) == sorted(
        f"{case}-{feed}.mcap" for feed in ("5000", "600") for case in "ABC")
    # the same table on CiA 402 drives (CSV): units and quantization aside, the control is the same. The
    # profile changes the I/O, not the law: case C, which runs every block of the paper, at both feeds
    proc = motioncard(env, "table1", "--mode", "lockstep", "--json", "--turns", "0.5", "--profile", "cia402",
                      "--cases", "C", "--log-dir", str(tmp_path / "t1-cia402"))
    assert proc.returncode == 0, proc.stderr
    drives = {(x["feed_mm_min"], x["case"]): x for x in json.loads(proc.stdout)["results"]}
    assert sorted(drives) == [(600.0, "C"), (5000.0, "C")]
    for key, card in ((k, v) for k, v in r.items() if k in drives):
        assert drives[key]["status"] == "completed"
        assert drives[key]["contour_rms_mm"] == pytest.approx(card["contour_rms_mm"], rel=0.05), key
    frames = {f["id"]: f["dlc"] for f in read_log(tmp_path / "t1-cia402" / "C-5000.mcap").decoded("/can")}
    assert frames[0x201] == 6 and frames[0x181] == 6 and 0x381 not in frames      # CiA 402 PDOs, no counters
    proc = motioncard(env, "replay", str(tmp_path / "t1-cia402" / "C-5000.mcap"), "--check")   # the log says cia402
    assert proc.returncode == 0 and "replay check passed" in proc.stdout + proc.stderr, proc.stdout + proc.stderr


def test_invariant_holds_through_the_whole_stack(env, tmp_path):
    log = tmp_path / "ideal.mcap"
    proc = motioncard(env, "run", "-i", "local", "--case", "C", "--turns", "0.2", "--mode", "lockstep",
                      "--emulator-arg=--ideal", "--json", "--log", str(log))
    assert proc.returncode == 0, proc.stderr
    c = read_log(log)
    m = load_machine()
    for spec in m.axes:
        samples = c.decoded(f"/axis/{spec.name}")
        pos = np.array([s["position_mm"] for s in samples])
        codes = np.array([s["dac_code"] for s in samples])
        u = codes * spec.dac.lsb_v * spec.velocity_scale_mm_s_per_v
        model = loop_model(velocity_model(spec.velocity_num, spec.velocity_den, m.period_s))
        assert np.max(np.abs(pos - pos[0] - model.simulate(u))) < 1e-9


def _start_run(env, log, *extra, preexec_fn=default_sigint):
    """A run in the background; it gets SIGINT's default disposition (what an interactive shell gives),
    whatever the test runner inherited, unless ``preexec_fn`` says otherwise."""
    return subprocess.Popen([sys.executable, "-m", "motioncard.cli", "run", "-i", "local", "--case", "B",
                             "--feed", "600", "--log", str(log), *extra], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=preexec_fn)


def _wait_for_ticks(log, seconds, proc):
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        if log.exists() and log.stat().st_size > 0:
            try:
                ticks = read_log(log, {"/timing"}).topic("/timing")
            except Exception:
                ticks = []
            if ticks and (ticks[-1].publish_time_ns - ticks[0].publish_time_ns) / 1e9 >= seconds:
                return
        time.sleep(0.2)
    raise AssertionError("the run did not get going")


def _assert_controlled_stop(log, machine):
    """The log of a run ended by a signal: the stop event, the reference slowing down to rest within
    the axes' acceleration limits (second differences of the logged reference), the measured axes at
    rest before the outputs went to zero and disabled, the nodes back in PRE-OPERATIONAL."""
    c = read_log(log)
    assert c.recovery.complete
    events = c.decoded("/events")
    stop = [e for e in events if e["name"] == "stop"]
    assert len(stop) == 1 and stop[0]["message"].startswith("stopped by signal: controlled stop from tick")
    k = int(stop[0]["message"].split("from tick ")[1].split(",")[0])
    T = machine.period_s
    for axis in machine.axes:
        rows = c.decoded(f"/axis/{axis.name}")
        ref = np.array([m["reference_mm"] for m in rows])
        pos = np.array([m["position_mm"] for m in rows])
        accel = np.abs(np.diff(ref[k - 2:], 2)) / T ** 2
        assert accel.max() <= axis.limits.max_acceleration_mm_s2 * (1 + 1e-6)
        assert np.all(np.diff(ref[-50:]) == 0.0)                     # the reference at rest, held
        assert np.abs(pos[-1] - pos[-20]) < 0.01                       # the axis at rest (last 20 ms)
    tx = [m for m in c.decoded("/can") if m["direction"] == "tx" and m["id"] in (0x201, 0x202)]
    last = {m["id"]: m for m in tx}
    for m in last.values():
        code = int.from_bytes(bytes.fromhex(m["data"])[:4], "little", signed=True)
        control = int.from_bytes(bytes.fromhex(m["data"])[4:6], "little")
        assert code == 0 and control == 0                 # zero output, drive disabled
    assert any(e["message"].startswith("interrupted") for e in events)
    nmt = [m for m in c.decoded("/can") if m["id"] == 0 and m["direction"] == "tx"]
    assert nmt[-1]["data"] == "8000"                      # nodes sent back to PRE-OPERATIONAL


def test_sigint_mid_run_stops_in_a_controlled_way_and_finishes_the_file(env, tmp_path):
    log = tmp_path / "int.mcap"
    # under test is the SIGINT path: a host stall must not trip the nodes' watchdog before the signal
    proc = _start_run(env, log, "--mode", "realtime", "--no-rt", "--emulator-arg=--sync-timeout-ms=1000")
    _wait_for_ticks(log, 1.0, proc)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    _assert_controlled_stop(log, load_machine())


def test_sigterm_stops_a_background_run_whose_sigint_is_ignored(env, tmp_path):
    """A run started as a background job of a non-interactive shell inherits SIGINT ignored; SIGTERM
    (what a service manager or a CI script sends) still gives the controlled stop and a result."""
    log = tmp_path / "term.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "motioncard.cli", "run", "-i", "local", "--case", "B", "--feed",
                             "600", "--log", str(log), "--mode", "lockstep", "--turns", "20", "--json"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    _wait_for_ticks(log, 1.0, proc)
    proc.send_signal(signal.SIGINT)                       # ignored, as the shell arranged:
    _wait_for_ticks(log, 4.0, proc)                       # the run goes on (3 s more than the writer's lag)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    result = json.loads(out)
    assert result["status"] == "interrupted" and result["stopped_by"]["reason"] == "signal"
    _assert_controlled_stop(log, load_machine())


def test_sigkill_leaves_everything_the_writer_flushed_readable(env, tmp_path):
    """SIGKILL of controller, writer and emulator at once: every chunk the writer had closed before the
    kill reads back unchanged, the ticks in order with none missing. What the kill takes is what the
    writer had not flushed yet: half a second (its flush interval) on a quiet host; its lag is not
    asserted, since the writer runs niced below the control loop and a busy host starves it."""
    for attempt in range(3):        # a run that a host stall ended before the kill proves nothing: again
        if _kill_a_run(env, tmp_path / f"kill{attempt}.mcap"):
            return
    pytest.fail("in 3 attempts, every run ended by itself (host stalls) before it was killed")


def _kill_a_run(env, log) -> bool:
    # what is under test is the log, not the watchdog: a host stall must not end the run before the kill
    proc = _start_run(env, log, "--mode", "realtime", "--no-rt", "--emulator-arg=--sync-timeout-ms=1000")
    _wait_for_ticks(log, 3.0, proc)
    flushed = read_log(log, {"/timing"}).topic("/timing")     # on disk before the kill
    os.killpg(proc.pid, signal.SIGKILL)                       # controller, writer and emulator at once
    proc.communicate(timeout=60)
    if proc.returncode != -signal.SIGKILL:
        return False
    c = read_log(log)
    assert not c.recovery.complete and c.recovery.chunks > 0
    ticks = c.topic("/timing")
    assert len(flushed) > 0 and len(ticks) >= len(flushed)
    assert [m.data for m in ticks[:len(flushed)]] == [m.data for m in flushed]
    assert [m["tick"] for m in c.decoded("/timing")] == list(range(len(ticks)))
    return True


def test_bench_prints_the_figures_it_promises(env):
    """A short `motioncard bench --json`: every figure the bench promises, measured (finite), and a
    completed real-time part. No timing is asserted: the host is shared."""
    proc = motioncard(env, "bench", "--seconds", "0.5", "--lockstep-seconds", "0.2", "--no-rt", "--json",
                      "--batch-members", "20", "--sweep-samples", "3")
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["status"] == "completed" and r["ticks"] > 0
    for key in ("lateness_us", "bare_lateness_us"):
        assert set(r[key]) >= {"p50", "p99", "p999", "max"}
        assert all(np.isfinite(v) and v >= 0 for v in r[key].values())
    for key in ("rtt_us", "compute_us", "log_handoff_us"):
        assert r[key]["p50"] > 0 and r[key]["p99"] >= r[key]["p50"]
    assert 0 <= r["late_500us_fraction"] <= 1 and r["max_consecutive_misses"] >= 0
    assert all(r["lockstep_cps"][k] > 0 for k in ("local_bus", "in_process", "simulation"))
    assert r["in_effect"]["controller"] and r["in_effect"]["emulator_sync_timeout_ms"] == 1000.0
    b, w = r["batch"], r["sweep"]
    assert b["members"] == 20 and b["axis_ticks_per_s"] > 0 and b["vs_scalar"] > 0 and b["scalar_members"] == 10
    assert w["runs"] == 6 and w["workers_1"]["failed"] == w["workers_2"]["failed"] == 0
    assert w["runs_per_s"] > 0 and w["scaling_2_vs_1"] > 0


def test_bench_live_measures_four_variants_and_checks_every_log(env):
    """`motioncard bench --live`, one short round: the three variants ran, the stalled viewer was there
    for everything and stalled, and every tick of every run is in its MCAP file. No timing asserted."""
    for attempt in range(3):
        proc = motioncard(env, "bench", "--live", "--repeats", "1", "--seconds", "1.5", "--stall-seconds", "0.5", "--no-rt",
                          "--json")
        assert proc.returncode in (0, 1), proc.stderr
        r = json.loads(proc.stdout)
        if proc.returncode == 0:
            break
        # exit 1: a run did not complete. Only a host stall (missed deadlines, on this shared host) may
        # end one; such a round proves nothing about the viewer and is made again
        ended = {name: v for name, v in r["variants"].items() if v["status"] != ["completed"]}
        assert ended and all(v["missed_deadlines"] > 0 and v["log_complete"] for v in ended.values()), ended
    else:
        pytest.fail("in 3 rounds, host stalls ended a run every time")
    assert set(r["variants"]) == {"off", "serving", "stalled", "stalled_full"}
    for name, v in r["variants"].items():
        assert v["status"] == ["completed"] and v["log_complete"], name
        assert all(np.isfinite(x) and x >= 0 for x in v["lateness_us"].values())
    v = r["variants"]
    assert v["off"]["live_sent"] == 0 < v["serving"]["live_sent"] and v["stalled"]["live_sent"] < v["stalled_full"]["live_sent"]
    assert len(r["viewer"]) == 2
    for viewer in r["viewer"]:
        assert viewer["subscribed"] >= 6 and viewer["stalled_s"] >= 0.5 and viewer["exit"] == 0
    for name in ("stalled", "stalled_full"):
        run = r["runs"][name][0]["log"]
        assert run["axis_x_messages"] == run["ticks"] == run["timing_messages"] and run["lost_ticks"] == 0
    assert set(r["ratio_to_off"]) == {"serving", "stalled", "stalled_full"}


def test_table1_runs_a_case_again_after_a_sync_timeout_stall(env, tmp_path):
    """A machine whose SYNC timeout (0.5 ms) is shorter than its period: every real-time run ends in a
    SYNC-timeout trip that the scheduler attributes to a stall, so table1 runs each case again, keeps
    the stalled logs apart and reports the retries; after the last retry the failure stands."""
    from machine.model import default_machine_path
    text = default_machine_path().read_text().replace("sync_timeout_s = 0.01 ", "sync_timeout_s = 0.0005 ")
    assert "sync_timeout_s = 0.0005 " in text
    machine = tmp_path / "short-timeout.toml"
    machine.write_text(text)
    proc = motioncard(env, "table1", "--machine", str(machine), "--mode", "realtime", "--turns", "0.05",
                      "--cases", "A,B", "--stall-retries", "1", "--json", "--log-dir", str(tmp_path / "t1"))
    assert proc.returncode == 1, proc.stderr
    out = json.loads(proc.stdout)
    assert [(x["status"], x["stall_retries"]) for x in out["results"]] == [("node_fault", 1)] * 4
    assert proc.stderr.count("running it again") == 4 and "host stall" in proc.stderr
    assert sorted(p.name for p in (tmp_path / "t1" / "stalled").iterdir()) == sorted(
        f"{case}-{feed}-1.mcap" for feed in ("5000", "600") for case in "AB")
    assert all(read_log(p).recovery.complete for p in (tmp_path / "t1" / "stalled").iterdir())
