"""The live view against viewers nobody here wrote, and against one that stalls.

The viewer is Foxglove's own protocol client (@foxglove/ws-protocol's FoxgloveClient over ws, in
Node.js: tests/integration/foxglove_client/); it subscribes to /axis/x, /events and /polar of a real
run (`motioncard run --live`, the emulator a real process on the local bus), and what it decoded is
checked against the MCAP file of the same run. The stalled viewer (motioncard/viewer/stalled.py)
subscribes to everything at the full tick rate and then reads nothing: the log must not change.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

CLIENT_DIR = Path(__file__).parent / "foxglove_client"
RUN_TIMEOUT_S = 600


@pytest.fixture(scope="module")
def node_client():
    """The Node.js client, its packages installed from the lock file on first use."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if not node or not npm:
        pytest.skip("Node.js and npm are needed for Foxglove's protocol client (@foxglove/ws-protocol)")
    if not (CLIENT_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        r = subprocess.run([npm, "ci", "--no-audit", "--no-fund", "--loglevel=error"], cwd=CLIENT_DIR,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"npm ci in {CLIENT_DIR} failed:\n{r.stdout}\n{r.stderr}"
    return [node, str(CLIENT_DIR / "client.mjs")]


@pytest.fixture
def env(tmp_path):
    return dict(os.environ, MOTIONCARD_LOCALBUS_DIR=str(tmp_path / "lb"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def motioncard_cmd(*args) -> list[str]:
    return [sys.executable, "-m", "motioncard.cli", *args]


def mcap_messages(path: Path) -> dict[str, list[tuple[int, dict]]]:
    """topic -> [(log_time_ns, decoded JSON)] in file order."""
    out: dict[str, list] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return out


def run_with_client(node_client, env, tmp_path, mode: str, topics: str, *extra):
    """A 0.3-turn case C run with --live and the client subscribed before it starts; returns
    (the client's lines, the MCAP messages, the run's JSON summary)."""
    port = free_port()
    log = tmp_path / f"{mode}.mcap"
    client = subprocess.Popen([*node_client, f"ws://127.0.0.1:{port}", topics, "300"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    run = subprocess.run(motioncard_cmd("run", "--mode", mode, "--case", "C", "--turns", "0.3", "--no-rt",
                                        "--live", str(port), "--live-wait", "120", "--log", str(log), "--json", *extra),
                         env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    out, err = client.communicate(timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    assert client.returncode == 0, f"client: {err}\n{out[-2000:]}"
    lines = [json.loads(line) for line in out.splitlines()]
    assert lines[-1] == {"kind": "close"}                # the server closed the connection at the end of the run
    return lines, mcap_messages(log), json.loads(run.stdout)


def check_against_log(lines, logged, every: int = 10):
    """What the viewer decoded is what the log holds: /axis/x at every decimated tick and nothing
    else, /events all of them, with the log's own times."""
    adv = next(line for line in lines if line["kind"] == "advertise")
    by_topic = {c["topic"]: c for c in adv["channels"]}
    assert by_topic["/axis/x"]["schemaName"] == "motioncard.AxisSample"
    assert by_topic["/axis/x"]["encoding"] == "json" and by_topic["/events"]["schemaName"] == "foxglove.Log"
    assert "/can" not in by_topic                          # only with --live-can
    got = [line for line in lines if line["kind"] == "message"]
    axis = [(int(m["timestamp"]), m["data"]) for m in got if m["topic"] == "/axis/x"]
    expected = [(t, d) for t, d in logged["/axis/x"] if d["tick"] % every == 0]
    assert len(expected) > 50
    assert axis == expected                                # the same values, ticks and times, none lost
    events = [(int(m["timestamp"]), m["data"]) for m in got if m["topic"] == "/events"]
    assert events == logged["/events"] and len(events) >= 3
    return [m for m in got if m["topic"] == "/polar"], by_topic["/polar"]


def decode_scenes(polar_messages, channel):
    """The /polar messages decoded with the schema the server advertised (protobuf FileDescriptorSet)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    assert channel["schemaName"] == "foxglove.SceneUpdate" and channel["encoding"] == "protobuf"
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.SceneUpdate"))
    return [cls.FromString(base64.b64decode(m["base64"])) for m in polar_messages]


def check_scene(scene, logged, radius_mm=30.0, least_magnification=1.0):
    """The last polar scene: its trace is the log's contour error, magnified by the factor it states,
    which is the 1-2-5 step its stated largest error calls for (at least ``least_magnification``)."""
    import re

    from driver.recording import polar_view
    entity = scene.entities[0]
    assert entity.frame_id == "path" and len(entity.lines) == 4
    m = float(re.search(r"contour error x([0-9.e+]+)", entity.texts[0].text).group(1))
    largest_mm = float(re.search(r"largest so far ([0-9.e+-]+) um", entity.texts[0].text).group(1)) / 1e3
    # the text rounds the largest error to 3 digits: the factor is the step of a value within that rounding
    assert m in {polar_view.magnification_for(largest_mm * f, radius_mm) for f in (0.995, 1.0, 1.005)}
    assert m >= least_magnification
    nominal = np.array([[p.x, p.y] for p in entity.lines[0].points])
    center = (nominal.max(axis=0) + nominal.min(axis=0)) / 2
    assert np.allclose(np.hypot(*(nominal - center).T), radius_mm, atol=1e-6)
    trace = np.array([[p.x, p.y] for p in entity.lines[3].points])
    shown = (np.hypot(*(trace - center).T) - radius_mm) / m       # the errors the trace draws, in mm
    contour = np.array([d["contour_error_mm"] for _, d in logged["/path"] if d["measured"]])
    assert len(shown) > 100 and np.abs(shown).max() <= largest_mm * 1.005 + 1e-9
    assert shown.min() >= contour.min() - 1e-6 and shown.max() <= contour.max() + 1e-6
    assert np.ptp(shown) > 0.5 * np.ptp(contour[:len(shown)])    # it is the error signal, not a flat line


def test_a_foxglove_client_sees_the_logged_values_of_a_lockstep_run(node_client, env, tmp_path):
    lines, logged, summary = run_with_client(node_client, env, tmp_path, "lockstep", "/axis/x,/events,/polar")
    polar, channel = check_against_log(lines, logged)
    scenes = decode_scenes(polar, channel)
    assert len(scenes) >= 1
    check_scene(scenes[-1], logged, least_magnification=100)   # the paper's x100 for a 5000 mm/min circle
    assert summary["log_lost_ticks"] == 0


def test_a_foxglove_client_sees_the_logged_values_of_a_realtime_run(node_client, env, tmp_path):
    # a host stall of tens of ms (this shared host has them) is lateness here, not a watchdog trip
    lines, logged, summary = run_with_client(node_client, env, tmp_path, "realtime", "/axis/x,/events,/polar",
                                             "--emulator-arg=--sync-timeout-ms", "--emulator-arg=1000")
    polar, channel = check_against_log(lines, logged)
    scenes = decode_scenes(polar, channel)
    assert len(scenes) >= 2                                 # 0.3 turn at 5000 mm/min: over 1 s of run time
    check_scene(scenes[-1], logged)      # a host stall can make the error large here, and the factor small
    assert summary["status"] == "completed" and summary["log_lost_ticks"] == 0


def comparable(logged):
    """What a lockstep log must keep whatever viewers do: every sample, without the wall-clock times."""
    return {topic: [d for _, d in msgs] for topic, msgs in logged.items() if topic in ("/axis/x", "/axis/y", "/path")}


def _lockstep_run(env, log: Path, *extra) -> dict:
    r = subprocess.run(motioncard_cmd("run", "--mode", "lockstep", "--case", "C", "--turns", "0.5", "--log", str(log),
                                      "--json", *extra), env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _viewer(port: int, stall_s: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "motioncard.viewer.stalled", f"ws://127.0.0.1:{port}",
                             "--stall-s", f"{stall_s:g}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


LIVE_FULL = ("--live-wait", "120", "--live-rate", "1000", "--live-can")


def test_a_viewer_that_stalls_or_vanishes_changes_nothing_in_the_log(env, tmp_path):
    _lockstep_run(env, tmp_path / "base.mcap")
    base = mcap_messages(tmp_path / "base.mcap")

    # a viewer that subscribes to everything at the full tick rate and then reads nothing for the whole
    # run: still stalled when it has finished (`bench --live` stalls one 10 s in a real-time run)
    port = free_port()
    viewer = _viewer(port, 600)
    stalled = _lockstep_run(env, tmp_path / "stalled.mcap", "--live", str(port), *LIVE_FULL)
    assert viewer.poll() is None, viewer.communicate()
    subscribed = json.loads(viewer.stdout.readline())["subscribed"]
    assert set(subscribed) >= {"/axis/x", "/can", "/polar", "/timing"}              # it was there, for everything
    viewer.kill()
    viewer.communicate(timeout=60)

    # a viewer killed (no close handshake) as soon as it has subscribed, while the run goes on
    port = free_port()
    viewer = _viewer(port, 600)
    run = subprocess.Popen(motioncard_cmd("run", "--mode", "lockstep", "--case", "C", "--turns", "0.5", "--live", str(port),
                                          *LIVE_FULL, "--log", str(tmp_path / "vanished.mcap"), "--json"),
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert "subscribed" in viewer.stdout.readline()
    viewer.kill()
    viewer.communicate(timeout=60)
    out, err = run.communicate(timeout=RUN_TIMEOUT_S)
    assert run.returncode == 0, err
    vanished = json.loads(out)

    for name, summary in (("stalled", stalled), ("vanished", vanished)):
        logged = mcap_messages(tmp_path / f"{name}.mcap")
        assert {t: len(m) for t, m in base.items() if t != "/can"} == {t: len(m) for t, m in logged.items() if t != "/can"}
        assert comparable(base) == comparable(logged), name
        assert summary["log_lost_ticks"] == 0 and summary["log_lost_frames"] == 0


def test_a_port_in_use_is_one_clear_line_before_the_run_starts(env, tmp_path):
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = holder.getsockname()[1]
        r = subprocess.run(motioncard_cmd("run", "--mode", "lockstep", "--live", f"127.0.0.1:{port}",
                                          "--log", str(tmp_path / "never.mcap")),
                           env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert f"port {port} is in use" in lines[0] and "--live" in lines[0]
    assert not (tmp_path / "never.mcap").exists()             # nothing started, nothing written


def test_a_non_loopback_host_needs_saying_and_warns(env, tmp_path):
    port = free_port()
    r = subprocess.run(motioncard_cmd("run", "--mode", "lockstep", "--turns", "0.05", "--live", f"0.0.0.0:{port}",
                                      "--log", str(tmp_path / "any.mcap"), "--json"),
                       env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    assert r.returncode == 0, r.stderr
    assert "warning: --live 0.0.0.0:" in r.stderr and "without authentication" in r.stderr


def test_replay_live_serves_a_log_as_its_run_did(node_client, env, tmp_path):
    log = tmp_path / "recorded.mcap"
    r = subprocess.run(motioncard_cmd("run", "--mode", "lockstep", "--case", "C", "--turns", "0.3", "--log", str(log), "--json"),
                       env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    assert r.returncode == 0, r.stderr
    port = free_port()
    client = subprocess.Popen([*node_client, f"ws://127.0.0.1:{port}", "/axis/x,/events,/polar", "300"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    replay = subprocess.run(motioncard_cmd("replay", str(log), "--live", str(port), "--live-wait", "120", "--rate", "4",
                                           "--json"), env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    out, err = client.communicate(timeout=60)
    assert replay.returncode == 0, replay.stderr
    assert client.returncode == 0, err
    lines = [json.loads(line) for line in out.splitlines()]
    logged = mcap_messages(log)
    polar, channel = check_against_log(lines, logged)
    check_scene(decode_scenes(polar, channel)[-1], logged)
    assert json.loads(replay.stdout)["passes"] == 1
