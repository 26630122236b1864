"""The live view's pieces: --live parsing and the port check, the polar view's geometry, and the
server's decimation and scene (in this process, against foxglove-sdk's real server)."""

from __future__ import annotations

import socket

import numpy as np
import pytest

from driver.recording import polar_view
from driver.recording.live_spec import LiveSpec, check_port, parse_live
from machine.errors import MotionCardError


@pytest.mark.parametrize("text, host, port", [
    ("8765", "127.0.0.1", 8765), ("0", "127.0.0.1", 0), ("localhost:9000", "localhost", 9000),
    ("0.0.0.0:8765", "0.0.0.0", 8765), ("[::1]:8765", "::1", 8765), (" 127.0.0.2:1 ", "127.0.0.2", 1),
])
def test_live_addresses_parse(text, host, port):
    spec = parse_live(text)
    assert (spec.host, spec.port) == (host, port)


@pytest.mark.parametrize("text, says", [
    ("", "is not a number"), ("http", "is not a number"), ("65536", "outside [0, 65535]"), ("-1", "outside"),
    (":8765", "host before ':' is empty"), ("::1:8765", "in brackets"), ("host:port", "'port' is not a number"),
])
def test_bad_live_addresses_name_the_value_and_the_allowed(text, says):
    with pytest.raises(MotionCardError, match="--live") as e:
        parse_live(text)
    assert says in str(e.value)


def test_rate_and_wait_bounds_and_decimation():
    assert parse_live("1", rate_hz=100.0).every_ticks(1e-3) == 10
    assert parse_live("1", rate_hz=1000.0).every_ticks(1e-3) == 1
    assert parse_live("1", rate_hz=30.0).every_ticks(1e-3) == 33
    assert parse_live("1", rate_hz=50.0, period_s=2e-3).every_ticks(2e-3) == 10
    with pytest.raises(MotionCardError, match=r"--live-rate 2000: must be in \[1, 1000\] Hz"):
        parse_live("1", rate_hz=2000.0)
    with pytest.raises(MotionCardError, match=r"--live-rate 0.5"):
        parse_live("1", rate_hz=0.5)
    with pytest.raises(MotionCardError, match=r"--live-wait -1"):
        parse_live("1", wait_s=-1.0)


def test_addresses_and_urls_bracket_ipv6_hosts():
    assert LiveSpec("127.0.0.1", 8765).address == "127.0.0.1:8765"
    assert LiveSpec("::1", 0).url(40123) == "ws://[::1]:40123"
    assert LiveSpec("localhost").url(1) == "ws://localhost:1"


def test_only_loopback_is_quiet():
    assert LiveSpec("127.0.0.1").warning() is None and LiveSpec("::1").warning() is None
    assert LiveSpec("localhost").warning() is None
    for host in ("0.0.0.0", "192.168.1.5", "myhost"):
        assert "without authentication" in LiveSpec(host).warning()


def test_a_port_in_use_is_refused_by_the_check():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(MotionCardError, match=f"port {port} is in use"):
            check_port(LiveSpec(port=port))
    check_port(LiveSpec(port=port))                  # free again
    check_port(LiveSpec(port=0))                     # any free port: nothing to check
    with pytest.raises(MotionCardError, match="not an address of this machine"):
        check_port(LiveSpec(host="192.0.2.1", port=port))   # TEST-NET-1: never this machine's


@pytest.mark.parametrize("max_error, radius, expected", [
    (0.0015, 30.0, 5000.0),      # 0.25 * 30 / 0.0015 = 5000
    (0.0016, 30.0, 2000.0),      # 4687.5 -> 2000
    (0.03, 30.0, 200.0),         # 250 -> 200
    (0.1, 30.0, 50.0),           # 75 -> 50
    (10.0, 30.0, 1.0),           # larger than FILL * R: no magnification below 1
    (0.0, 30.0, 1.0),
])
def test_magnification_is_the_largest_1_2_5_step_that_fits(max_error, radius, expected):
    m = polar_view.magnification_for(max_error, radius)
    assert m == pytest.approx(expected)
    if max_error > 0 and expected > 1:
        assert m * max_error <= polar_view.FILL * radius + 1e-12


def test_the_polar_trace_keeps_angles_and_scales_radial_errors():
    rng = np.random.default_rng(1)
    c, R, m = np.array([3.0, -2.0]), 30.0, 500.0
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    e = rng.normal(0, 2e-3, th.size)
    pts = c + (R + e)[:, None] * np.column_stack((np.cos(th), np.sin(th)))
    trace = polar_view.polar_trace(pts, c, R, m)
    d = trace - c
    assert np.allclose(np.hypot(d[:, 0], d[:, 1]), R + m * e)
    assert np.allclose(np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - th))), 0, atol=1e-9)
    assert np.allclose(polar_view.radial_errors_mm(pts, c, R), e)


def test_thinning_keeps_ends_and_bounds_the_count():
    p = np.arange(10_001 * 2, dtype=float).reshape(-1, 2)
    t = polar_view.thin(p, 2000)
    assert len(t) <= 2000 and (t[0] == p[0]).all() and (t[-1] == p[-1]).all()
    assert polar_view.thin(p[:50], 2000) is not None and len(polar_view.thin(p[:50], 2000)) == 50


def decoded(scene):
    """A foxglove-sdk SceneUpdate (write-only) read back through its own protobuf schema."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    schema = type(scene).get_schema()
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(scene.encode())


def test_the_server_decimates_and_draws_the_circle_it_was_given():
    from driver.motion.trajectory import circle_test
    from driver.recording.live import LiveServer
    from machine.model import load_machine
    traj = circle_test(load_machine(), 30.0, 5000.0, turns=0.25)
    server = LiveServer(parse_live("0"), ["x", "y"], 1e-3, traj)
    assert server.start() > 0
    try:
        assert [k for k in range(35) if server.due(k)] == [0, 10, 20, 30]
        c = np.asarray(traj.circle.center)
        for k in range(traj.ticks):
            d = traj.ref_mm[k, :2] - c
            server.position(k, c + d * (1 + 1e-4), bool(traj.measured[k]))    # 3 um outside
        scene = decoded(server.scene(0))
        text = scene.entities[0].texts[0].text
        assert "contour error x2000" in text and "largest so far 3 um" in text   # 0.25 * 30 / 0.003 = 2500 -> 2000
        trace = np.array([[p.x, p.y] for p in scene.entities[0].lines[3].points])
        assert np.allclose(np.hypot(*(trace - c).T), 30.0 + 2000 * 0.003, atol=1e-6)
    finally:
        server.stop()
