"""A local inter-process CAN bus with SocketCAN semantics, for machines without SocketCAN.

python-can interface ``local`` (entry point group ``can.interface``): ``can.Bus(interface="local",
channel="mc0")``. Every member of a channel listens on one AF_UNIX ``SOCK_SEQPACKET`` socket in the
channel's directory and holds one connection to each other member; sending a frame is one datagram
on each of those connections. That gives SocketCAN's semantics:

* every frame reaches every other member; a member's own frames come back only with
  ``receive_own_messages=True``;
* frames from one sender arrive in the order they were sent (each connection is ordered), and a
  receiver may fall behind by thousands of frames before anything is lost (the sender's 1 MiB socket
  buffer; plain datagram sockets would stop at ``net.unix.max_dgram_qlen``, often 10);
* classic frames travel as ``struct can_frame`` (16 bytes), FD frames as ``struct canfd_frame``
  (72 bytes), each followed by the sender's ``time.time()`` at sending (float64): the received
  message's timestamp, as SocketCAN stamps a frame when it arrives (here the transit is
  microseconds), so a receiver that was itself held up still sees when its frames came. A member
  opened without ``fd=True`` ignores FD frames, as a SocketCAN socket without CAN_RAW_FD_FRAMES does;
* loopback only by construction: AF_UNIX never leaves the host;
* the channel directory is private: mode 0700, owned by the user, refused otherwise;
* members join and leave at any time; a dead or stuck member never blocks a sender: its frames
  are dropped (``MSG_DONTWAIT``) and counted in ``stats``.

``spin_s`` (keyword, default 0): ``recv`` polls without sleeping for up to that long before it blocks.
A sender whose receiver is asleep pays the kernel's wake-up (tens of microseconds on a VM); a
receiver that expects a frame within microseconds (the controller waiting for feedback, the node
waiting for the commands that follow it) spins instead, so neither side pays it.

Directory: ``$MOTIONCARD_LOCALBUS_DIR/<channel>``, else ``$XDG_RUNTIME_DIR/motioncard-can/<channel>``,
else ``<tmp>/motioncard-can-<uid>/<channel>``. Connections from another user are refused
(SO_PEERCRED), in addition to the directory's permissions.
"""

from __future__ import annotations

import errno
import fcntl
import mmap
import os
import re
import secrets
import select
import socket
import stat
import struct
import tempfile
import time
from collections import deque
from pathlib import Path
from typing import Any

import can
from can.bus import BusABC, CanProtocol

CAN_FRAME = struct.Struct("<IBBBB8s")        # struct can_frame
STAMP = struct.Struct("<d")             # the sender's time.time() after each frame
CANFD_FRAME = struct.Struct("<IBBBB64s")     # struct canfd_frame

CAN_EFF_FLAG = 0x80000000
CAN_RTR_FLAG = 0x40000000
CAN_ERR_FLAG = 0x20000000
CAN_EFF_MASK = 0x1FFFFFFF
CANFD_BRS = 0x01
CANFD_ESI = 0x02
CANFD_FDF = 0x04

CHANNEL_RE = re.compile(r"^[A-Za-z0-9_.-]{1,32}$")
DEFAULT_CHANNEL = "mc0"
PEER_REFRESH_S = 0.25
SOCKET_BUFFER_BYTES = 1 << 20


def default_root() -> Path:
    """Where the local bus keeps its channels: ``MOTIONCARD_LOCALBUS_DIR``, else
    ``$XDG_RUNTIME_DIR/motioncard-can``, else a per-user directory in the temporary directory.
    """
    override = os.environ.get("MOTIONCARD_LOCALBUS_DIR")
    if override:
        return Path(override)
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg and os.path.isdir(xdg):
        return Path(xdg) / "motioncard-can"
    return Path(tempfile.gettempdir()) / f"motioncard-can-{os.geteuid()}"


def ensure_private_dir(path: Path) -> Path:
    """Create ``path`` (mode 0700) if missing; refuse it unless it is ours and private."""
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = os.lstat(path)
    except OSError as exc:
        raise can.CanInitializationError(f"local bus directory {path}: {exc.strerror or exc}") from None
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise can.CanInitializationError(f"local bus directory {path}: is not a directory (symlinks are refused)")
    if st.st_uid != os.geteuid():
        raise can.CanInitializationError(
            f"local bus directory {path}: owned by uid {st.st_uid}, must be owned by uid {os.geteuid()}")
    if st.st_mode & 0o077:
        raise can.CanInitializationError(
            f"local bus directory {path}: mode {stat.S_IMODE(st.st_mode):04o}, must be 0700 (private to the user)")
    return path


