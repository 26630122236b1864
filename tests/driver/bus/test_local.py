"""The local inter-process bus: SocketCAN semantics, privacy, members coming and going."""

import os
import socket
import stat
import subprocess
import sys
import time

import can
import pytest

from driver.bus import local as localbus


@pytest.fixture
def root(tmp_path, monkeypatch):
    d = tmp_path / "lb"
    monkeypatch.setenv("MOTIONCARD_LOCALBUS_DIR", str(d))
    return d


def bus(channel="t", **kw):
    return can.Bus(interface="local", channel=channel, **kw)


def msg(i, **kw):
    return can.Message(arbitration_id=i, data=[i & 0xFF, 1, 2], is_extended_id=False, **kw)


def test_registered_as_python_can_interface(root):
    assert "local" in can.VALID_INTERFACES
    with bus() as b:
        assert isinstance(b, localbus.LocalBus)


def test_every_other_member_receives_in_order_and_not_itself(root):
    a, b, c = bus(), bus(), bus()
    try:
        got = {b: [], c: []}
        for burst in range(10):              # bursts below the kernel's datagram queue limit
            for i in range(8):
                a.send(msg(burst * 8 + i))
            for member in (b, c):
                got[member] += [member.recv(1.0).arbitration_id for _ in range(8)]
        assert got[b] == got[c] == list(range(80))
        assert a.recv(0.05) is None
        assert a.stats["dropped_full"] == 0
    finally:
        for m in (a, b, c):
            m.shutdown()


def test_own_frames_only_when_asked(root):
    a, b = bus(receive_own_messages=True), bus()
    try:
        a.send(msg(7))
        assert a.recv(1.0).arbitration_id == 7
        assert b.recv(1.0).arbitration_id == 7
    finally:
        a.shutdown()
        b.shutdown()


def test_channels_are_separate(root):
    a, b = bus("one"), bus("two")
    try:
        a.send(msg(1))
        assert b.recv(0.05) is None
    finally:
        a.shutdown()
        b.shutdown()


def test_fields_round_trip_classic_extended_remote_and_fd(root):
    a, b, fd = bus(fd=True), bus(), bus(fd=True)
    try:
        frames = [can.Message(arbitration_id=0x1ABCDEF0, data=[1, 2, 3, 4, 5, 6, 7, 8], is_extended_id=True),
                  can.Message(arbitration_id=0x123, is_remote_frame=True, dlc=4, is_extended_id=False),
                  can.Message(arbitration_id=0x55, data=bytes(range(48)), is_fd=True, bitrate_switch=True,
                              is_extended_id=False)]
        for f in frames:
            a.send(f)
        got_fd = [fd.recv(1.0) for _ in frames]
        for f, g in zip(frames, got_fd):
            assert f.equals(g, timestamp_delta=None, check_direction=False, check_channel=False)
        got_classic = [b.recv(0.2) for _ in frames]
        assert [g.arbitration_id for g in got_classic if g] == [0x1ABCDEF0, 0x123]   # FD frame not delivered
        with pytest.raises(can.CanOperationError, match="fd=True"):
            b.send(frames[2])
    finally:
        for m in (a, b, fd):
            m.shutdown()


def test_dead_member_never_blocks_a_sender_and_is_counted(root):
    a, b = bus(), bus()
    try:
        # a member that never reads: its queue fills and further frames are dropped, not waited for
        # (a send that waited would hang here): every frame is either delivered, in order, or counted
        for i in range(20000):
            a.send(msg(i % 0x7FF))
        assert a.stats["dropped_full"] > 0 and a.stats["sent"] == 20000
        delivered = []
        while (m := b.recv(0.05)) is not None:
            delivered.append(m.arbitration_id)
        assert delivered and delivered == [i % 0x7FF for i in range(len(delivered))]
        assert len(delivered) + a.stats["dropped_full"] == 20000
        # a member whose process died without closing: ECONNREFUSED, counted, file cleaned up
        proc = subprocess.run([sys.executable, "-c",
                               "import can,os; b=can.Bus(interface='local', channel='t'); os._exit(0)"],
                              env=dict(os.environ), timeout=60)
        assert proc.returncode == 0
        before = a.stats["dropped_gone"]
        a.send(msg(1))
        a.send(msg(2))
        assert a.stats["dropped_gone"] > before
        a.send(msg(3))
        assert len(list((root / "t").glob("*.sock"))) == 2
    finally:
        a.shutdown()
        b.shutdown()


def test_members_join_and_leave_at_any_time(root):
    a = bus()
    try:
        a.send(msg(1))                      # nobody there: fine
        b = bus()
        a.send(msg(2))
        assert b.recv(1.0).arbitration_id == 2
        b.shutdown()
        a.send(msg(3))                      # b left: fine
        c = bus()
        a.send(msg(4))
        assert c.recv(1.0).arbitration_id == 4
        c.shutdown()
    finally:
        a.shutdown()
    assert list((root / "t").glob("*.sock")) == []


