"""Replaying a recording: its frames onto a bus (like canplayer), and its controller offline.

``check`` re-runs the controller of a recorded run from the log's own metadata (machine, design,
case, trajectory; for an identification run its loop bandwidth) against the recorded feedback, tick by tick, and compares every D/A code and
voltage with what was recorded, bit for bit: the regression check after a change to the control
code. ``replay_to_bus`` re-emits recorded frames with their original relative timing.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import can
import numpy as np

from driver.card.realtime import wait_until
from driver.control.cases import Case
from driver.control.controller import Controller, FeedbackGap
from driver.control.identification import DEFAULT_LOOP_HZ, IdentificationController
from driver.control.kernels import G_AHEAD, G_CODE, G_FRESH, G_MEASURED, G_REFERENCE, G_VOLTS
from driver.control.scheduler import START_POSITION_EVENT
from driver.recording.frames import frame_message
from driver.recording.reader import LogContents
from driver.recording.runlog import RunLog
from driver.recording.schema import CAN_TOPIC
from machine.errors import MotionCardError

SPIN_S = 200e-6


@dataclass
class Divergence:
    """The first tick where a replay's recomputed D/A output differs from the recorded one."""
    tick: int
    axis: str
    recorded_code: int
    recomputed_code: int
    recorded_volts: float
    recomputed_volts: float

    def describe(self) -> str:
        """The divergence in one line."""
        return (f"first divergence at tick {self.tick}, axis {self.axis}: recorded D/A code {self.recorded_code} "
                f"({self.recorded_volts!r} V), recomputed {self.recomputed_code} ({self.recomputed_volts!r} V)")


@dataclass
class CheckResult:
    """The outcome of ``replay --check``: ticks compared and the first divergence, if any."""
    ticks: int
    divergence: Divergence | None

    @property
    def ok(self) -> bool:
        """No tick diverged."""
        return self.divergence is None


def _controller(log: RunLog, design: dict[str, Any] | None):
    """The controller the run used: the case's from the design, or an identification run's."""
    if log.run.get("kind") == "identify":
        return IdentificationController(log.machine, float(log.run.get("loop_hz", DEFAULT_LOOP_HZ)))
    doc = design if design is not None else log.design
    return Controller(log.machine, doc, Case.of_log(log.case, doc), FeedbackGap.of_run(log.run))


def check(log: RunLog, design: dict[str, Any] | None = None) -> CheckResult:
    """Recompute every tick's D/A output of ``log`` from its recorded inputs with the controller of its
    case (its own design document, or ``design``) and compare it with what was sent, bit for bit.
    """
    ctl = _controller(log, design)
    traj = log.trajectory
    axes = log.axes
    n = log.ticks
    if n == 0:
        return CheckResult(0, None)
    ref = traj.ref_mm.copy()
    if traj.params.get("absolute"):                                   # not shifted; started from where it stood
        start = [json.loads(e["message"]) for e in log.contents.decoded("/events") if e["name"] == START_POSITION_EVENT]
        if not start:
            raise MotionCardError(f"{log.path}: an absolute trajectory without its {START_POSITION_EVENT!r} event: "
                                  "the controller's start cannot be rebuilt")
        p0 = np.asarray(start[0], float)
    else:
        ref += np.array([a.reference_mm[0] for a in axes]) - ref[0]  # the run's start-position offset
        p0 = ref[0]                                                   # the scheduler makes ref[0] = p0
    ctl.reset(p0)
    ctl.prepare(ref)
    last = ref.shape[0] - 1
    preview = ctl.preview
    sig = ctl.sig
    measured = np.stack([np.asarray(rec.position_mm[:n], float) for rec in axes], axis=1)
    fresh = np.stack([np.asarray(rec.fresh[:n], bool) for rec in axes], axis=1).astype(float)
    codes = np.stack([np.asarray(rec.dac_code[:n]) for rec in axes], axis=1)
    volts = np.stack([np.asarray(rec.dac_v[:n], float) for rec in axes], axis=1)
    for k in range(n):                                                # the scheduler's tick, from the record
        k_ahead = k + preview if k + preview < last else last
        sig[:, G_REFERENCE] = ref[k]
        sig[:, G_AHEAD] = ref[k_ahead]
        sig[:, G_MEASURED] = measured[k]
        sig[:, G_FRESH] = fresh[k]
        ctl.step(k)
        for i, rec in enumerate(axes):
            code, v = int(sig[i, G_CODE]), float(sig[i, G_VOLTS])
            if code != codes[k, i] or v != volts[k, i]:
                return CheckResult(k + 1, Divergence(k, rec.name, int(codes[k, i]), code, float(volts[k, i]), v))
    return CheckResult(n, None)


def recorded_frames(contents: LogContents, directions: Iterable[str] = ("tx",)) -> list[tuple[int, can.Message]]:
    """(timestamp ns, message) of the recorded raw frames in the given directions, in time order."""
    wanted = set(directions)
    out = [(m["timestamp_ns"], frame_message(m, keep_channel=False))
           for m in contents.decoded(CAN_TOPIC) if m["direction"] in wanted]
    out.sort(key=lambda x: x[0])
    return out


@dataclass
class ReplayStats:
    """What a replay to the bus sent: frames, passes, send errors and its worst lateness."""
    sent: int = 0
    passes: int = 0
    errors: int = 0
    max_late_s: float = 0.0


def replay_to_bus(frames: list[tuple[int, can.Message]], bus: can.BusABC, rate: float = 1.0, loop: bool = False,
                  should_stop: Callable[[], bool] = lambda: False, clock: Callable[[], float] = time.perf_counter,
                  sleep: Callable[[float], None] = time.sleep) -> ReplayStats:
    """Send ``frames`` at their recorded relative times divided by ``rate``; again and again with ``loop``.

    Not python-can's ``MessageSync``, for three reasons: it has no rate, no injectable clock (tests run
    this on simulated time), and it sleeps right up to each due time without a final spin, so its
    frames leave late by the sleep's wake-up latency: 68-79 us median against 4-6 us here, 1000
    frames 1 ms apart, same run (``bench/benchmarks/replay_pacing.py``)."""
    stats = ReplayStats()
    if not frames:
        return stats
    t_first = frames[0][0]
    while True:
        start = clock() + 0.01
        for t_ns, msg in frames:
            if should_stop():
                return stats
            target = start + (t_ns - t_first) / 1e9 / rate
            wait_until(target, clock, sleep, SPIN_S)
            stats.max_late_s = max(stats.max_late_s, clock() - target)
            try:
                bus.send(msg)
                stats.sent += 1
            except (can.CanError, OSError):
                stats.errors += 1
        stats.passes += 1
        if not loop:
            return stats
