"""Replay, python-can file plugins through python-can's own tools, exports and the report."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import can
import pytest

from driver.recording.reader import read_log
from driver.bus.local import members
from tests.helpers import default_sigint, localbus_env, motioncard_cli, wait_until

pytestmark = [pytest.mark.integration]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    return localbus_env(tmp_path_factory.mktemp("bus"))


cli = motioncard_cli


@pytest.fixture(scope="module")
def run_log(env, tmp_path_factory):
    log = tmp_path_factory.mktemp("runs") / "c5000.mcap"
    p = cli(env, "run", "-i", "local", "--case", "C", "--feed", "5000", "--turns", "0.3", "--mode", "lockstep",
            "--log", str(log))
    assert p.returncode == 0, p.stderr
    return log


def test_replay_check_passes_on_an_untouched_log(env, run_log):
    p = cli(env, "replay", str(run_log), "--check", "--json")
    out = json.loads(p.stdout)
    assert p.returncode == 0 and out["ok"] and out["ticks_checked"] > 1000


def test_replay_check_names_the_first_divergent_tick_after_a_1e6_gain_change(env, run_log, tmp_path):
    design = json.loads(read_log(run_log).metadata["design"]["json"])
    design["axes"]["y"]["position_gain"] *= 1 + 1e-6
    changed = tmp_path / "changed.json"
    changed.write_text(json.dumps(design))
    p = cli(env, "replay", str(run_log), "--check", "--design", str(changed), "--json")
    assert p.returncode == 1
    d = json.loads(p.stdout)["divergence"]
    assert d["axis"] == "y" and d["tick"] >= 0 and d["recorded_volts"] != d["recomputed_volts"]
    text = cli(env, "replay", str(run_log), "--check", "--design", str(changed))
    assert text.returncode == 1 and f"first divergence at tick {d['tick']}, axis y" in text.stdout


def test_replay_check_works_on_an_unfinished_file(env, run_log, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = run_log.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    p = cli(env, "replay", str(cut), "--check")
    assert p.returncode == 0 and "passed" in p.stdout and "unfinished file" in p.stderr


def test_replay_to_bus_re_emits_the_controllers_frames_in_order(env, run_log, monkeypatch):
    # at the recorded rate: at 4x (12k frames/s) this reader, sharing 2 cores with the sender and the rest of
    # the suite, fell behind by more than the sender's socket buffer and the bus dropped frames
    monkeypatch.setenv("MOTIONCARD_LOCALBUS_DIR", env["MOTIONCARD_LOCALBUS_DIR"])
    rx = can.Bus(interface="local", channel="replay1")
    try:
        proc = subprocess.Popen([sys.executable, "-m", "motioncard.cli", "replay", str(run_log), "--to-bus", "-i",
                                 "local", "-c", "replay1", "--rate", "1", "--json"], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        got = []
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            m = rx.recv(0.05)
            if m is not None:
                got.append(m)
        while (m := rx.recv(0.2)) is not None:
            got.append(m)
        out, err = proc.communicate(timeout=60)
    finally:
        rx.shutdown()
    expected = [m for m in read_log(run_log).decoded("/can") if m["direction"] == "tx"]
    summary = json.loads(out)
    assert summary["sent"] == len(expected) and summary["undelivered"] == 0, summary
    assert [(m.arbitration_id, bytes(m.data).hex()) for m in got] == [(e["id"], e["data"]) for e in expected]


def test_python_can_logconvert_round_trip_keeps_every_frame(env, run_log, tmp_path):
    asc, back = tmp_path / "x.asc", tmp_path / "back.mcap"
    for src, dst in ((run_log, asc), (asc, back)):
        p = cli(env, str(src), str(dst), module="can.logconvert")
        assert p.returncode == 0, p.stderr
    a = list(can.LogReader(str(run_log)))
    b = list(can.LogReader(str(back)))
    assert len(a) == len(b) > 1000
    t0a, t0b = a[0].timestamp, b[0].timestamp
    for x, y in zip(a, b):
        assert (x.arbitration_id, bytes(x.data), x.is_rx, x.is_extended_id) == (y.arbitration_id, bytes(y.data), y.is_rx,
                                                                                 y.is_extended_id)
        assert abs((x.timestamp - t0a) - (y.timestamp - t0b)) <= 1e-6 + 1e-9


def test_python_can_logger_and_player_use_the_mcap_plugins(env, tmp_path, monkeypatch):
    monkeypatch.setenv("MOTIONCARD_LOCALBUS_DIR", env["MOTIONCARD_LOCALBUS_DIR"])
    out = tmp_path / "logged.mcap"
    logger = subprocess.Popen([sys.executable, "-m", "can.logger", "-i", "local", "-c", "pl1", "-f", str(out)],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              preexec_fn=default_sigint)
    tx = can.Bus(interface="local", channel="pl1")
    try:
        wait_until(lambda: len(members("pl1")) == 2, 60, "can.logger to join the bus")
        frames = [can.Message(arbitration_id=0x100 + i, data=[i, 2, 3], is_extended_id=False) for i in range(40)]
        for f in frames:
            tx.send(f)
            time.sleep(0.005)
        time.sleep(1.0)                    # what the logger has read cannot be seen from here: let it drain
    finally:
        logger.send_signal(signal.SIGINT)
        logger.communicate(timeout=60)
        tx.shutdown()
    logged = list(can.LogReader(str(out)))
    assert [m.arbitration_id for m in logged] == [f.arbitration_id for f in frames]
    # and play it back onto another channel
    rx = can.Bus(interface="local", channel="pl2")
    try:
        player = subprocess.Popen([sys.executable, "-m", "can.player", "-i", "local", "-c", "pl2", str(out)], env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        got = []
        deadline = time.monotonic() + 60
        while len(got) < len(frames) and time.monotonic() < deadline:
            m = rx.recv(0.1)
            if m is not None:
                got.append(m)
        player.communicate(timeout=60)
    finally:
        rx.shutdown()
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(f.arbitration_id, bytes(f.data)) for f in frames]


def test_export_csv_one_file_per_channel(env, run_log, tmp_path):
    p = cli(env, "export", str(run_log), "--csv", str(tmp_path / "csv"))
    assert p.returncode == 0, p.stderr
    names = sorted(f.name for f in (tmp_path / "csv").iterdir())
    assert names == ["axis_x.csv", "axis_y.csv", "can.csv", "events.csv", "path.csv", "timing.csv"]
    header = (tmp_path / "csv" / "axis_x.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["log_time_ns", "publish_time_ns", "tick", "sync"] and "dac_code" in header


def test_export_candump_decodes_with_cantools(env, run_log, tmp_path):
    dump = tmp_path / "run.log"
    p = cli(env, "export", str(run_log), "--candump", str(dump))
    assert p.returncode == 0, p.stderr
    lines = dump.read_text().splitlines()
    assert lines[0].startswith("(") and " vcan0 " in lines[0]
    dbc = os.path.join(os.path.dirname(__file__), "..", "..", "driver", "protocol", "data", "motioncard.dbc")
    dec = subprocess.run([sys.executable, "-m", "cantools", "decode", dbc], input="\n".join(lines[:300]),
                         capture_output=True, text=True, timeout=120)
    assert dec.returncode == 0, dec.stderr
    assert "FEEDBACK_1(" in dec.stdout and "encoder_count:" in dec.stdout and "COMMAND_2(" in dec.stdout


def _cycles_log(path, cycles=300, nodes=(1, 2)):
    """A recording of ``cycles`` SYNC cycles of card nodes as the controller sees them: the SYNC and
    the commands it sends, the feedback it receives, 1 ms apart, written with the project's python-can
    MCAP writer (``can.Logger`` of a ``.mcap`` file). The vcan test plays this, not a run's log: in
    vcan-vm a run to record one took 10 min (the tests above export a real run's log)."""
    from driver.protocol import codec, ids
    from driver.recording.canlog import McapWriter
    writer, t0, counter = McapWriter(str(path)), 1_797_000_000.0, 1
    for k in range(cycles):
        t = t0 + k * 1e-3
        writer.on_message_received(can.Message(timestamp=t, arbitration_id=ids.SYNC_ID, is_extended_id=False,
                                               data=codec.encode_sync(counter), is_rx=False))
        for n in nodes:
            writer.on_message_received(can.Message(
                timestamp=t + 2e-4 * n, arbitration_id=ids.RPDO1_BASE + n, is_extended_id=False, is_rx=False,
                data=codec.encode_command(2048 + 10 * k * n, 1, counter)))
            writer.on_message_received(can.Message(
                timestamp=t + 1e-4 + 2e-4 * n, arbitration_id=ids.TPDO1_BASE + n, is_extended_id=False, is_rx=True,
                data=codec.encode_feedback(-5 * k * n, 1, counter, 0)))
        counter = ids.next_sync_counter(counter)
    writer.stop()
    return cycles * (1 + len(nodes))                   # the frames sent (direction tx)


@pytest.mark.vcan
def test_candump_export_plays_with_canplayer(env, tmp_path):
    from driver.bus.config import socketcan_available
    if not socketcan_available("vcan0") or not shutil.which("canplayer") or not shutil.which("candump"):
        pytest.skip("needs SocketCAN vcan0 and can-utils (canplayer, candump): runs inside vcan-vm in CI")
    log, dump = tmp_path / "cycles.mcap", tmp_path / "run.log"
    sent = _cycles_log(log)
    assert cli(env, "export", str(log), "--candump", str(dump), "--direction", "tx").returncode == 0
    want = [line.split()[2] for line in dump.read_text().splitlines()]
    assert len(want) == sent and want[0] == "080#01" and want[1].startswith("201#")
    cap = tmp_path / "cap.log"
    with open(cap, "w") as f:
        # a big receive buffer and 2 ms gaps: the VM has one slow CPU shared with the test itself
        dumper = subprocess.Popen(["candump", "-L", "-r", "8000000", "vcan0"], stdout=f, preexec_fn=default_sigint)
        time.sleep(1.0)
        subprocess.run(["canplayer", "-I", str(dump), "-t", "-g", "2", "vcan0=vcan0"], check=True, timeout=600)
        time.sleep(1.0)
        dumper.send_signal(signal.SIGINT)
        dumper.wait(timeout=30)
    got = [line.split()[2] for line in cap.read_text().splitlines() if line.strip()]
    assert got == want


@pytest.fixture(scope="module")
def both_directions(env, tmp_path_factory):
    d = tmp_path_factory.mktemp("dirs")
    logs = []
    for direction in ("ccw", "cw"):
        log = d / f"{direction}.mcap"
        p = cli(env, "run", "-i", "local", "--case", "A", "--feed", "5000", "--direction", direction,
                "--mode", "lockstep", "--log", str(log))
        assert p.returncode == 0, p.stderr
        logs.append(log)
    return logs


def test_report_side_by_side_bidirectional_with_plots(env, both_directions, run_log, tmp_path):
    p = cli(env, "report", *map(str, both_directions), str(run_log), "--json", "--plot", str(tmp_path / "plots"))
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    ccw, cw, partial = rep["logs"]
    for e in (ccw, cw):
        assert "circle" in e and e["diagnostics"]["separable"] and "bidirectional" in e
        assert e["circle"]["circular_deviation_G_um"] > 0 and e["bidirectional"]["hysteresis_H_um"] >= 0
        assert set(e["timing"]["lateness_us"]) == {"p50", "p99", "p999", "max"}
        assert e["paper"]["contour_rms_mm"] == 0.0242
    assert "circle" not in partial and "full measured turn" in partial["circle_note"]
    files = sorted(f.name for f in (tmp_path / "plots").iterdir())
    assert {"ccw-polar.png", "cw-polar.png", "polar-overlay.png", "ccw-lateness.png", "ccw-signals.png"} <= set(files)
    text = cli(env, "report", *map(str, both_directions))
    assert "hysteresis H" in text.stdout and "servo mismatch" in text.stdout
