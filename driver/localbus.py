"""A local inter-process CAN bus with SocketCAN semantics, for machines without SocketCAN.

python-can interface ``local`` (entry point group ``can.interface``): ``can.Bus(interface="local",
channel="mc0")``. Every member of a channel binds one AF_UNIX datagram socket in the channel's
directory; sending a frame is one datagram to every other member. That gives SocketCAN's semantics:

* every frame reaches every other member; a member's own frames come back only with
  ``receive_own_messages=True``;
* frames from one sender arrive in the order they were sent (AF_UNIX datagrams are ordered);
* classic frames travel as ``struct can_frame`` (16 bytes), FD frames as ``struct canfd_frame``
  (72 bytes); a member opened without ``fd=True`` ignores FD frames, as a SocketCAN socket without
  CAN_RAW_FD_FRAMES does;
* loopback only by construction: AF_UNIX never leaves the host;
* the channel directory is private: mode 0700, owned by the user, refused otherwise;
* members join and leave at any time; a dead or stuck member never blocks a sender: its frames
  are dropped (``MSG_DONTWAIT``) and counted in ``stats``.

``spin_s`` (keyword, default 0): ``recv`` polls without sleeping for up to that long before it blocks.
A sender whose receiver is asleep pays the kernel's wake-up (tens of microseconds on a VM); a
receiver that expects a frame within microseconds (the controller waiting for feedback, the node
waiting for the commands that follow it) spins instead, so neither side pays it.

Directory: ``$MOTIONCARD_LOCALBUS_DIR/<channel>``, else ``$XDG_RUNTIME_DIR/motioncard-can/<channel>``,
else ``<tmp>/motioncard-can-<uid>/<channel>``. Note the kernel limit ``net.unix.max_dgram_qlen``
(often 10): a member that stops reading for that many frames starts losing them, and the senders
count the loss.
"""

from __future__ import annotations

import errno
import os
import re
import secrets
import select
import socket
import stat
import struct
import tempfile
import time
from pathlib import Path
from typing import Any

import can
from can.bus import BusABC, CanProtocol

CAN_FRAME = struct.Struct("<IBBBB8s")        # struct can_frame
CANFD_FRAME = struct.Struct("<IBBBB64s")     # struct canfd_frame
CONTROL = struct.Struct("<4sB3x")            # member join / leave notices
MAGIC = b"MCLB"
HELLO, BYE = 1, 2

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
    if not isinstance(channel, str) or not CHANNEL_RE.match(channel):
        raise can.CanInitializationError(
            f"local bus channel {channel!r}: must be 1-32 characters of letters, digits, '_', '.', '-'")
    base = ensure_private_dir(root or default_root())
    return ensure_private_dir(base / channel)