def channel_directory(channel: str, root: Path | None = None) -> Path:
    """The private directory of ``channel`` under ``root`` (default: ``default_root()``), created if
    missing; a bad name or a directory that is not the user's own and private is refused.
    """
    if not isinstance(channel, str) or not CHANNEL_RE.match(channel):
        raise can.CanInitializationError(
            f"local bus channel {channel!r}: must be 1-32 characters of letters, digits, '_', '.', '-'")
    base = ensure_private_dir(root or default_root())
    return ensure_private_dir(base / channel)


def members(channel: str, root: Path | None = None) -> list[str]:
    """The socket paths of ``channel``'s members now (a member that died without ``shutdown`` is
    listed until a sender finds its socket dead): how a test or a tool sees that another process has
    joined."""
    return sorted(_member_sockets(channel_directory(channel, root)))


def _member_sockets(directory: Path) -> list[str]:
    """The socket paths in a channel's directory (raises ``OSError`` when it cannot be read)."""
    with os.scandir(directory) as it:
        return [e.path for e in it if e.name.endswith(".sock")]


def encode_frame(msg: can.Message, sent_s: float | None = None) -> bytes:
    """The datagram of ``msg``: its SocketCAN frame and the send time (``sent_s``, default now)."""
    return _frame_bytes(msg) + STAMP.pack(time.time() if sent_s is None else sent_s)


def _frame_bytes(msg: can.Message) -> bytes:
    can_id = msg.arbitration_id & CAN_EFF_MASK
    if msg.is_extended_id:
        can_id |= CAN_EFF_FLAG
    if msg.is_remote_frame:
        can_id |= CAN_RTR_FLAG
    if msg.is_error_frame:
        can_id |= CAN_ERR_FLAG
    data = bytes(msg.data)
    if msg.is_fd:
        flags = CANFD_FDF | (CANFD_BRS if msg.bitrate_switch else 0) | (CANFD_ESI if msg.error_state_indicator else 0)
        return CANFD_FRAME.pack(can_id, len(data), flags, 0, 0, data)
    length = msg.dlc if msg.is_remote_frame else len(data)
    return CAN_FRAME.pack(can_id, length, 0, 0, 0, data)


def decode_frame(buf: bytes, timestamp: float, channel: str) -> can.Message | None:
    """The message in a datagram, stamped with its send time (``timestamp``, the receive time, for
    a bare frame without one); None when it is no frame."""
    n = len(buf)
    if n in (CAN_FRAME.size + STAMP.size, CANFD_FRAME.size + STAMP.size):
        timestamp = STAMP.unpack_from(buf, n - STAMP.size)[0]
        buf = buf[:n - STAMP.size]
        n -= STAMP.size
    if n == CAN_FRAME.size:
        can_id, length, _, _, _, data = CAN_FRAME.unpack(buf)
        if length > 8:
            return None
        fd = False
        flags = 0
    elif n == CANFD_FRAME.size:
        can_id, length, flags, _, _, data = CANFD_FRAME.unpack(buf)
        if length > 64:
            return None
        fd = True
    else:
        return None
    remote = bool(can_id & CAN_RTR_FLAG)
    return can.Message(timestamp=timestamp, arbitration_id=can_id & CAN_EFF_MASK,
                       is_extended_id=bool(can_id & CAN_EFF_FLAG), is_remote_frame=remote,
                       is_error_frame=bool(can_id & CAN_ERR_FLAG), is_fd=fd,
                       bitrate_switch=bool(flags & CANFD_BRS), error_state_indicator=bool(flags & CANFD_ESI),
                       dlc=length, data=b"" if remote else data[:length], channel=channel, is_rx=True)


