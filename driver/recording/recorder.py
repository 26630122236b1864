"""The recorder: the control loop's side of MCAP logging.

``Recorder.start()`` forks the writer process (driver/recording/writer.py) after building shared-memory
rings; from then on the control loop hands each tick over with a few ``struct.pack_into`` calls
(``tick``), raw frames with one (``frame``, the CanBackend's tap) and events with one (``event``).
Nothing here waits, locks, allocates buffers or does I/O. ``close()`` asks the writer to drain and
finish the file and waits for it. If this process dies, the writer notices, drains and finishes
the file; if both are killed, the periodic chunk flushes leave all but the last moments readable.
"""

from __future__ import annotations

import mmap
import operator
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable

import can
import numpy as np

from driver.card.motion_card import FeedbackStatus
from driver.control.kernels import (G_APPLIED, G_COUPLING, G_DISTURBANCE, G_ERROR, G_FRICTION, G_OUTPUT, G_POSITION,
                                    G_REFERENCE, G_SHAPED, G_VELOCITY, G_VOLTS)
from driver.control.log_level import LogLevel
from driver.control.tick_record import TickRecord
from driver.recording import layout
from driver.recording.layout import (
    F_BRS,
    F_ERROR,
    F_ESI,
    F_EXTENDED,
    F_FD,
    F_REMOTE,
    F_TX,
    N_AXIS_VALUES,
    N_TICK_VALUES,
)
from driver.recording.live_spec import LiveSpec, bind_error
from driver.recording.ring import ShmRing
from driver.recording.writer import writer_main
from machine.errors import MotionCardError

LIVE_START_TIMEOUT_S = 20.0        # the writer's live server binds in well under a second

# FeedbackStatus -> the ``feedback`` field of a tick record (layout.FEEDBACK_NAMES by index)
FEEDBACK_CODES = {FeedbackStatus.FRESH: 0, FeedbackStatus.PARTIAL: 1, FeedbackStatus.TIMEOUT: 2}
# the level a backend event is logged at (anything else: INFO)
BACKEND_EVENT_LEVELS = {"lost": LogLevel.ERROR, "emcy": LogLevel.ERROR, "boot_up": LogLevel.WARNING}

# the controller's signals in the order of the float fields of layout.AXIS_DTYPE (ref .. coupling)
_SIGNALS = operator.itemgetter(G_REFERENCE, G_SHAPED, G_POSITION, G_ERROR, G_VELOCITY, G_OUTPUT, G_DISTURBANCE,
                               G_APPLIED, G_VOLTS, G_FRICTION, G_COUPLING)
N_SIGNALS = 11