def test_directory_is_private_and_other_modes_are_refused(root):
    with bus():
        for d in (root, root / "t"):
            st = os.stat(d)
            assert stat.S_IMODE(st.st_mode) == 0o700 and st.st_uid == os.geteuid()
    os.chmod(root / "t", 0o755)
    with pytest.raises(can.CanInitializationError, match="must be 0700"):
        bus()
    os.chmod(root / "t", 0o700)
    (root / "link").symlink_to(root / "t")
    with pytest.raises(can.CanInitializationError, match="symlinks are refused"):
        bus("link")


def test_bad_channel_name_is_refused(root):
    with pytest.raises(can.CanInitializationError, match="channel '../x'"):
        bus("../x")


def test_loopback_only_by_construction(root):
    with bus() as a, bus() as b:
        a.send(msg(1))
        assert b.recv(1.0) is not None
        socks = [a._srv, *a._out.values(), b._srv, *b._in]
        assert socks and all(s.family == socket.AF_UNIX for s in socks)


def test_a_reader_that_falls_behind_by_thousands_of_frames_loses_none(root):
    a, b = bus(), bus()
    try:
        for i in range(2000):                        # b reads nothing meanwhile
            a.send(msg(i % 0x7FF))
        got = [b.recv(1.0).arbitration_id for _ in range(2000)]
        assert got == [i % 0x7FF for i in range(2000)] and a.stats["dropped_full"] == 0
    finally:
        a.shutdown()
        b.shutdown()


def test_recv_timeout_is_honoured(root):
    with bus() as b:
        t0 = time.monotonic()
        assert b.recv(0.1) is None
        assert time.monotonic() - t0 >= 0.09         # waited (a busy host may make it wait longer)


def test_available_configs_list_channels(root):
    with bus("chan1"):
        assert {"interface": "local", "channel": "chan1"} in localbus.LocalBus._detect_available_configs()


def _as_other_user(fn):
    """Run ``fn`` in a child process switched to the 'nobody' user; return what it reports."""
    import pickle
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            os.setgroups([])
            os.setgid(65534)
            os.setuid(65534)
            result = fn()
        except BaseException as exc:              # report, never run on in the child
            result = f"{type(exc).__name__}: {exc}"
        os.write(w, pickle.dumps(result))
        os._exit(0)
    os.close(w)
    data = b""
    while chunk := os.read(r, 65536):
        data += chunk
    os.waitpid(pid, 0)
    return pickle.loads(data)


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to switch to a second user (uid 65534)")
def test_a_second_user_cannot_join_or_inject(root):
    victim = bus("sec")
    member = victim._path
    try:
        def join():
            try:
                can.Bus(interface="local", channel="sec")
                return "joined"
            except can.CanInitializationError as exc:
                return f"refused: {exc}"

        def inject():
            s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            try:
                s.connect(member)
                s.send(localbus.encode_frame(can.Message(arbitration_id=0x201, data=bytes(8), is_extended_id=False)))
                return "injected"
            except OSError as exc:
                return f"refused: {exc.strerror}"
        assert _as_other_user(join).startswith("refused")
        assert _as_other_user(inject) == "refused: Permission denied"
        assert victim.recv(0.2) is None
    finally:
        victim.shutdown()


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to switch to a second user (uid 65534)")
def test_connections_from_another_uid_are_refused_even_past_the_directory(monkeypatch):
    """Defence in depth: a foreign connection that reaches the socket (here: root opens the way) is
    refused by its credentials (SO_PEERCRED) and delivers nothing."""
    import shutil
    import tempfile
    base = tempfile.mkdtemp(dir="/tmp")
    monkeypatch.setenv("MOTIONCARD_LOCALBUS_DIR", os.path.join(base, "lb"))
    victim = bus("sec2")
    for d in (base, os.path.join(base, "lb"), os.path.join(base, "lb", "sec2")):
        os.chmod(d, 0o711)                        # what the bus itself never allows
    os.chmod(victim._path, 0o666)
    try:
        def inject():
            s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            s.connect(victim._path)
            s.send(localbus.encode_frame(can.Message(arbitration_id=0x201, data=bytes(8), is_extended_id=False)))
            return "sent"
        assert _as_other_user(inject) == "sent"
        assert victim.recv(0.3) is None
        assert victim.stats["rejected"] == 1
    finally:
        victim.shutdown()
        shutil.rmtree(base, ignore_errors=True)


def test_members_lists_who_has_joined_and_forgets_who_left(root):
    assert localbus.members("mem1") == []
    with bus("mem1"):
        with bus("mem1"):
            assert len(localbus.members("mem1")) == 2
        assert len(localbus.members("mem1")) == 1
    assert localbus.members("mem1") == []