class LocalBus(BusABC):
    """See the module docstring. Extra keywords: ``directory`` (overrides the root), ``spin_s``."""

    def __init__(self, channel: Any = DEFAULT_CHANNEL, can_filters=None, receive_own_messages: bool = False,
                 fd: bool = False, directory: str | os.PathLike | None = None, spin_s: float = 0.0,
                 **kwargs: Any) -> None:
        channel = DEFAULT_CHANNEL if channel in (None, "") else str(channel)
        self.channel_info = f"local bus channel {channel!r}"
        self._channel = channel
        self._dir = channel_directory(channel, Path(directory) if directory else None)
        self._own_messages = bool(receive_own_messages)
        self._can_protocol = CanProtocol.CAN_FD if fd else CanProtocol.CAN_20
        self._fd = bool(fd)
        self.spin_s = float(spin_s)
        self.stats = {"sent": 0, "received": 0, "dropped_full": 0, "dropped_gone": 0, "malformed": 0, "rejected": 0}
        self._srv = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET | socket.SOCK_NONBLOCK | socket.SOCK_CLOEXEC)
        self._path = str(self._dir / f"{os.getpid()}-{secrets.token_hex(4)}.sock")
        try:
            self._srv.bind(self._path)
            os.chmod(self._path, 0o600)
            self._srv.listen(128)
        except OSError as exc:
            self._srv.close()
            raise can.CanInitializationError(f"{self.channel_info}: cannot listen on {self._path}: {exc}") from None
        self._out: dict[str, socket.socket] = {}        # peer listening path -> our connection to it
        self._in: list[socket.socket] = []              # connections peers made to us
        self._pending: deque[bytes] = deque()           # received, not yet returned
        self._own: deque[bytes] = deque()
        self._ep = select.epoll()                       # for fileno(): readable when anything is
        self._ep.register(self._srv.fileno(), select.EPOLLIN)
        self._peers: list[str] = []
        self._peers_time = 0.0
        self._open_generation()
        self._peers_stale = True
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)
        self._bump_generation()                         # join: the others re-read the member list
        self._connect_all()

    # -- membership ----------------------------------------------------------------------------
    def _refresh_peers(self) -> None:
        try:
            self._peers = [p for p in _member_sockets(self._dir) if p != self._path]
        except OSError:
            self._peers = []
        for gone in [p for p in self._out if p not in self._peers]:
            self._out.pop(gone).close()
        self._peers_time = time.monotonic()
        self._peers_stale = False

    def _peers_now(self) -> list[str]:
        """The other members: re-read when the channel's membership generation moved (a shared,
        memory-mapped counter every join and leave bumps: one memory read per send, no system call),
        when a connection broke, and every PEER_REFRESH_S anyway."""
        if (self._peers_stale or self._generation[0] != self._seen_generation
                or time.monotonic() - self._peers_time > PEER_REFRESH_S):
            self._seen_generation = int(self._generation[0])
            self._refresh_peers()
        return self._peers

    def _open_generation(self) -> None:
        path = self._dir / ".generation"
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        try:
            if os.fstat(fd).st_size < 8:
                os.ftruncate(fd, 8)
            self._gen_map = mmap.mmap(fd, 8)
        finally:
            os.close(fd)
        self._generation = memoryview(self._gen_map).cast("Q")
        self._seen_generation = -1

    def _bump_generation(self) -> None:
        fd = os.open(self._dir / ".generation", os.O_RDWR | os.O_CLOEXEC)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            self._generation[0] = self._generation[0] + 1
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def _connect(self, peer: str) -> socket.socket | None:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET | socket.SOCK_NONBLOCK | socket.SOCK_CLOEXEC)
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCKET_BUFFER_BYTES)
            s.connect(peer)
        except BlockingIOError:                         # its accept backlog is full: try again later
            s.close()
            return None
        except OSError:
            s.close()
            self._peer_gone(peer)
            return None
        self._out[peer] = s
        return s

    def _connect_all(self) -> None:
        for peer in self._peers_now():
            if peer not in self._out:
                self._connect(peer)

    def _peer_gone(self, peer: str) -> None:
        """A member that no longer listens: drop it, and remove its socket file if its process is dead."""
        self.stats["dropped_gone"] += 1
        self._peers_stale = True
        s = self._out.pop(peer, None)
        if s is not None:
            s.close()
        try:
            pid = int(os.path.basename(peer).split("-", 1)[0])
            os.kill(pid, 0)
        except ProcessLookupError:
            try:
                os.unlink(peer)
            except OSError:
                pass
        except (ValueError, OSError):
            pass

    def _accept_pending(self) -> None:
        while True:
            try:
                conn, _ = self._srv.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
            _, uid, _ = struct.unpack("3i", creds)
            if uid != os.geteuid():
                self.stats["rejected"] += 1              # another user: no frames from it
                conn.close()
                continue
            conn.setblocking(False)
            self._in.append(conn)
            self._ep.register(conn.fileno(), select.EPOLLIN)
            self._peers_stale = True                     # a new member: connect back to it on the next send

    # -- BusABC ----------------------------------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` to every other member of the channel (``timeout`` is not used: a full member's
        frames are dropped and counted, never waited for); an FD frame needs ``fd=True``.
        """
        if msg.is_fd and not self._fd:
            raise can.CanOperationError(f"{self.channel_info}: CAN FD frame on a bus opened without fd=True")
        data = encode_frame(msg)
        out = self._out
        for peer in self._peers_now():
            s = out.get(peer) or self._connect(peer)
            if s is None:
                continue
            try:
                s.send(data, socket.MSG_DONTWAIT)
            except BlockingIOError:
                self.stats["dropped_full"] += 1          # that member is not reading: never wait for it
            except OSError as exc:
                if exc.errno in (errno.EPIPE, errno.ECONNRESET, errno.ECONNREFUSED, errno.ENOTCONN):
                    self._peer_gone(peer)
                else:
                    self.stats["dropped_full"] += 1
        if self._own_messages:
            self._own.append(data)
        self.stats["sent"] += 1

    def _gather(self, wait: float | None) -> None:
        """Move what is readable into the pending queue, waiting up to ``wait`` (None: forever)."""
        socks = [self._srv, *self._in]
        try:
            ready = select.select(socks, (), (), wait)[0] if wait is None or wait > 0 else select.select(socks, (), (), 0)[0]
        except (OSError, ValueError):
            return
        for s in ready:
            if s is self._srv:
                self._accept_pending()
                continue
            try:
                buf = s.recv(CANFD_FRAME.size)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                buf = b""
            if buf:
                self._pending.append(buf)
            else:                                        # the member left
                self._ep.unregister(s.fileno())
                self._in.remove(s)
                s.close()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """Poll for up to ``spin_s``, then wait in select(), whose timeout has microsecond resolution."""
        now = time.perf_counter()
        deadline = None if timeout is None else now + timeout
        spin_end = now + (self.spin_s if deadline is None else min(self.spin_s, timeout))
        while True:
            while self._own or self._pending:
                buf = self._own.popleft() if self._own else self._pending.popleft()
                msg = self._accept(buf)
                if msg is not None:
                    return msg, False
            now = time.perf_counter()
            if now < spin_end:
                self._gather(0.0)
                continue
            if deadline is None:
                self._gather(None)
                continue
            left = deadline - now
            if left <= 0.0:
                self._gather(0.0)
                if not self._pending:
                    return None, False
                continue
            self._gather(left)

    def _accept(self, buf: bytes) -> can.Message | None:
        """The frame in a datagram, or None for a malformed or an unwanted FD frame."""
        msg = decode_frame(buf, time.time(), self._channel)
        if msg is None:
            self.stats["malformed"] += 1
            return None
        if msg.is_fd and not self._fd:
            return None
        self.stats["received"] += 1
        return msg

    def fileno(self) -> int:
        """An epoll descriptor that is readable whenever a frame or a new member is waiting."""
        return self._ep.fileno()

    def shutdown(self) -> None:
        """Leave the channel: close every connection and remove this member's socket."""
        if self._is_shutdown:
            return
        try:
            for s in [*self._out.values(), *self._in]:
                s.close()
            self._srv.close()
            self._ep.close()
            try:
                os.unlink(self._path)
            except OSError:
                pass
            try:
                self._bump_generation()                 # leave
            except OSError:
                pass
            self._generation.release()
            self._gen_map.close()
        finally:
            super().shutdown()

    @staticmethod
    def _detect_available_configs() -> list[dict[str, Any]]:
        root = default_root()
        try:
            names = sorted(p.name for p in root.iterdir() if p.is_dir() and CHANNEL_RE.match(p.name))
        except OSError:
            return []
        return [{"interface": "local", "channel": n} for n in names]