def encode_frame(msg: can.Message) -> bytes:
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
    n = len(buf)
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
    """See the module docstring. Extra keyword: ``directory`` (overrides the root directory)."""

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
        self.stats = {"sent": 0, "received": 0, "dropped_full": 0, "dropped_gone": 0, "malformed": 0}
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
        self._path = str(self._dir / f"{os.getpid()}-{secrets.token_hex(4)}.sock")
        try:
            self._sock.bind(self._path)
            os.chmod(self._path, 0o600)
            for opt in (socket.SO_SNDBUF, socket.SO_RCVBUF):
                self._sock.setsockopt(socket.SOL_SOCKET, opt, SOCKET_BUFFER_BYTES)
        except OSError as exc:
            self._sock.close()
            raise can.CanInitializationError(f"{self.channel_info}: cannot bind {self._path}: {exc}") from None
        self._peers: list[str] = []
        self._peers_mtime = -1
        self._peers_time = 0.0
        self._peers_stale = True
        self._sock.setblocking(False)
        self.spin_s = float(spin_s)
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)
        self._announce(HELLO)

    # -- membership ----------------------------------------------------------------------------
    def _refresh_peers(self) -> None:
        try:
            self._peers_mtime = os.stat(self._dir).st_mtime_ns
            with os.scandir(self._dir) as it:
                self._peers = [e.path for e in it if e.name.endswith(".sock") and e.path != self._path]
        except OSError:
            self._peers = []
        self._peers_time = time.monotonic()
        self._peers_stale = False

    def _peers_now(self) -> list[str]:
        if self._peers_stale or time.monotonic() - self._peers_time > PEER_REFRESH_S:
            self._refresh_peers()
        else:
            try:
                if os.stat(self._dir).st_mtime_ns != self._peers_mtime:
                    self._refresh_peers()
            except OSError:
                self._peers = []
        return self._peers

    def _announce(self, op: int) -> None:
        note = CONTROL.pack(MAGIC, op)
        for peer in self._peers_now():
            try:
                self._sock.sendto(note, socket.MSG_DONTWAIT, peer)
            except OSError:
                pass

    def _peer_gone(self, peer: str) -> None:
        """A member that no longer reads: remove its socket file if its process is dead."""
        self.stats["dropped_gone"] += 1
        self._peers_stale = True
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

    # -- BusABC ----------------------------------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.is_fd and not self._fd:
            raise can.CanOperationError(f"{self.channel_info}: CAN FD frame on a bus opened without fd=True")
        data = encode_frame(msg)
        sock = self._sock
        for peer in self._peers_now():
            try:
                sock.sendto(data, socket.MSG_DONTWAIT, peer)
            except BlockingIOError:
                self.stats["dropped_full"] += 1
            except (ConnectionRefusedError, FileNotFoundError):
                self._peer_gone(peer)
            except OSError as exc:
                if exc.errno in (errno.ECONNREFUSED, errno.ENOENT, errno.ENOTSOCK):
                    self._peer_gone(peer)
                else:
                    self.stats["dropped_full"] += 1
        if self._own_messages:
            try:
                sock.sendto(data, socket.MSG_DONTWAIT, self._path)
            except OSError:
                self.stats["dropped_full"] += 1
        self.stats["sent"] += 1

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """Poll for up to ``spin_s``, then wait in select(), whose timeout has microsecond resolution
        (a socket timeout would be rounded up to whole milliseconds by poll())."""
        sock = self._sock
        now = time.perf_counter()
        deadline = None if timeout is None else now + timeout
        spin_end = now + (self.spin_s if deadline is None else min(self.spin_s, timeout))
        while True:
            try:
                buf = sock.recv(CANFD_FRAME.size)
            except BlockingIOError:
                now = time.perf_counter()
                if now < spin_end:
                    continue
                if deadline is None:
                    select.select((sock,), (), ())
                    continue
                left = deadline - now
                if left <= 0.0:
                    return None, False
                select.select((sock,), (), (), left)
                continue
            msg = self._accept(buf)
            if msg is not None:
                return msg, False

    def _accept(self, buf: bytes) -> can.Message | None:
        """The frame in a datagram, or None for a membership notice, a malformed or an unwanted FD frame."""
        if len(buf) == CONTROL.size and buf[:4] == MAGIC:
            self._peers_stale = True
            return None
        msg = decode_frame(buf, time.time(), self._channel)
        if msg is None:
            self.stats["malformed"] += 1
            return None
        if msg.is_fd and not self._fd:
            return None
        self.stats["received"] += 1
        return msg

    def fileno(self) -> int:
        return self._sock.fileno()

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        try:
            self._announce(BYE)
        finally:
            self._sock.close()
            try:
                os.unlink(self._path)
            except OSError:
                pass
            super().shutdown()

    @staticmethod
    def _detect_available_configs() -> list[dict[str, Any]]:
        root = default_root()
        try:
            names = sorted(p.name for p in root.iterdir() if p.is_dir() and CHANNEL_RE.match(p.name))
        except OSError:
            return []
        return [{"interface": "local", "channel": n} for n in names]
