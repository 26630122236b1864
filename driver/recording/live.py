"""The live view: the log writer's messages served over the Foxglove WebSocket protocol.

``LiveServer`` lives in the log writer process (driver/recording/writer.py): the writer encodes
every message once for the MCAP file and hands the same bytes, decimated, to the server, which is
foxglove-sdk's (a Rust server on its own threads). ``Channel.log`` only queues: a viewer that falls
behind loses its oldest queued messages (the SDK's per-client backlog), one that stops reading is
eventually disconnected by the SDK, and neither slows the writer, let alone the control loop,
which is another process. The MCAP file gets every message whatever the viewers do.

Topics and JSON schemas are the MCAP log's (driver/recording/schema.py): ``/axis/<name>``,
``/timing`` and ``/path`` at the ticks k with k % every == 0 (``LiveSpec.every_ticks``), ``/events``
every one, ``/can`` every frame when asked for. One more topic exists only live: ``/polar``, a
``foxglove.SceneUpdate`` (protobuf, a Foxglove well-known schema, drawn by the 3D panel) of the
magnified polar contour error (driver/recording/polar_view.py), re-sent every 0.5 s of run time.
A scene, not an image: a few kB of vertices instead of a rendering every 0.5 s on the cores the
control loop and the emulator share; it stays sharp when zoomed, and the numbers stay numbers.

Import this module only in the process that serves (foxglove-sdk starts a runtime with threads,
which a later fork would not carry over).
"""

from __future__ import annotations

import os
import re
import threading
from typing import Any

import numpy as np

from driver.card.realtime import all_cpus
from driver.recording import polar_view
from driver.recording import schema as logschema
from driver.recording.live_spec import POLAR_PERIOD_S, LiveSpec

POLAR_TOPIC = "/polar"
POLAR_FRAME = "path"          # the scene's frame: the machine's x/y plane, in mm
DRAIN_S = 0.3                 # at the end, the time the SDK is given to send what was queued


class LiveStartError(Exception):
    """The server could not start; ``errno`` as the OS gave it (None when unknown)."""

    def __init__(self, message: str, code: int | None):
        super().__init__(message)
        self.errno = code


class _Subscriptions:
    """foxglove-sdk's server listener: notes the first subscription (called on the server's threads)."""

    def __init__(self) -> None:
        self.first = threading.Event()

    def on_subscribe(self, client, channel) -> None:
        self.first.set()

    def on_unsubscribe(self, client, channel) -> None:
        pass


