"""Processes dying mid-run: the controller (axes must stop by themselves) and the emulator."""

import os
import subprocess
import sys
import threading
import time

import can
import pytest

from driver.protocol import codec as protocol
from driver.protocol import ids
from driver.recording.reader import read_log
from tests.helpers import wait_until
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


def _wait_for(bus, predicate, timeout_s, count=1):
    """The ``count``-th frame on ``bus`` that ``predicate`` accepts, or None after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = bus.recv(0.05)
        if m is not None and predicate(m):
            count -= 1
            if count == 0:
                return m
    return None


def _is_sync(m: can.Message) -> bool:
    return m.arbitration_id == ids.SYNC_ID


class _Recorder(threading.Thread):
    """Reads a bus without pause and keeps every frame with its arrival time: a monitor that lags loses frames."""

    def __init__(self, bus: can.BusABC):
        super().__init__(daemon=True)
        self.bus, self.frames, self._halt = bus, [], threading.Event()
        self._lock = threading.Lock()

    def run(self) -> None:
        while not self._halt.is_set():
            m = self.bus.recv(0.02)
            if m is not None:
                with self._lock:
                    self.frames.append((time.monotonic(), m))

    def stop(self) -> None:
        self._halt.set()
        self.join(5)

    def wait_for(self, predicate, timeout_s: float, since: float = 0.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with self._lock:
                hit = next(((t, m) for t, m in self.frames if t >= since and predicate(m)), None)
            if hit:
                return hit
            time.sleep(0.02)
        return None

    def count(self, predicate) -> int:
        with self._lock:
            return sum(1 for _, m in self.frames if predicate(m))

    def snapshot(self) -> list:
        with self._lock:
            return list(self.frames)


def _is_watchdog_emcy(m: can.Message) -> bool:
    kind, _ = protocol.classify(m.arbitration_id)
    return kind is protocol.FrameKind.EMCY and protocol.decode_emcy(bytes(m.data))[0] == ids.EmcyCode.RPDO_TIMEOUT


# The nodes' SYNC timeout in this test. The 10 ms default is the watchdog's own business (its tests run
# on a simulated clock); here a slow, shared host stalls the controller for hundreds of ms now and then,
# which would trip the nodes before the kill and prove nothing about it.
SYNC_TIMEOUT_S = 0.5


def test_controller_killed_axes_trip_by_themselves_and_the_log_survives(env, tmp_path):
    # a host stall longer than the SYNC timeout may still trip the nodes while the controller runs; that
    # attempt proves nothing about the kill and is made again on a fresh emulator
    for attempt in range(3):
        if _kill_the_controller(env, tmp_path / f"attempt{attempt}", f"kc{attempt}"):
            return
    pytest.fail("in 3 attempts, host stalls tripped the nodes' SYNC timeout before the controller was killed")


def _kill_the_controller(env, tmp_path, channel) -> bool:
    """One attempt; False when the nodes had tripped before the kill."""
    tmp_path.mkdir()
    bus_cfg = {"interface": "local", "channel": channel}
    monitor = can.Bus(**bus_cfg)
    rec = _Recorder(monitor)
    rec.start()
    emu = EmulatorProcess(bus_cfg, "--sync-timeout-ms", str(round(SYNC_TIMEOUT_S * 1000)))
    log = tmp_path / "killed.mcap"
    try:
        assert rec.wait_for(lambda m: m.arbitration_id == ids.HEARTBEAT_BASE + 2, 60)
        ctl = _run(env, channel, log, "--mode", "realtime", "--no-rt")
        for node in (1, 2):                           # it is commanding both axes: their watchdogs are armed
            assert rec.wait_for(lambda m, n=node: m.arbitration_id == ids.cob_id(ids.RPDO1_BASE, n), 60)
        wait_until(lambda: rec.count(_is_sync) >= 300, 60, "300 cycles of the run")   # however long they take here
        if any(_is_watchdog_emcy(m) for _, m in rec.snapshot()):
            ctl.kill()
            ctl.communicate(timeout=60)
            return False
        killed_at = time.monotonic()
        ctl.kill()                                    # SIGKILL the controller only: its log writer lives on
        ctl.wait(timeout=60)
        ctl.stdout.close()                            # the orphaned writer holds the pipes' other ends
        ctl.stderr.close()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            frames = rec.snapshot()
            emcy_nodes = {protocol.classify(m.arbitration_id)[1] for t, m in frames
                          if t >= killed_at and _is_watchdog_emcy(m)}
            if len(emcy_nodes) == 2:
                break
            time.sleep(0.05)
        assert sorted(emcy_nodes) == [1, 2], "every node reports its watchdog trip by EMCY"
        # by the bus's send stamps (not by when this test read the frames): each node waited its SYNC
        # timeout after the controller's last SYNC before it tripped by itself; how much longer a
        # stalled host made it wait is no property of the node (the 10 s poll above bounds it)
        last_sync = max(m.timestamp for t, m in frames if _is_sync(m))
        first_emcy = {}
        for t, m in frames:
            if t >= killed_at and _is_watchdog_emcy(m):
                first_emcy.setdefault(protocol.classify(m.arbitration_id)[1], m.timestamp - last_sync)
        assert min(first_emcy.values()) >= SYNC_TIMEOUT_S - 0.002, first_emcy
        # the controller's last SYNC: it is dead, and this snapshot was taken before the test's own SYNCs
        last_counter = next(m.data[0] for t, m in reversed(frames) if _is_sync(m))
        # the nodes are at rest: two SYNCs a while apart find the same encoder counts, FAULT set
        counts = []
        for k in (1, 2):
            time.sleep(0.3)
            sent_at = time.monotonic()
            monitor.send(can.Message(arbitration_id=ids.SYNC_ID, data=[k], is_extended_id=False))
            got = {}
            for node in (1, 2):
                hit = rec.wait_for(lambda m, n=node, k=k: protocol.classify(m.arbitration_id)
                                   == (protocol.FrameKind.FEEDBACK, n) and protocol.decode_feedback(bytes(m.data))[2] == k,
                                   10, since=sent_at)                      # the answer to this SYNC, by its echo
                assert hit is not None
                got[node] = protocol.decode_feedback(bytes(hit[1].data))
            counts.append({i: v[0] for i, v in got.items()})
            assert all(v[1] & ids.SW_FAULT for v in got.values())
        assert counts[0] == counts[1]
    finally:
        rec.stop()
        monitor.shutdown()
        emu.terminate()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:                 # the orphaned writer drains and finishes the file
        c = read_log(log)
        if c.recovery.complete:
            break
        time.sleep(0.2)
    assert c.recovery.complete
    timing = c.decoded("/timing")
    assert len(timing) > 100 and [m["tick"] for m in timing] == list(range(len(timing)))
    # nothing handed off before the kill is lost: the last logged tick answers the last SYNC on the bus
    # or the one before (the tick it was killed in); counted in cycles, not seconds, since a stalled
    # host sends fewer SYNCs. The counter runs 1..240.
    assert (last_counter - timing[-1]["sync"]) % 240 in (0, 1), (last_counter, timing[-1]["sync"])
    return True


def test_emulator_killed_the_run_stops_with_a_clear_message(env, tmp_path):
    bus_cfg = {"interface": "local", "channel": "ek1"}
    monitor = can.Bus(**bus_cfg)
    emu = EmulatorProcess(bus_cfg, "--sync-timeout-ms", "10000")    # lockstep pacing: pauses are not deaths
    log = tmp_path / "lost.mcap"
    try:
        assert _wait_for(monitor, lambda m: m.arbitration_id == ids.HEARTBEAT_BASE + 2, 60)
        ctl = _run(env, "ek1", log, "--mode", "lockstep")
        assert _wait_for(monitor, _is_sync, 60, count=200)      # a run under way: 200 cycles
        emu.kill()
        out, err = ctl.communicate(timeout=120)
    finally:
        monitor.shutdown()
    assert ctl.returncode == 1
    assert "node_lost" in out and "lost node(s) [1, 2]" in out
    c = read_log(log)
    events = c.decoded("/events")
    names = [e["name"] for e in events]
    assert any(n.endswith(".lost") for n in names), (c.recovery, names, out)
    assert any(e["message"].startswith("node_lost") for e in events), (c.recovery, names, out)
