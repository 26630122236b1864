"""Processes dying mid-run: the controller (axes must stop by themselves) and the emulator."""

import os
import signal
import subprocess
import sys
import time

import can
import pytest

from driver import ids, protocol
from driver.logreader import read_log
from tests.integration.conftest import EmulatorProcess

pytestmark = [pytest.mark.integration]


@pytest.fixture
def env(tmp_path, monkeypatch):
    monkeypatch.setenv("MOTIONCARD_LOCALBUS_DIR", str(tmp_path / "lb"))
    e = dict(os.environ)
    e.pop("CAN_INTERFACE", None)
    return e


def _run(env, channel, log, *extra):
    return subprocess.Popen([sys.executable, "-m", "motioncard.cli", "run", "--attach", "-i", "local", "-c", channel,
                             "--case", "C", "--feed", "600", "--log", str(log), *extra], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(bus, predicate, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = bus.recv(0.05)
        if m is not None and predicate(m):
            return m
    return None


def test_controller_killed_axes_trip_by_themselves_and_the_log_survives(env, tmp_path):
    bus_cfg = {"interface": "local", "channel": "kc1"}
    monitor = can.Bus(**bus_cfg)
    emu = EmulatorProcess(bus_cfg)
    log = tmp_path / "killed.mcap"
    try:
        assert _wait_for(monitor, lambda m: m.arbitration_id == ids.HEARTBEAT_BASE + 2, 60)
        ctl = _run(env, "kc1", log, "--mode", "realtime", "--no-rt")
        assert _wait_for(monitor, lambda m: m.arbitration_id == ids.SYNC_ID, 60)   # it is running
        end = time.monotonic() + 1.5
        while time.monotonic() < end:                 # keep reading: a monitor that lags loses frames
            monitor.recv(0.01)
        ctl.kill()                                    # SIGKILL the controller only: its log writer lives on
        ctl.communicate(timeout=60)
        last_sync = time.monotonic()
        emcy = {}
        end = time.monotonic() + 10
        while len(emcy) < 2 and time.monotonic() < end:
            m = monitor.recv(0.05)
            if m is None:
                continue
            if m.arbitration_id == ids.SYNC_ID:
                last_sync = time.monotonic()
            kind, node = protocol.classify(m.arbitration_id)
            if kind is protocol.FrameKind.EMCY and protocol.decode_emcy(bytes(m.data))[0] == ids.EmcyCode.RPDO_TIMEOUT:
                emcy[node] = time.monotonic() - last_sync
        assert sorted(emcy) == [1, 2], "every node reports its watchdog trip by EMCY"
        assert max(emcy.values()) < 1.0                # 10 ms SYNC timeout, plus this machine's scheduling noise
        # the nodes are at rest: two SYNCs a while apart find the same encoder counts, FAULT set
        counts = []
        for k in (1, 2):
            time.sleep(0.3)
            monitor.send(can.Message(arbitration_id=ids.SYNC_ID, data=[k], is_extended_id=False))
            got = {}
            while len(got) < 2:
                m = _wait_for(monitor, lambda m: protocol.classify(m.arbitration_id)[0] is protocol.FrameKind.FEEDBACK, 10)
                assert m is not None
                got[m.arbitration_id] = protocol.decode_feedback(bytes(m.data))
            counts.append({i: v[0] for i, v in got.items()})
            assert all(v[1] & ids.SW_FAULT for v in got.values())
        assert counts[0] == counts[1]
    finally:
        monitor.shutdown()
        emu.terminate()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:                 # the orphaned writer drains and finishes the file
        c = read_log(log)
        if c.recovery.complete:
            break
        time.sleep(0.2)
    assert c.recovery.complete and len(c.topic("/timing")) > 500


def test_emulator_killed_the_run_stops_with_a_clear_message(env, tmp_path):
    bus_cfg = {"interface": "local", "channel": "ek1"}
    monitor = can.Bus(**bus_cfg)
    emu = EmulatorProcess(bus_cfg, "--sync-timeout-ms", "10000")    # lockstep pacing: pauses are not deaths
    log = tmp_path / "lost.mcap"
    try:
        assert _wait_for(monitor, lambda m: m.arbitration_id == ids.HEARTBEAT_BASE + 2, 60)
        ctl = _run(env, "ek1", log, "--mode", "lockstep")
        assert _wait_for(monitor, lambda m: m.arbitration_id == ids.SYNC_ID, 60)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            monitor.recv(0.01)
        emu.kill()
        out, err = ctl.communicate(timeout=120)
    finally:
        monitor.shutdown()
    assert ctl.returncode == 1
    assert "node_lost" in out and "lost node(s) [1, 2]" in out
    c = read_log(log)
    assert any(e["name"].endswith(".lost") for e in c.decoded("/events"))
    assert any(e["message"].startswith("node_lost") for e in c.decoded("/events"))
