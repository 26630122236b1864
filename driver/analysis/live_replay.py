"""A recorded run served live again (``motioncard replay --live``): the log's messages to Foxglove
viewers at their recorded pace, decimated as in the run (driver/recording/live.py), with the polar
contour-error scene rebuilt from the recorded positions and the log's own trajectory.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from driver.card.realtime import wait_until
from driver.recording import schema as logschema
from driver.recording.live_spec import LiveSpec
from driver.recording.reader import LogContents, LogMessage
from driver.recording.runlog import RunLog

SPIN_S = 200e-6


@dataclass
class LiveReplayStats:
    """What a live replay served: messages, passes over the log and its worst lateness."""
    served: int = 0            # messages queued for the viewers
    passes: int = 0
    max_late_s: float = 0.0    # the latest message behind its due time


def timeline(contents: LogContents, axis_names: list[str], can: bool) -> list[LogMessage]:
    """The messages a live view serves, in recorded order: by log time, and within one tick the
    axes before /timing and /path (the order the writer wrote them)."""
    ranked = [logschema.axis_topic(n) for n in axis_names] + [logschema.TIMING_TOPIC, logschema.PATH_TOPIC,
                                                              logschema.EVENTS_TOPIC] + ([logschema.CAN_TOPIC] if can else [])
    rows = [(m.log_time_ns, rank, i, m) for rank, topic in enumerate(ranked) for i, m in enumerate(contents.topic(topic))]
    rows.sort(key=lambda r: r[:3])
    return [r[3] for r in rows]


def replay_live(contents: LogContents, spec: LiveSpec, rate: float = 1.0, loop: bool = False,
                should_stop: Callable[[], bool] = lambda: False, on_serving: Callable[[str], None] = lambda url: None,
                clock: Callable[[], float] = time.perf_counter, sleep: Callable[[float], None] = time.sleep,
                server=None) -> LiveReplayStats:
    """Serve ``contents`` on ``spec`` at the recorded pace divided by ``rate`` (again and again with
    ``loop``); ``on_serving(url)`` once the server listens. ``server``: a started LiveServer to use
    (tests); by default one is started here and stopped at the end."""
    from driver.recording.live import LiveServer
    log = RunLog(contents)
    names = [a.name for a in log.machine.axes]
    try:
        traj = log.trajectory
    except Exception:                              # a log whose trajectory cannot be rebuilt: no polar view
        traj = None
    own = server is None
    if own:
        server = LiveServer(spec, names, log.machine.period_s, traj, name=f"motioncard replay {log.label}")
        on_serving(spec.url(server.start()))
        if spec.wait_s > 0:
            server.wait_for_viewer(spec.wait_s)
    stats = LiveReplayStats()
    messages = timeline(contents, names, spec.can)
    axis_topics = {logschema.axis_topic(n): i for i, n in enumerate(names)}
    decimated = {logschema.TIMING_TOPIC, logschema.PATH_TOPIC, *axis_topics}
    try:
        while messages:
            positions, offset = np.zeros(len(names)), None
            references = np.zeros(len(names))
            start, t_first = clock() + 0.01, messages[0].log_time_ns
            for m in messages:
                if should_stop():
                    return stats
                target = start + (m.log_time_ns - t_first) / 1e9 / rate
                wait_until(target, clock, sleep, SPIN_S)
                stats.max_late_s = max(stats.max_late_s, clock() - target)
                if m.topic in decimated:
                    d = json.loads(m.data)
                    k = int(d["tick"])
                    if m.topic in axis_topics:
                        positions[axis_topics[m.topic]] = d["position_mm"]
                        references[axis_topics[m.topic]] = d["reference_mm"]
                    elif m.topic == logschema.PATH_TOPIC and traj is not None and len(names) >= 2 and k < traj.ticks:
                        if offset is None:
                            offset = references - traj.ref_mm[k]
                        server.position(k, (positions - offset)[:2], bool(d["measured"]))
                        server.tick_done(k, m.log_time_ns)
                    if not server.due(k):
                        continue
                server.publish(m.topic, m.data, m.log_time_ns)
                stats.served += 1
            stats.passes += 1
            if not loop:
                break
            server.reset_trace()
    finally:
        if own:
            server.stop()
    return stats
