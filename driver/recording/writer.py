"""The writer process: drains the recorder's shared rings into an MCAP file.

Runs in the child forked by ``Recorder.start()``. Every ``POLL_S`` it turns what is new in the
rings into JSON messages on the channels of driver/recording/schema.py; every ``flush_interval_s`` it closes
the current chunk and flushes the file, so a file whose writer is killed is readable up to the last
flush. It finishes the file when asked (``C_STOP``), on SIGTERM, or when its parent dies.

With ``rec.live`` (a LiveSpec) it also serves the run live (driver/recording/live.py): the server
starts here, before the first drain, and reports its port or its failure in the control block;
each message goes to the file first and then, decimated, the same bytes to the viewers.
"""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
from mcap.writer import CompressionType, Writer

from driver.card.realtime import all_cpus
from driver.recording import layout
from driver.recording import schema as logschema
from driver.recording.frames import frame_fields

POLL_S = 0.02
WRITER_NICE = 10         # background, but never starved: see _set_priority
CHUNK_BYTES = 1 << 20
_dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=True).encode


def writer_main(rec, parent_pid: int) -> int:
    """The writer process's whole life: drain ``rec`` (the ``Recorder`` that forked it: its path, rings,
    control block, metadata and trajectory) into its MCAP file until asked to stop or ``parent_pid``
    dies. Returns the exit status (0: the file was finished)."""
    stop = {"term": False}
    signal.signal(signal.SIGINT, signal.SIG_IGN)          # Ctrl-C is the parent's to handle

    def _term(signum, frame):
        stop["term"] = True
    signal.signal(signal.SIGTERM, _term)
    try:
        os.sched_setaffinity(0, all_cpus())               # not pinned with the controller
    except OSError:
        pass
    _set_priority(WRITER_NICE)
    live = None
    try:
        live = _start_live(rec)
        with open(rec.path, "wb") as f:
            w = _Writer(rec, f, live)
            next_flush = time.monotonic() + rec.flush_interval_s
            while True:
                finishing = rec.control[layout.C_STOP] or stop["term"] or os.getppid() != parent_pid
                if finishing:
                    _set_priority(0)                      # nothing left to yield to: finish even on a busy host
                w.drain()
                if finishing:
                    w.drain()
                    break
                if time.monotonic() >= next_flush:
                    w.flush()
                    if live is not None:
                        live.demote_threads()
                    next_flush = time.monotonic() + rec.flush_interval_s
                time.sleep(POLL_S)
            w.finish()
        rec.control[layout.C_DONE] = 1
        return 0
    except Exception:                                     # report, never hang the parent
        rec.control[layout.C_ERROR] = 1
        import traceback
        traceback.print_exc()
        return 1
    finally:
        if live is not None:
            live.stop()


def _start_live(rec):
    """The live server of ``rec.live`` (None without one, or when it could not bind: then the
    control block says why, and the parent refuses the run before it starts)."""
    if rec.live is None:
        return None
    from driver.recording.live import LiveServer, LiveStartError
    server = LiveServer(rec.live, rec.axis_names, rec.period_s, rec.trajectory, name=rec.live_name,
                        avoid_cpus=rec.live_avoid_cpus)
    try:
        rec.control[layout.C_LIVE_PORT] = server.start()
    except LiveStartError as exc:
        rec.control[layout.C_LIVE_ERRNO] = exc.errno or 0
        rec.control[layout.C_LIVE] = layout.LIVE_FAILED
        return None
    if rec.live.wait_s > 0:
        server.wait_for_viewer(rec.live.wait_s)
    rec.control[layout.C_LIVE] = layout.LIVE_SERVING
    return server