class Recorder:
    """The control loop's side of the MCAP log of one run (see the module docstring): ``start()`` forks
    the writer, ``attach_backend`` taps the backend's frames and events, ``tick``/``frame``/``event``
    hand data over without waiting, ``close()`` finishes the file and returns the writer's counters
    (messages, lost ticks, frames and events, flushes)."""

    def __init__(self, path: str | Path, axis_names: list[str], metadata: dict[str, dict[str, str]],
                 trajectory=None, clock: Callable[[], float] = time.perf_counter, channel: str = "",
                 tick_capacity: int = 1 << 16, frame_capacity: int = 1 << 19, flush_interval_s: float = 0.5,
                 live: LiveSpec | None = None, period_s: float = 1e-3, live_name: str = "motioncard",
                 live_avoid_cpus: frozenset[int] = frozenset()):
        self.path = Path(path)
        self.live = live
        self.period_s = period_s
        self.live_name = live_name
        self.live_avoid_cpus = frozenset(live_avoid_cpus)      # the live server's threads stay off these
        self.live_port: int | None = None
        self.axis_names = list(axis_names)
        self.metadata = metadata
        self.trajectory = trajectory
        self.clock = clock
        self.channel = channel
        self.flush_interval_s = flush_interval_s
        tick_struct, tick_dtype = layout.tick_layout(len(self.axis_names))
        self.ticks = ShmRing(tick_struct, tick_dtype, tick_capacity)
        self._values = [0] * (N_TICK_VALUES + N_AXIS_VALUES * len(self.axis_names))   # reused every tick
        self.frames = ShmRing(layout.FRAME, layout.FRAME_DTYPE, frame_capacity)
        self.events = ShmRing(layout.EVENT, layout.EVENT_DTYPE, 4096)
        self._control_mem = mmap.mmap(-1, 8 * layout.CONTROL_SLOTS, flags=mmap.MAP_SHARED | mmap.MAP_ANONYMOUS)
        self.control = np.frombuffer(self._control_mem, dtype=np.int64, count=layout.CONTROL_SLOTS)
        self.wall0_ns = time.time_ns()
        self.clock0 = clock()
        self.pid: int | None = None
        self._backend_events = None

    def epoch_ns(self, t: float) -> int:
        """Time ``t`` of the recorder's clock as ns since the epoch (the log's time base)."""
        return self.wall0_ns + int(round((t - self.clock0) * 1e9))

    # -- life cycle -------------------------------------------------------------------------------
    def start(self) -> None:
        """Fork the writer process (call before anything starts threads); with ``live``, wait until it
        serves (``live_port``) or raise MotionCardError with the reason it cannot."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "wb"):
            pass                                   # fail here, in the parent, if it cannot be created
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:                               # the writer
            code = 1
            try:
                code = writer_main(self, os.getppid())
            finally:
                os._exit(code)
        self.pid = pid
        if self.live is not None:
            self._wait_live()

    def _wait_live(self) -> None:
        deadline = time.monotonic() + LIVE_START_TIMEOUT_S + self.live.wait_s
        while self.control[layout.C_LIVE] == layout.LIVE_PENDING:
            done, _ = os.waitpid(self.pid, os.WNOHANG)
            if done or time.monotonic() > deadline:
                self.close()
                raise MotionCardError(bind_error(self.live, None))
            time.sleep(0.005)
        if self.control[layout.C_LIVE] == layout.LIVE_FAILED:
            code = int(self.control[layout.C_LIVE_ERRNO]) or None
            self.close()
            raise MotionCardError(bind_error(self.live, code))
        self.live_port = int(self.control[layout.C_LIVE_PORT])

    @property
    def live_url(self) -> str | None:
        """``ws://host:port`` of the live view once it serves (None without one)."""
        return None if self.live_port is None else self.live.url(self.live_port)

    def attach_backend(self, backend) -> None:
        """Record every frame the backend sends and receives, and forward its events."""
        backend.tap = self.frame
        self._backend_events = backend.events

    def close(self, timeout_s: float = 30.0) -> dict[str, int]:
        """Ask the writer to drain and finish the file; wait for it as long as it makes progress (it
        may be far behind a lockstep run on a slow machine), giving up only after ``timeout_s`` without
        a message written; return its counters."""
        if self.pid is None:
            return {}
        self._forward_backend_events()
        self.control[layout.C_STOP] = 1
        deadline = time.monotonic() + timeout_s
        written = int(self.control[layout.C_MESSAGES])
        status = None
        while time.monotonic() < deadline:
            done, status = os.waitpid(self.pid, os.WNOHANG)
            if done:
                break
            time.sleep(0.01)
            now = int(self.control[layout.C_MESSAGES])
            if now != written:                        # still draining: wait on
                written = now
                deadline = time.monotonic() + timeout_s
        else:
            os.kill(self.pid, 9)
            os.waitpid(self.pid, 0)
        self.pid = None
        return {"messages": int(self.control[layout.C_MESSAGES]), "lost_ticks": int(self.control[layout.C_LOST_TICKS]),
                "lost_frames": int(self.control[layout.C_LOST_FRAMES]), "lost_events": int(self.control[layout.C_LOST_EVENTS]),
                "flushes": int(self.control[layout.C_FLUSHES]), "finished": int(self.control[layout.C_DONE]),
                **({"live_sent": int(self.control[layout.C_LIVE_SENT])} if self.live is not None else {}),
                "writer_exit": -1 if status is None else os.waitstatus_to_exitcode(status)}

    # -- hand-off (the control loop) --------------------------------------------------------------
    def tick(self, record: TickRecord) -> None:
        """Hand one tick to the writer: one ``struct.pack_into`` into the tick ring (the scheduler's sink)."""
        fresh = record.fresh
        v = self._values
        v[0] = record.tick
        v[1] = record.sync
        v[2] = record.t_planned_s
        v[3] = record.t_sync_s
        v[4] = record.t_feedback_s
        v[5] = record.t_commands_s
        v[6] = record.handoff_s
        v[7] = sum(fresh)
        v[8] = FEEDBACK_CODES[record.feedback]
        v[9] = record.missed_slots
        codes, status = record.codes, record.status
        j = N_TICK_VALUES
        for i, a in enumerate(record.signals.tolist()):   # one list of every axis's signals (G_* columns)
            v[j:j + N_SIGNALS] = _SIGNALS(a)
            v[j + N_SIGNALS] = codes[i]
            v[j + N_SIGNALS + 1] = fresh[i]
            v[j + N_SIGNALS + 2] = status[i]
            j += N_AXIS_VALUES
        self.ticks.put(*v)
        if self._backend_events:
            self._forward_backend_events()

    def frame(self, msg: can.Message, tx: bool) -> None:
        """Hand one raw frame to the writer (the backend's tap); ``tx``: sent by this process."""
        if tx:                                    # our own frames: classic data frames, stamped now
            data = msg.data
            self.frames.put(self.wall0_ns + int((self.clock() - self.clock0) * 1e9), msg.arbitration_id, F_TX,
                            len(data), len(data), data)
            return
        flags = ((F_EXTENDED if msg.is_extended_id else 0) | (F_REMOTE if msg.is_remote_frame else 0)
                 | (F_ERROR if msg.is_error_frame else 0) | (F_FD if msg.is_fd else 0)
                 | (F_BRS if msg.bitrate_switch else 0) | (F_ESI if msg.error_state_indicator else 0))
        t_ns = int(msg.timestamp * 1e9) if msg.timestamp else self.epoch_ns(self.clock())
        data = bytes(msg.data)
        self.frames.put(t_ns, msg.arbitration_id, flags, msg.dlc, len(data), data)

    def event(self, level: LogLevel, name: str, message: str) -> None:
        """Hand one ``foxglove.Log`` line to the writer (name and message cut to their record fields)."""
        self.events.put(self.epoch_ns(self.clock()), level, name.encode()[:layout.EVENT_NAME_BYTES],
                        message.encode()[:layout.EVENT_MESSAGE_BYTES])

    def _forward_backend_events(self) -> None:
        q = self._backend_events
        while q:
            e = q.popleft()
            self.event(BACKEND_EVENT_LEVELS.get(e.kind, LogLevel.INFO), f"node{e.node_id}.{e.kind}", e.detail)


def software_versions() -> dict[str, str]:
    """The versions of motioncard, Python and the libraries that shape a log's numbers, for its
    metadata.
    """
    import platform

    import mcap
    import scipy

    from machine.version import __version__
    return {"motioncard": __version__, "python": platform.python_version(), "python-can": can.__version__,
            "mcap": getattr(mcap, "__version__", "unknown"), "numpy": np.__version__, "scipy": scipy.__version__}


def metadata_strings(values: dict[str, Any]) -> dict[str, str]:
    """``values`` as MCAP metadata: strings kept, anything else as its repr."""
    return {k: v if isinstance(v, str) else repr(v) for k, v in values.items()}