class LiveServer:
    """One run's live view (see the module docstring). ``start()`` binds or raises ``LiveStartError``;
    then the writer calls ``due``, ``publish``, ``position`` and ``tick_done`` per tick and ``stop()``
    at the end."""

    def __init__(self, spec: LiveSpec, axis_names: list[str], period_s: float, trajectory=None, name: str = "motioncard",
                 avoid_cpus: frozenset[int] = frozenset()):
        self.spec = spec
        self.avoid_cpus = frozenset(avoid_cpus)
        self._main_tid = threading.get_native_id()
        self._demoted: set[int] = set()
        self.axis_names = list(axis_names)
        self.every = spec.every_ticks(period_s)
        self.polar_every = max(1, int(round(POLAR_PERIOD_S / period_s)))
        self.trajectory = trajectory
        self.name = name
        self.port = 0
        self.server = None
        self.channels: dict[str, Any] = {}
        self.sent = 0
        n = trajectory.ticks if trajectory is not None else 0
        self._points = np.empty((n, 2))          # measured positions so far (the run's own offset removed)
        self._n_points = 0
        self._max_error = 0.0

    # -- life cycle --------------------------------------------------------------------------------
    def start(self) -> int:
        """Bind and serve; returns the port (the one chosen when the spec's is 0)."""
        import foxglove
        from foxglove.channels import SceneUpdateChannel
        self._ctx = foxglove.Context()
        self.subscriptions = _Subscriptions()
        try:
            self.server = foxglove.start_server(name=self.name, host=self.spec.host, port=self.spec.port,
                                                context=self._ctx, server_listener=self.subscriptions)
        except RuntimeError as exc:                     # FoxgloveError: Failed to bind port: ... (os error N)
            m = re.search(r"os error (\d+)", str(exc))
            raise LiveStartError(str(exc), int(m.group(1)) if m else None) from None
        self.port = int(self.server.port)
        topics = logschema.topics(self.axis_names)
        for topic, schema_name in topics.items():
            if topic == logschema.CAN_TOPIC and not self.spec.can:
                continue
            self.channels[topic] = foxglove.Channel(
                topic, schema=foxglove.Schema(name=schema_name, encoding="jsonschema",
                                              data=logschema.schema_bytes(schema_name)),
                message_encoding="json", context=self._ctx)
        self._polar = SceneUpdateChannel(POLAR_TOPIC, context=self._ctx)
        self.demote_threads()
        return self.port

    def demote_threads(self) -> int:
        """Put the server's own threads (every thread of this process but the writer's) under
        SCHED_IDLE and off ``avoid_cpus`` (the controller's CPU): they run only on time nobody else
        wants, and their wake-ups (one per queued message) never land on the control loop's CPU.
        New threads since the last call are caught by the next (the writer calls it at each flush).
        Returns how many threads it demoted now."""
        try:
            tids = [int(t) for t in os.listdir("/proc/self/task")]
        except OSError:
            return 0
        cpus = all_cpus() - self.avoid_cpus
        n = 0
        for tid in tids:
            if tid == self._main_tid or tid in self._demoted:
                continue
            self._demoted.add(tid)
            try:
                os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
                if cpus:
                    os.sched_setaffinity(tid, cpus)
                n += 1
            except (OSError, AttributeError):
                pass                                   # gone already, or not permitted: it stays as it was
        return n

    def wait_for_viewer(self, timeout_s: float, settle_s: float = 0.2) -> bool:
        """Wait up to ``timeout_s`` for a first subscription, then ``settle_s`` for the viewer's other
        subscriptions of the same moment; whether one came."""
        if not self.subscriptions.first.wait(timeout_s):
            return False
        threading.Event().wait(settle_s)
        return True

    def stop(self, timeout_s: float = 1.0, drain_s: float = DRAIN_S) -> None:
        """Close the viewers' connections, waiting at most ``timeout_s``: the SDK's stop waits for
        each connection to close, which a viewer that does not read delays until it gives up. Before
        that, ``drain_s`` for the SDK's sender to write what was queued last: its stop drops what is
        still queued (a viewer missed the run's last messages now and then)."""
        if self.server is not None:
            if self.sent:
                threading.Event().wait(drain_s)
            server, self.server = self.server, None
            t = threading.Thread(target=server.stop, daemon=True)
            t.start()
            t.join(timeout_s)

    # -- per message (the writer) ------------------------------------------------------------------
    def due(self, tick: int) -> bool:
        """Whether tick ``tick``'s messages are served (the decimation)."""
        return tick % self.every == 0

    def publish(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Queue one encoded JSON message (the MCAP message's bytes) for the viewers; never waits."""
        ch = self.channels.get(topic)
        if ch is not None:
            ch.log(data, log_time=log_time_ns)
            self.sent += 1

    def position(self, tick: int, xy_mm: np.ndarray, measured: bool) -> None:
        """One tick's position in the trajectory's own coordinates, for the polar view."""
        if measured and self._n_points < len(self._points):
            self._points[self._n_points] = xy_mm[:2]
            self._n_points += 1

    def reset_trace(self) -> None:
        """Forget the positions so far (a replay that starts its log again)."""
        self._n_points = 0
        self._max_error = 0.0

    def tick_done(self, tick: int, log_time_ns: int) -> None:
        """After each tick: every 0.5 s of run time, the polar scene."""
        if tick % self.polar_every == 0 and self.trajectory is not None and self._n_points:
            self._polar.log(self.scene(log_time_ns), log_time=log_time_ns)

    # -- the polar scene -----------------------------------------------------------------------------
    def scene(self, time_ns: int):
        """The ``foxglove.SceneUpdate`` of the trace so far: for a circle, the nominal circle, the
        magnified contour error and the rings at +-(the error drawn at FILL * R); for any other path,
        the nominal path and the measured one, unmagnified."""
        from foxglove.messages import (
            Color,
            LinePrimitive,
            LinePrimitiveLineType,
            Point3,
            Pose,
            Quaternion,
            SceneEntity,
            SceneUpdate,
            TextPrimitive,
            Timestamp,
            Vector3,
        )
        pts = self._points[:self._n_points]
        circle = self.trajectory.circle
        grey, blue, faint = Color(r=0.5, g=0.5, b=0.5, a=1.0), Color(r=0.1, g=0.35, b=0.9, a=1.0), Color(r=0.6, g=0.6, b=0.6, a=0.5)

        def line(xy: np.ndarray, color, thickness=2.0) -> LinePrimitive:
            return LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=thickness, scale_invariant=True,
                                 points=[Point3(x=float(x), y=float(y), z=0.0) for x, y in xy], color=color)

        if circle is not None:
            c, R = np.asarray(circle.center, float), float(circle.radius)
            self._max_error = max(self._max_error, float(np.abs(polar_view.radial_errors_mm(pts, c, R)).max()))
            m = polar_view.magnification_for(self._max_error, R)
            ring = polar_view.FILL * R
            lines = [line(polar_view.circle_points(c, R), grey),
                     line(polar_view.circle_points(c, R + ring), faint, 1.0),
                     line(polar_view.circle_points(c, R - ring), faint, 1.0),
                     line(polar_view.thin(polar_view.polar_trace(pts, c, R, m)), blue)]
            text = (f"contour error x{m:g} (radial); rings: +-{ring / m * 1e3:.3g} um; "
                    f"largest so far {self._max_error * 1e3:.3g} um; R = {R:g} mm")
            at = c + np.array([0.0, -R * 1.4])
        else:
            ref = self.trajectory.ref_mm[:, :2]
            lines = [line(polar_view.thin(ref), grey), line(polar_view.thin(pts), blue)]
            text = "path (mm), measured over nominal; no magnification (not a circle)"
            lo = ref.min(axis=0)
            at = np.array([lo[0], lo[1] - 0.1 * max(1.0, float(np.ptp(ref[:, 1])))])
        stamp = Timestamp(sec=time_ns // 1_000_000_000, nsec=time_ns % 1_000_000_000)
        label = TextPrimitive(pose=Pose(position=Vector3(x=float(at[0]), y=float(at[1]), z=0.0),
                                        orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                              billboard=True, font_size=14.0, scale_invariant=True, color=grey, text=text)
        return SceneUpdate(entities=[SceneEntity(timestamp=stamp, frame_id=POLAR_FRAME, id="polar-contour-error",
                                                 lines=lines, texts=[label])])