def _set_priority(nice: int) -> None:
    """Normal (not real-time, not SCHED_IDLE) scheduling at ``nice``. SCHED_IDLE would starve the writer
    on a busy host until its rings overflow; a nice writer still yields to the control loop, which is
    real-time (SCHED_FIFO) when the run has the privilege and at nice 0 otherwise."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError:
        pass                                              # lowering nice needs CAP_SYS_NICE: stay as we are


class _Writer:
    def __init__(self, rec, stream, live=None):
        from machine.version import __version__
        self.rec = rec
        self.live = live
        self.mcap = Writer(stream, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        self.mcap.start(profile="", library=f"motioncard {__version__}")
        schema_ids = {name: self.mcap.register_schema(name, "jsonschema", logschema.schema_bytes(name))
                      for name in logschema.SCHEMAS}
        self.channels = {topic: self.mcap.register_channel(topic, "json", schema_ids[schema])
                         for topic, schema in logschema.topics(rec.axis_names).items()}
        for name, data in rec.metadata.items():
            self.mcap.add_metadata(name, data)
        self.seen_ticks = 0
        self.seen_frames = 0
        self.seen_events = 0
        self.messages = 0
        self.offset = None                                 # reference offset of the run (first tick)
        self.axis_topics = [self.channels[logschema.axis_topic(n)] for n in rec.axis_names]
        self.axis_topic_names = [logschema.axis_topic(n) for n in rec.axis_names]   # for the live view
        self.flushes = 0

    def _add(self, channel: int, log_ns: int, publish_ns: int, payload: dict, live_topic: str | None = None) -> None:
        """One message into the file; with ``live_topic``, the same bytes to the live view too."""
        data = _dumps(payload).encode()
        self.mcap.add_message(channel, log_time=log_ns, publish_time=publish_ns, data=data)
        self.messages += 1
        if live_topic is not None:
            self.live.publish(live_topic, data, log_ns)

    def drain(self) -> None:
        rec = self.rec
        ticks, self.seen_ticks, lost = rec.ticks.read_since(self.seen_ticks)
        rec.control[layout.C_LOST_TICKS] += lost
        if len(ticks):
            self._ticks(ticks)
        frames, self.seen_frames, lost_f = rec.frames.read_since(self.seen_frames)
        rec.control[layout.C_LOST_FRAMES] += lost_f
        for fr in frames:
            self._frame(fr)
        events, self.seen_events, lost_e = rec.events.read_since(self.seen_events)
        rec.control[layout.C_LOST_EVENTS] += lost_e
        for ev in events:
            self._event(ev)
        rec.control[layout.C_MESSAGES] = self.messages
        if self.live is not None:
            rec.control[layout.C_LIVE_SENT] = self.live.sent

    def _path_errors(self, ticks: np.ndarray):
        """The batch's contour errors (mm, NaN off the trajectory), whether each tick is measured, and
        the positions on the trajectory's frame (mm), in one vectorized search for the whole batch: a
        search per tick cost 0.1 ms, about 10 us per tick over a batch of 20 (the same values)."""
        traj = self.rec.trajectory
        n = len(ticks)
        contour, measured = np.full(n, np.nan), np.zeros(n, bool)
        if traj is None or len(self.rec.axis_names) < 2:
            return contour, measured, None
        k = ticks["tick"].astype(np.int64)
        on = k < traj.ticks
        if not on.any():
            return contour, measured, None
        axes = ticks["axes"]
        ref, pos = axes["ref"].astype(float), axes["pos"].astype(float)
        if self.offset is None:
            first = int(np.flatnonzero(on)[0])
            self.offset = ref[first] - traj.ref_mm[k[first]]
        framed = pos - self.offset
        contour[on] = traj.contour_error_mm(framed[on], k[on])
        measured[on] = traj.measured[k[on]]
        return contour, measured, framed

    def _ticks(self, ticks: np.ndarray) -> None:
        rec = self.rec
        epoch = rec.epoch_ns
        n_axes = len(rec.axis_names)
        traj = rec.trajectory
        live = self.live
        contours, measures, framed = self._path_errors(ticks)
        for row, t in enumerate(ticks):
            k = int(t["tick"])
            rows = t["axes"]
            planned, fb_ns = epoch(float(t["t_planned"])), epoch(float(t["t_feedback"]))
            due = live is not None and live.due(k)
            for i in range(n_axes):
                r = rows[i]
                self._add(self.axis_topics[i], fb_ns, planned, {
                    "tick": k, "sync": int(t["sync"]), "reference_mm": float(r["ref"]),
                    "shaped_reference_mm": float(r["shaped"]), "position_mm": float(r["pos"]),
                    "position_error_mm": float(r["perr"]), "tracking_error_mm": float(r["ref"] - r["pos"]),
                    "velocity_mm_s": float(r["vel"]), "controller_output_mm_s": float(r["u"]),
                    "disturbance_estimate_mm_s": float(r["dhat"]), "applied_command_mm_s": float(r["applied"]),
                    "friction_feedforward_mm_s": float(r["friction"]), "coupling_mm_s": float(r["coupling"]),
                    "dac_v": float(r["volts"]), "dac_code": int(r["code"]), "fresh": bool(r["fresh"]),
                    "status": int(r["status"])}, self.axis_topic_names[i] if due else None)
            t_sync, t_fb = float(t["t_sync"]), float(t["t_feedback"])
            self._add(self.channels[logschema.TIMING_TOPIC], fb_ns, planned, {
                "tick": k, "sync": int(t["sync"]), "planned_ns": planned, "actual_ns": epoch(t_sync),
                "lateness_us": (t_sync - float(t["t_planned"])) * 1e6, "feedback_ns": fb_ns,
                "rtt_us": (t_fb - t_sync) * 1e6, "compute_us": (float(t["t_commands"]) - t_fb) * 1e6,
                "handoff_us": float(t["handoff"]) * 1e6, "fresh_axes": int(t["fresh_axes"]),
                "feedback": layout.FEEDBACK_NAMES[int(t["feedback"])], "missed_slots": int(t["missed"])},
                logschema.TIMING_TOPIC if due else None)
            ref = np.array([float(r["ref"]) for r in rows])
            pos = np.array([float(r["pos"]) for r in rows])
            contour, measured = float(contours[row]), bool(measures[row])
            if live is not None and traj is not None and n_axes >= 2 and k < traj.ticks:
                live.position(k, framed[row], measured)
            self._add(self.channels[logschema.PATH_TOPIC], fb_ns, planned, {
                "tick": k, "contour_error_mm": contour, "tracking_error_mm": float(np.linalg.norm(ref - pos)),
                "measured": measured}, logschema.PATH_TOPIC if due else None)
            if live is not None:
                live.tick_done(k, fb_ns)
            rec.control[layout.C_MESSAGES] = self.messages     # progress, per tick: close() waits while it grows

    def _frame(self, fr) -> None:
        flags = int(fr["flags"])
        t_ns = int(fr["t_ns"])
        self._add(self.channels[logschema.CAN_TOPIC], t_ns, t_ns, frame_fields(
            t_ns, int(fr["id"]), extended=bool(flags & layout.F_EXTENDED), remote=bool(flags & layout.F_REMOTE),
            error=bool(flags & layout.F_ERROR), fd=bool(flags & layout.F_FD), brs=bool(flags & layout.F_BRS), esi=bool(flags & layout.F_ESI),
            dlc=int(fr["dlc"]), data=bytes(fr["data"])[:int(fr["len"])], tx=bool(flags & layout.F_TX),
            channel=self.rec.channel), logschema.CAN_TOPIC if self.live is not None else None)

    def _event(self, ev) -> None:
        t_ns = int(ev["t_ns"])
        self._add(self.channels[logschema.EVENTS_TOPIC], t_ns, t_ns, {
            "timestamp": {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000},
            "level": int(ev["level"]), "message": bytes(ev["message"]).rstrip(b"\0").decode(errors="replace"),
            "name": bytes(ev["name"]).rstrip(b"\0").decode(errors="replace"), "file": "", "line": 0},
            logschema.EVENTS_TOPIC if self.live is not None else None)

    def flush(self) -> None:
        self.mcap.flush()
        self.flushes += 1
        self.rec.control[layout.C_FLUSHES] = self.flushes

    def finish(self) -> None:
        self.mcap.finish()
