"""What ``--live [HOST:]PORT`` asks for: where the live view is served, how often, and what.

Parsing and the port check run in the control process before anything starts, so that bad input
is one clear line (the server itself starts in the log writer process, driver/recording/live.py).
"""

from __future__ import annotations

import errno
import ipaddress
import os
import socket
from dataclasses import dataclass

from machine.errors import MotionCardError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_RATE_HZ = 100.0          # per topic: what a plotting viewer takes without falling behind
POLAR_PERIOD_S = 0.5             # the polar contour-error scene is re-sent this often (run time)


@dataclass(frozen=True)
class LiveSpec:
    """The live view of one run: served on ``host``:``port`` (0: any free port) over the Foxglove
    WebSocket protocol; every topic but ``/events`` decimated to ``rate_hz`` (events at full rate);
    ``/can`` only with ``can`` (a few thousand frames/s, at full rate); with ``wait_s`` the run
    starts once a viewer has subscribed, or after ``wait_s`` without one."""

    host: str = DEFAULT_HOST
    port: int = 8765
    rate_hz: float = DEFAULT_RATE_HZ
    can: bool = False
    wait_s: float = 0.0          # before the run starts, wait this long for a viewer to subscribe

    @property
    def loopback(self) -> bool:
        """The server listens on a loopback address only."""
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False

    @property
    def address(self) -> str:
        """host:port as a viewer connects to it."""
        return self.host_port(self.port)

    def host_port(self, port: int) -> str:
        """``host:port`` (an IPv6 host in brackets) for ``port`` (the one served on when the spec's is 0)."""
        return f"[{self.host}]:{port}" if ":" in self.host else f"{self.host}:{port}"

    def url(self, port: int) -> str:
        """The ``ws://`` URL a viewer connects to when the server listens on ``port``."""
        return f"ws://{self.host_port(port)}"

    def every_ticks(self, period_s: float) -> int:
        """Serve one tick in this many (the decimation factor at the tick period ``period_s``)."""
        return max(1, int(round(1.0 / (self.rate_hz * period_s))))

    def warning(self) -> str | None:
        """The line to print when the view is reachable from other hosts (None on loopback)."""
        if self.loopback:
            return None
        return (f"warning: --live {self.address} serves the run to every host that can reach this one, "
                "without authentication; use 127.0.0.1 (the default) unless you mean it")


MAX_WAIT_S = 3600.0


def parse_live(text: str, rate_hz: float = DEFAULT_RATE_HZ, can: bool = False, period_s: float = 1e-3,
               wait_s: float = 0.0) -> LiveSpec:
    """``[HOST:]PORT`` (an IPv6 host in brackets: ``[::1]:8765``) -> LiveSpec; errors name the value
    and what is allowed. ``rate_hz`` must be within [1 Hz, the tick rate 1/``period_s``], ``wait_s``
    within [0, MAX_WAIT_S]."""
    text = text.strip()
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_HOST, text
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise MotionCardError(f"--live {text}: an IPv6 host goes in brackets, e.g. [::1]:8765")
    if not host:
        raise MotionCardError(f"--live {text}: the host before ':' is empty; give [HOST:]PORT, e.g. 127.0.0.1:8765")
    try:
        port = int(port_text)
    except ValueError:
        raise MotionCardError(f"--live {text}: the port {port_text!r} is not a number; give [HOST:]PORT, "
                              "PORT in [0, 65535] (0: any free port)") from None
    if not 0 <= port <= 65535:
        raise MotionCardError(f"--live {text}: port {port} outside [0, 65535] (0: any free port)")
    tick_rate = 1.0 / period_s
    if not 1.0 <= rate_hz <= tick_rate + 1e-9:
        raise MotionCardError(f"--live-rate {rate_hz:g}: must be in [1, {tick_rate:g}] Hz (the tick rate)")
    if not 0.0 <= wait_s <= MAX_WAIT_S:
        raise MotionCardError(f"--live-wait {wait_s:g}: must be in [0, {MAX_WAIT_S:g}] s")
    return LiveSpec(host=host, port=port, rate_hz=float(rate_hz), can=bool(can), wait_s=float(wait_s))


def check_port(spec: LiveSpec) -> None:
    """Fail now, with one line, if ``spec``'s address cannot be bound (a port in use, a host that is
    not this machine's). The server binds with SO_REUSEADDR, and so does this check."""
    if spec.port == 0:
        return
    try:
        infos = socket.getaddrinfo(spec.host, spec.port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise MotionCardError(f"--live {spec.address}: cannot resolve host {spec.host!r} ({exc.strerror})") from None
    family, _, _, _, sockaddr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(sockaddr)
        except OSError as exc:
            raise MotionCardError(bind_error(spec, exc.errno)) from None


def bind_error(spec: LiveSpec, code: int | None) -> str:
    """The one line for a live server that cannot bind (``code``: errno, None if unknown)."""
    if code == errno.EADDRINUSE:
        return (f"--live {spec.address}: port {spec.port} is in use (another run or viewer server holds it); "
                "choose another port, or 0 for any free one")
    if code == errno.EADDRNOTAVAIL:
        return f"--live {spec.address}: {spec.host} is not an address of this machine"
    if code == errno.EACCES:
        return f"--live {spec.address}: port {spec.port} needs privileges (ports below 1024); choose one above 1023"
    reason = os.strerror(code) if code else "the server did not start"
    return f"--live {spec.address}: cannot serve there ({reason})"
