"""The 1 ms cyclic executive: SYNC, feedback, trajectory, feedforward, PID, DOB, D/A, log hand-off.

Two modes share all code (the timing contract, docs/architecture.md):

* ``REALTIME``: SYNC k goes out at t0 + k T on an absolute grid (sleep, then a short spin). A late
  tick is measured, counted and logged; it is never caught up in a burst: grid slots that have
  passed are skipped, and the plant, which steps on SYNC, simply sees a longer cycle.
* ``LOCKSTEP``: the next SYNC as soon as the cycle is done; deterministic and far faster than
  real time.

The loop stops at the end of the trajectory, on a following-error trip, or when a node is lost,
reboots or faults. ``should_stop()`` (Ctrl-C / SIGTERM), a limit switch or the E-stop input a node
reports (``CardBackend.tripped``) and the reference reaching a soft limit stop it in a controlled way: the rest of the path
is slowed down to rest within the axes' acceleration limits (``driver.motion.stopping``), the
controller following it, and then the outputs are disabled; a second request (``StopRequest.
IMMEDIATE``: a second Ctrl-C) disables at once. Every way out ends with zero outputs, disabled
drives and the nodes back in PRE-OPERATIONAL.
"""

from __future__ import annotations

import gc
import json
import time
from dataclasses import dataclass, field
from enum import Enum, IntEnum
from typing import Callable, Protocol

import numpy as np

from driver.card.motion_card import FeedbackStatus, MotionCard
from driver.card.realtime import wait_until
from driver.control.controller import Controller
from driver.control.kernels import G_AHEAD, G_CODE, G_FRESH, G_MEASURED, G_REFERENCE
from driver.control.log_level import LogLevel
from driver.control.tick_record import TickRecord
from driver.motion.soft_limits import soft_limit_violation
from driver.motion.stopping import StopPlan, controlled_stop
from driver.motion.trajectory import Trajectory
from driver.protocol.ids import EmcyCode, NmtState
from machine.errors import MotionCardError

LOCKSTEP_RTT_FACTOR = 50.0    # lockstep with expected losses waits up to this many average round trips ...
LOCKSTEP_MIN_WAIT_S = 0.005   # ... but at least this long
PRIMING_TRIES = 3
STOP_SETTLE_S = 0.1           # a controlled stop holds the final reference this long before disabling
STOP_WINDOW_TICKS = 8192      # the reference a stop is planned on: it covers ramps up to 16 s
NEAR_STALL_FRACTION = 0.3    # a SYNC gap within 30 % below the nodes' timeout may have tripped them (a stall)
START_POSITION_EVENT = "start.position"   # /events: where the axes stood (mm, JSON list) when an absolute trajectory began
ABSOLUTE_START_TOLERANCE_MM = 0.01   # an absolute trajectory (a jog --to) starts where it was planned from


class Mode(Enum):
    """How SYNCs are paced: on the absolute real-time grid, or as soon as a cycle is done."""

    REALTIME = "realtime"
    LOCKSTEP = "lockstep"

    @classmethod
    def parse(cls, text: str) -> "Mode":
        """The mode named ``text`` (any letter case); refused naming the modes."""
        try:
            return cls(text.lower())
        except ValueError:
            raise MotionCardError(f"mode {text!r}: must be 'realtime' or 'lockstep'") from None


class StopRequest(IntEnum):
    """What ``should_stop()`` asks for (False / True are NONE / CONTROLLED)."""

    NONE = 0
    CONTROLLED = 1                         # slow down along the path to rest, then disable
    IMMEDIATE = 2                          # disable at once (a second Ctrl-C)


class RunStatus(Enum):
    """How a run ended: completed, or the stop or fault that ended it (its value is what logs and
    --json say; the CLI's exit code follows from it)."""

    COMPLETED = "completed"
    INTERRUPTED = "interrupted"            # Ctrl-C / SIGTERM
    SOFT_LIMIT = "soft_limit"              # the reference reached a soft limit (clamped): controlled stop
    LIMIT = "limit"                        # a node reported a limit switch: controlled stop
    ESTOP = "estop"                        # a node reported the E-stop input: controlled stop
    REFUSED = "refused"                    # the trajectory leaves the soft limits: nothing moved
    FOLLOWING_ERROR = "following_error"
    NODE_LOST = "node_lost"
    NODE_REBOOTED = "node_rebooted"
    NODE_FAULT = "node_fault"                # a drive tripped (EMCY): it refuses commands until a reset
    START_FAILED = "start_failed"
    HOMING_FAILED = "homing_failed"          # a homing phase found nothing, or the drive reported a homing error

    @property
    def ok(self) -> bool:
        """The run completed (every other status is a stop or a fault)."""
        return self is RunStatus.COMPLETED


class Watch(Protocol):
    """What a run with a ``watch`` (homing, ``driver.control.homing``) does beyond its reference.
    ``soft_limits`` / ``following_error``: whether the run checks them (a homing search does not know
    machine coordinates yet; a drive homing itself leaves the driver's reference behind)."""

    soft_limits: bool
    following_error: bool

    def check(self, k: int) -> tuple[RunStatus, str, dict, bool] | None:
        """Once per tick, after the commands: None, or (status, message, detail, controlled): with
        ``controlled`` a controlled stop, after which ``next_reference`` may go on; else the run ends
        now with ``status`` (the axes at rest)."""

    def next_reference(self, rest_mm: list[float], start_tick: int):
        """After a controlled stop the watch asked for, at rest at ``rest_mm`` (every axis, machine
        mm) from tick ``start_tick`` on: the reference to follow next, an array (ticks, axes) of
        positions (mm), or None to let the run end there."""


class TickSink(Protocol):
    """Where the scheduler hands each tick's data (the recorder). Neither method may block."""

    def tick(self, record: TickRecord) -> None:
        """After every tick: ``record`` is reused, so copy what you keep."""

    def event(self, level: LogLevel, name: str, message: str) -> None:
        """Something a log should carry (start, stop, faults), at a Foxglove log level."""


@dataclass
class SchedulerConfig:
    """Pacing and waiting of the scheduler (the defaults are those of ``motioncard run``).

    Attributes
    ----------
    mode : Mode
        Realtime (the 1 ms grid on the wall clock) or lockstep (each tick waits for its feedback).
    lockstep_timeout_s : float
        Bounded wait for feedback in lockstep.
    lockstep_expect_losses : bool
        Lockstep where frames are lost on purpose (fault injection): wait only LOCKSTEP_RTT_FACTOR
        round trips (at least LOCKSTEP_MIN_WAIT_S), so a lost frame costs little; a host stall
        longer than that then makes a tick stale. Off: the full timeout, and runs are bit-identical
        whatever the host does.
    feedback_fraction : float
        Realtime: wait for feedback until planned + this x T.
    spin_s : float
        Realtime: busy-wait the last part before the deadline.
    start_timeout_s : float
        How long to wait for the nodes at start, in s.
    disable_gc : bool
        Run the loop with the garbage collector off.
    enable_drives : bool
        A dry run: the controller runs and its commands go out, but no command enables a drive
        (nothing moves; no following error is checked: the axes stay where they are)
    """

    mode: Mode = Mode.LOCKSTEP
    lockstep_timeout_s: float = 1.0
    lockstep_expect_losses: bool = False
    feedback_fraction: float = 0.7
    spin_s: float = 150e-6
    start_timeout_s: float = 5.0
    disable_gc: bool = True
    enable_drives: bool = True


@dataclass
class RunResult:
    """What a run did, tick by tick (arrays over the ticks run) and as a whole.

    Attributes
    ----------
    status : RunStatus
        How the run ended.
    message : str
        The ending in words.
    ticks : int
        Ticks run.
    positions_mm : np.ndarray
        (ticks, axes)
    fresh : np.ndarray
        (ticks,) all axes fresh.
    lateness_s : np.ndarray
        (ticks,) actual - planned SYNC time (0 in lockstep)
    compute_s : np.ndarray
        (ticks,) feedback received -> commands sent.
    rtt_s : np.ndarray
        (ticks,) SYNC sent -> all feedback (nan when stale)
    handoff_s : np.ndarray
        (ticks,) time spent handing the tick to the logger.
    command_delay_s : np.ndarray
        (ticks,) planned SYNC time -> last command sent.
    missed_slots : int
        Realtime grid slots skipped because a tick ran late.
    loop_s : float
        Wall time of the loop (start and shutdown excluded)
    host_stall_s : float
        A drive fault preceded by a SYNC gap longer than the nodes' SYNC timeout: that gap (the
        controller was held up), else 0.
    stall_kind : str
        host_stall_s's kind: "sync_gap" or "near_sync_gap" (Scheduler._stall_before)
    stopped_by : dict
        A controlled or immediate stop: reason, tick, axis, input, position_mm, ramp_s,
        peak_accel_mm_s2.
    """

    status: RunStatus
    message: str
    ticks: int
    positions_mm: np.ndarray
    fresh: np.ndarray
    lateness_s: np.ndarray
    compute_s: np.ndarray
    rtt_s: np.ndarray
    handoff_s: np.ndarray
    command_delay_s: np.ndarray
    missed_slots: int
    loop_s: float = 0.0
    host_stall_s: float = 0.0
    stall_kind: str = ""
    stopped_by: dict = field(default_factory=dict)


class Scheduler:
    """The cyclic executive of one run: a ``MotionCard``, a ``Controller`` for one case and a
    ``Trajectory``, in ``config.mode`` (realtime or lockstep); ``sink`` (the recorder) gets every tick's
    ``TickRecord`` and every event. ``clock`` and ``sleep`` are injected, so tests run it on simulated time."""

    def __init__(self, card: MotionCard, controller: Controller, trajectory: Trajectory,
                 config: SchedulerConfig | None = None, sink: TickSink | None = None,
                 clock: Callable[[], float] = time.perf_counter, sleep: Callable[[float], None] = time.sleep,
                 watch: Watch | None = None):
        """Parameters
        ----------
        card : MotionCard
            The card, started and prepared by the caller.
        controller : Controller
            The case's controller for the card's machine.
        trajectory : Trajectory
            The reference to follow, one sample per tick.
        config : SchedulerConfig, optional
            Pacing and waiting; None: ``motioncard run``'s defaults.
        sink : TickSink, optional
            Gets every tick and event (the recorder); None: nothing is recorded.
        clock, sleep : callable
            The clock (s) and sleep the loop paces itself by.
        watch : Watch, optional
            What a homing run watches beyond its reference (``driver.control.homing``).
        """
        self.card = card
        self.watch = watch
        self.controller = controller
        self.trajectory = trajectory
        self.config = config or SchedulerConfig()
        self.sink = sink
        self.clock = clock
        self.sleep = sleep
        n_ticks, n_axes = trajectory.ref_mm.shape
        if n_axes != len(card.axis_names):
            raise MotionCardError(f"trajectory has {n_axes} axes, the card {len(card.axis_names)}")
        self.period_s = card.machine.period_s
        self.ref = trajectory.ref_mm                  # replaced by the shifted copy at start (_start)
        # the loop's reference, as Python floats (no numpy scalars per tick), built now: between the
        # priming cycle and the first tick there is no time for it (for a long trajectory it takes
        # longer than the nodes' SYNC timeout). The start offset is added per tick.
        self._ref_lists = [trajectory.ref_mm[:, i].tolist() for i in range(n_axes)]
        self._ref_shift = [0.0] * n_axes
        self._source_ticks = list(range(n_ticks))   # per tick, the tick of the trajectory (its path frame)
        axes_spec = card.machine.axes
        soft = watch is None or watch.soft_limits
        self.soft_min = [a.limits.min_mm if soft else -np.inf for a in axes_spec]
        self.soft_max = [a.limits.max_mm if soft else np.inf for a in axes_spec]
        self.stopped_by: dict = {}                    # what a controlled or immediate stop was, for the result
        checked = (watch is None or watch.following_error) and self.config.enable_drives
        self.limits = [a.limits.following_error_mm if checked else np.inf for a in card.machine.axes]
        # per-tick records, as preallocated Python lists (cheap to fill in the loop; arrays in the result)
        self._pos_rec = [[0.0] * n_ticks for _ in range(n_axes)]
        self._fresh_rec = [False] * n_ticks
        self._late_rec = [0.0] * n_ticks
        self._compute_rec = [0.0] * n_ticks
        self._rtt_rec = [float("nan")] * n_ticks
        self._handoff_rec = [0.0] * n_ticks
        self._delay_rec = [0.0] * n_ticks
        self.missed_slots = 0
        self.record = TickRecord(card, controller)    # what the sink gets after every tick
        self.t0 = 0.0
        self.loop_s = 0.0
        self.host_stall_s = 0.0
        self.stall_kind = ""
        self._stopped_at = 0

    # -- start / stop ------------------------------------------------------------------------------
    def _emit(self, level: LogLevel, name: str, message: str) -> None:
        if self.sink is not None:
            self.sink.event(level, name, message)

    def _bring_up(self) -> str | None:
        """NMT start (repeated, in case a frame is lost) until every node is OPERATIONAL; a priming
        cycle that reads every axis. Returns a problem, or None."""
        card = self.card
        card.service(0.05)
        if not card.bring_up(self.config.start_timeout_s):
            missing = [n.node_id for n in card.backend.nodes if n.state is not NmtState.OPERATIONAL]
            return f"node(s) {missing} did not become OPERATIONAL within {self.config.start_timeout_s:g} s"
        card.rehome()
        for _ in range(PRIMING_TRIES):                # read where the axes are, command nothing
            card.sync()
            status = card.read_feedback(max(self.config.lockstep_timeout_s, self.period_s))
            for i in range(len(card.axis_names)):
                card.write_code(i, 0)
            if status is FeedbackStatus.FRESH:
                return None
        return f"no feedback from node(s) {[n for n, f in zip(card.backend.node_ids, card.fresh) if not f]}"

    def _start(self) -> tuple[RunStatus, str] | None:
        problem = self._bring_up()
        if problem:
            return RunStatus.START_FAILED, problem
        p0 = np.array(self.card.position_mm)
        active = self._active_stop_inputs()
        if active:                                    # nothing moves onto a tripped switch or with the E-stop pressed
            return RunStatus.REFUSED, active
        if self.trajectory.params.get("absolute"):     # planned in machine coordinates from where the axes stood
            off = p0 - self.trajectory.ref_mm[0]
            worst = int(np.argmax(np.abs(off)))
            if abs(off[worst]) > ABSOLUTE_START_TOLERANCE_MM:
                return RunStatus.REFUSED, (f"axis {self.card.axis_names[worst]} stands at {p0[worst]:.4f} mm, the move "
                                           f"was planned from {self.trajectory.ref_mm[0, worst]:.4f} mm (it moved "
                                           "since): plan it again; nothing moved")
        outside = soft_limit_violation(self.trajectory, p0, self.card.machine.axes) if self.soft_min[0] > -np.inf or \
            self.soft_max[0] < np.inf else ""
        if outside:                                   # checked before any command moves an axis
            return RunStatus.REFUSED, outside
        # the trajectory starts where the axes are (an absolute one is where it was planned, within
        # ABSOLUTE_START_TOLERANCE_MM: it is not shifted)
        shift = np.zeros_like(p0) if self.trajectory.params.get("absolute") else p0 - self.trajectory.ref_mm[0]
        if self.trajectory.params.get("absolute"):    # the controller starts from p0, not ref[0]: a replay needs it
            self._emit(LogLevel.INFO, START_POSITION_EVENT, json.dumps([float(v) for v in p0]))
        self.ref = self.trajectory.ref_mm + shift
        self._ref_shift = shift.tolist()
        self.controller.reset(p0)
        self.controller.prepare(self.ref)
        if self.config.enable_drives:
            self.card.enable()
        else:
            self._emit(LogLevel.WARNING, "dry_run", "dry run: the drives stay disabled, nothing moves")
        return None

    def _active_stop_inputs(self) -> str:
        """What stop inputs are active before the start (a sentence with what to do), or ''. A move of
        an axis that only leaves its active limit switch (a jog off it) is allowed."""
        backend = self.card.backend
        backend.tripped = []
        ref = self.trajectory.ref_mm
        parts = []
        for i, names in enumerate(backend.active_inputs):
            d = ref[:, i] - ref[0, i]
            leaves = {"negative_limit": d.min() >= 0.0 and d.max() > 0.0,
                      "positive_limit": d.max() <= 0.0 and d.min() < 0.0}
            for name in sorted(names):
                if leaves.get(name):
                    continue                          # this move takes the axis off the switch
                if name == "estop":
                    parts.append(f"the E-stop is pressed (node {backend.node_ids[i]}): release it")
                else:
                    away = {"negative_limit": "positive", "positive_limit": "negative"}.get(name, "other")
                    parts.append(f"axis {self.card.axis_names[i]} is on its {name.replace('_', ' ')} switch "
                                 f"at {self.card.position_mm[i]:.3f} mm: jog it off in the {away} direction")
        return "; ".join(dict.fromkeys(parts)) + ("; nothing moved" if parts else "")

    def resume(self, should_stop: Callable[[], bool] = lambda: False) -> RunResult:
        """After NODE_REBOOTED: start the nodes again, re-home every rebooted axis at the position it
        had when it went away (its encoder restarted at zero), and go on with the trajectory from the
        tick where the run stopped; ``should_stop()`` as for ``run``."""
        card = self.card
        k0 = self._stopped_at
        rebooted = [i for i, n in enumerate(card.backend.nodes[:len(card.axis_names)]) if n.rebooted]
        last = [self._pos_rec[i][k0 - 1] if k0 > 0 else self.ref[0, i] for i in range(len(card.axis_names))]
        self._emit(LogLevel.WARNING, "resume", f"re-homing node(s) {[card.backend.node_ids[i] for i in rebooted]} and resuming at tick {k0}")
        problem = self._bring_up()
        if problem:
            self._emit(LogLevel.ERROR, "resume", problem)
            card.stop()
            return self._result(RunStatus.START_FAILED, problem, k0)
        for i in rebooted:
            card.set_home(i, card.position_mm[i] - card.offset_mm[i], last[i])
        card.enable()
        return self._run_loop(should_stop, k0)

    def _shutdown(self) -> None:
        card = self.card
        card.disable()
        for _ in range(2):                            # zero, disabled commands for two cycles
            card.sync()
            card.read_feedback(min(self.config.lockstep_timeout_s, 0.05))
            for i in range(len(card.axis_names)):
                card.write_code(i, 0)
        card.stop()

    # -- the loop ----------------------------------------------------------------------------------
    def run(self, should_stop: Callable[[], bool] = lambda: False) -> RunResult:
        """Bring the nodes up, run the whole trajectory from where the axes stand, shut down; return what
        happened. ``should_stop`` is polled once per tick (Ctrl-C). Every way out leaves zero outputs,
        disabled drives and the nodes in PRE-OPERATIONAL; expected faults are a ``RunStatus``, not raised."""
        if self.config.disable_gc:
            gc.collect()                              # now, not once the nodes hold a command
        if should_stop():                             # a signal while the run was being set up
            self._emit(LogLevel.WARNING, "start", "stopped by signal before the start: nothing moved")
            self.card.stop()
            return self._result(RunStatus.INTERRUPTED, "stopped by signal before the start: nothing moved", 0)
        problem = self._start()
        if problem:
            status, message = problem
            self._emit(LogLevel.ERROR, "refused" if status is RunStatus.REFUSED else "start", message)
            self.card.stop()
            return self._result(status, message, 0)
        return self._run_loop(should_stop, 0)

    def refuse(self, message: str) -> RunResult:
        """Refuse the run before anything moves (an axis not homed on a machine that requires it): the
        ``refused`` event with ``message``, the nodes left in PRE-OPERATIONAL."""
        self._emit(LogLevel.ERROR, "refused", message)
        self.card.stop()
        return self._result(RunStatus.REFUSED, message, 0)

    def _run_loop(self, should_stop: Callable[[], bool], k0: int) -> RunResult:
        gc_was = gc.isenabled()
        if self.config.disable_gc:
            gc.disable()
        t_loop = self.clock()
        clamped0 = self.controller.clamped
        try:
            status, message, k = self._loop(should_stop, k0)
        finally:
            self.loop_s += self.clock() - t_loop
            for dac, now, before in zip(self.card.dacs, self.controller.clamped, clamped0):
                dac.clamped += now - before               # the tick kernel's D/A clamps, counted on the card
            if gc_was:
                gc.enable()
        self._emit(LogLevel.INFO if status.ok else LogLevel.ERROR, "run", f"{status.value}: {message}")
        self._stopped_at = k
        self._shutdown()                              # zero and disabled; resume() starts them again
        return self._result(status, message, k)

    def _loop(self, should_stop, k0: int = 0) -> tuple[RunStatus, str, int]:
        card, ctl = self.card, self.controller
        backend = card.backend
        n_axes = len(ctl.axes)
        sig, step = ctl.sig, ctl.step
        rows = [sig[i] for i in range(n_axes)]       # views, made once: the loop writes each axis's inputs
        ref, shift, source = self._ref_lists, self._ref_shift, self._source_ticks
        n_ticks = len(ref[0]) if ref else self.ref.shape[0]
        preview = ctl.preview
        last = n_ticks - 1
        T = self.period_s
        realtime = self.config.mode is Mode.REALTIME
        fb_window = self.config.feedback_fraction * T
        lockstep_timeout = self.config.lockstep_timeout_s
        expect_losses = self.config.lockstep_expect_losses
        clock, sleep, spin_s = self.clock, self.sleep, self.config.spin_s
        positions, fresh, limits, write_code = card.position_mm, card.fresh, self.limits, card.write_code
        low, high = self.soft_min, self.soft_max
        pos_rec, fresh_rec, late_rec = self._pos_rec, self._fresh_rec, self._late_rec
        compute_rec, rtt_rec, handoff_rec, delay_rec = self._compute_rec, self._rtt_rec, self._handoff_rec, self._delay_rec
        sink, record = self.sink, self.record
        watch = self.watch
        axis_range = range(n_axes)
        FRESH = FeedbackStatus.FRESH
        self.t0 = clock() + (2 * T if realtime else 0.0)
        rtt_avg = lockstep_timeout / LOCKSTEP_RTT_FACTOR         # until measured: the full timeout
        slot = 0
        stopping: tuple[RunStatus, str] | None = None            # a controlled stop under way: how it ends
        begin: tuple[RunStatus, str, dict] | None = None         # ... asked for during this tick
        k = k0
        while k < n_ticks:
            request = should_stop()
            if request:
                if request >= StopRequest.IMMEDIATE:
                    return self._disable_now(k, "stopped by a second signal: disabled at once")
                if stopping is None:
                    begin = (RunStatus.INTERRUPTED, "stopped by signal", {"reason": "signal"})
            if begin is not None:
                stopping = self._begin_stop(k, *begin)
                begin = None
                if watch is not None and stopping[0] is RunStatus.COMPLETED and self._watch_next():
                    stopping = None                   # the watch goes on after its stop (a homing phase)
                ref, source = self._ref_lists, self._source_ticks
                n_ticks = len(ref[0])
                last = n_ticks - 1
            if realtime:
                planned = self.t0 + slot * T
                actual = wait_until(planned, clock, sleep, spin_s)
                late = actual - planned
                if late >= T:                         # whole slots passed: skip them, never burst
                    skipped = int(late // T)
                    self.missed_slots += skipped
                    slot += skipped
                deadline = planned + fb_window
                slot += 1
            else:
                planned = actual = clock()
                late = 0.0
                deadline = actual + (self._lossy_wait_s(rtt_avg) if expect_losses else lockstep_timeout)
            record.t_planned_s = planned
            t_sync = clock()                          # the SYNC leaves now
            card.sync()
            left = deadline - clock()
            fstatus = card.read_feedback(left if left > 0.0 else 0.0)
            t_fb = clock()
            k_ahead = k + preview if k + preview < last else last
            tripped = -1
            for i in axis_range:
                p = positions[i]
                r_i = ref[i]
                s_i = shift[i]
                r = r_i[k] + s_i
                r_ahead = r_i[k_ahead] + s_i
                if r_ahead < low[i] or r_ahead > high[i]:   # the newest reference: r had it preview ticks ago
                    r, r_ahead = self._guard(i, r, r_ahead)              # clamp; a controlled stop follows
                    if stopping is None and begin is None:
                        begin = self._soft_limit_stop(i, k, r_ahead)
                row = rows[i]
                row[G_REFERENCE] = r
                row[G_AHEAD] = r_ahead
                row[G_MEASURED] = p
                row[G_FRESH] = fresh[i]
                if abs(r - p) > limits[i]:
                    tripped = i
                pos_rec[i][k] = p
            step(source[k])                           # every axis's laws and D/A: one compiled call
            for i in axis_range:
                write_code(i, int(sig[i, G_CODE]))
            t_cmd = clock()
            fresh_all = fstatus is FRESH
            fresh_rec[k] = fresh_all
            late_rec[k] = late
            compute_rec[k] = t_cmd - t_fb
            delay_rec[k] = t_cmd - planned
            if fresh_all:
                rtt = t_fb - t_sync
                rtt_rec[k] = rtt
                rtt_avg += 0.05 * (rtt - rtt_avg)
            if sink is not None:
                record.tick = k
                record.sync = card.cycle
                record.t_sync_s, record.t_feedback_s, record.t_commands_s = t_sync, t_fb, t_cmd
                record.feedback = fstatus
                record.missed_slots = self.missed_slots
                t_h = clock()
                sink.tick(record)
                h = clock() - t_h
                handoff_rec[k] = h
                record.handoff_s = h
            if backend.alarm:                         # set by the backend on a loss, a fault, a stop input or a boot-up
                stop = self._alarm(k)
                if stop is not None:
                    return stop
                if backend.tripped:
                    trip = self._input_stop(k)
                    if stopping is None and begin is None:
                        begin = trip
            if watch is not None and stopping is None and begin is None:
                action = watch.check(k)
                if action is not None:
                    if not action[3]:
                        self._emit(LogLevel.INFO if action[0].ok else LogLevel.ERROR, "homing", action[1])
                        return action[0], action[1], k + 1
                    begin = action[:3]
            if tripped >= 0:
                return self._trip(tripped, k)
            k += 1
        if stopping is not None:
            return stopping[0], stopping[1], k
        return RunStatus.COMPLETED, f"{n_ticks} ticks", n_ticks

    def _watch_next(self) -> bool:
        """After the controlled stop its watch asked for: append what the watch follows with (True), or
        nothing (False: the run ends at rest)."""
        n = len(self._ref_lists[0])
        rest = [lst[-1] + s for lst, s in zip(self._ref_lists, self._ref_shift)]
        more = self.watch.next_reference(rest, n)
        self.stopped_by = {}
        if more is None:
            return False
        rows = np.asarray(more, float) - np.array(self._ref_shift)
        for i, lst in enumerate(self._ref_lists):
            lst.extend(rows[:, i].tolist())
        last_source = self._source_ticks[-1]
        self._source_ticks.extend([last_source] * rows.shape[0])
        self._grow_records()
        return True

    def _grow_records(self) -> None:
        """The per-tick records as long as the reference (after a stop or a watch changed it)."""
        grow = len(self._ref_lists[0]) - len(self._fresh_rec)
        if grow > 0:
            for rec in self._pos_rec:
                rec.extend([0.0] * grow)
            for rec, fill in ((self._fresh_rec, False), (self._late_rec, 0.0), (self._compute_rec, 0.0),
                              (self._rtt_rec, float("nan")), (self._handoff_rec, 0.0), (self._delay_rec, 0.0)):
                rec.extend([fill] * grow)

    def _begin_stop(self, k: int, status: RunStatus, message: str, detail: dict) -> tuple[RunStatus, str]:
        """A controlled stop asked for at tick ``k``: from the first tick whose reference the feedforward
        has not yet seen (k + preview + 1), the rest of the reference is replaced by ``controlled_stop``'s,
        clamped to the soft limits; the records grow to hold it. Returns (status, message) for the end.
        It runs inside a tick: it works on a window of the reference and edits the lists in place (a
        copy of a long run's reference would make this tick late)."""
        T = self.period_s
        n = len(self._ref_lists[0])
        k_s = min(k + self.controller.preview + 1, n - 1)
        first = max(k_s - 1, 0)
        shift = np.array(self._ref_shift)
        lists = self._ref_lists
        window = np.array([lst[first:k_s + STOP_WINDOW_TICKS] for lst in lists]).T + shift   # shifted, as followed
        accel = [a.limits.max_acceleration_mm_s2 for a in self.card.machine.axes]
        plan: StopPlan = controlled_stop(window, k_s - first, T, accel, hold_ticks=int(round(STOP_SETTLE_S / T)))
        # from tick k on, nothing beyond a soft limit: the ticks up to k_s too (their reference is still
        # the original's, and the feedforward saw tick k's newest one clamped)
        kept = np.array([lst[k:k_s] for lst in lists]).T.reshape(-1, len(lists)) + shift
        tail = np.clip(np.vstack([kept, plan.ref_mm]), self.soft_min, self.soft_max) - shift
        for i, lst in enumerate(self._ref_lists):
            del lst[k:]
            lst.extend(tail[:, i].tolist())
        sources = self._source_ticks
        del sources[k_s:]
        sources.extend(first + j for j in plan.source_ticks)
        self._grow_records()
        end_s = (len(sources) - k) * T
        self.stopped_by = dict(detail, status=status.value, tick=k, ramp_s=plan.ramp_s,
                               peak_accel_mm_s2=[float(a) for a in plan.peak_accel_mm_s2])
        text = (f"{message}: controlled stop from tick {k}, ramp {plan.ramp_s * 1e3:.0f} ms from tick {k_s} "
                f"(peak acceleration {', '.join(f'{a:.0f}' for a in plan.peak_accel_mm_s2)} mm/s^2), "
                f"disabled {end_s:.3f} s after the request")
        if status is RunStatus.COMPLETED:             # a watch's stop (a homing phase's event): not a fault
            self._emit(LogLevel.INFO, "homing", message)
        else:
            self._emit(LogLevel.WARNING, "stop", text)
        return status, text

    def _input_stop(self, k: int) -> tuple[RunStatus, str, dict]:
        """The stop inputs the backend reported (``tripped``, taken): each is an event; the first gives
        how the run ends (``limit`` or ``estop``) and the detail for the result."""
        card = self.card
        trips, card.backend.tripped = card.backend.tripped, []
        stops = []
        for trip in trips:
            name = card.axis_names[trip.axis]
            position = float(card.position_mm[trip.axis])
            estop = trip.name == "estop"
            reason = "estop" if estop else "limit"
            what = "E-stop" if estop else trip.name.replace("_", " ") + " switch"
            message = f"{what} on axis {name} at {position:.3f} mm (tick {k})"
            self._emit(LogLevel.ERROR, reason, message)
            stops.append((RunStatus.ESTOP if estop else RunStatus.LIMIT, message,
                          {"reason": reason, "axis": name, "input": trip.name, "position_mm": position}))
        return stops[0]

    def _guard(self, axis: int, r: float, r_ahead: float) -> tuple[float, float]:
        """The last line of defence: a reference beyond axis ``axis``'s soft limits is clamped to them."""
        lo, hi = self.soft_min[axis], self.soft_max[axis]
        return min(max(r, lo), hi), min(max(r_ahead, lo), hi)

    def _soft_limit_stop(self, axis: int, k: int, r: float) -> tuple[RunStatus, str, dict]:
        name = self.card.axis_names[axis]
        side = "min_mm" if r <= self.soft_min[axis] else "max_mm"
        limit = self.soft_min[axis] if side == "min_mm" else self.soft_max[axis]
        message = f"soft limit: axis {name}'s reference reached limits.{side} = {limit:g} mm at tick {k} (clamped)"
        self._emit(LogLevel.ERROR, "soft_limit", message)
        return RunStatus.SOFT_LIMIT, message, {"reason": "soft_limit", "axis": name, "input": side,
                                               "position_mm": float(self.card.position_mm[axis])}

    def _disable_now(self, k: int, message: str) -> tuple[RunStatus, str, int]:
        """Outputs to zero and disabled at once (a second stop request)."""
        self._outputs_off()
        self.stopped_by = {"reason": "signal", "status": RunStatus.INTERRUPTED.value, "tick": k, "immediate": True}
        self._emit(LogLevel.ERROR, "stop", message)
        return RunStatus.INTERRUPTED, message, k

    def _lossy_wait_s(self, rtt_avg_s: float) -> float:
        """Lockstep with expected losses: wait many times the usual round trip (a lost frame costs
        little), at least LOCKSTEP_MIN_WAIT_S, never more than the configured timeout (slow machines,
        first cycles)."""
        wait = LOCKSTEP_RTT_FACTOR * rtt_avg_s
        if wait < LOCKSTEP_MIN_WAIT_S:
            wait = LOCKSTEP_MIN_WAIT_S
        return min(wait, self.config.lockstep_timeout_s)

    def _alarm(self, k: int) -> tuple[RunStatus, str, int] | None:
        """The backend raised its alarm during tick ``k``: the way the run ends, or None (cleared meanwhile)."""
        card, backend = self.card, self.card.backend
        lost = card.lost_nodes()
        if lost:
            return RunStatus.NODE_LOST, f"lost node(s) {lost}: no feedback or heartbeat", k + 1
        rebooted = card.rebooted_nodes()
        if rebooted:
            return RunStatus.NODE_REBOOTED, (f"node(s) {rebooted} rebooted mid-run (boot-up message): "
                                             "positions are no longer valid; re-home before resuming"), k + 1
        if card.faulted_nodes():
            codes = ", ".join(f"node {n.node_id} " + (f"EMCY 0x{n.last_emcy[0]:04X}" if n.last_emcy and n.last_emcy[0]
                                                      else "status FAULT") for n in backend.nodes if n.faulted)
            return RunStatus.NODE_FAULT, (f"drive fault ({codes}): the node tripped its watchdog and refuses "
                                          "commands until a fault reset" + self._stall_before(k)), k + 1
        backend.alarm = False                         # found again, acknowledged
        return None

    def _outputs_off(self) -> None:
        """Zero D/A codes, disabled, in the commands of this tick."""
        card = self.card
        card.disable()
        for i in range(len(card.axis_names)):
            card.write_code(i, 0)

    def _trip(self, axis: int, k: int) -> tuple[RunStatus, str, int]:
        """Following error on ``axis`` at tick ``k``: outputs to zero and disabled at once."""
        card = self.card
        message = (f"following error on axis {card.axis_names[axis]}: {abs(self._ref_lists[axis][k] + self._ref_shift[axis] - card.position_mm[axis]):.4f} mm "
                   f"> limit {self.limits[axis]:g} mm at tick {k}")
        self._outputs_off()
        self._emit(LogLevel.ERROR, "following_error", message)
        return RunStatus.FOLLOWING_ERROR, message, k + 1

    def _stall_before(self, k: int) -> str:
        """After a drive fault at tick ``k``: was it the nodes' SYNC timeout running out while this
        process was held up? The SYNC of a tick ``late`` seconds late left about T + late after the one
        before it. Only a watchdog trip (EMCY 0x8250) of every faulted node can be one. Two kinds
        (``stall_kind``): "sync_gap", the gap longer than the timeout; "near_sync_gap", a gap within
        ``NEAR_STALL_FRACTION`` of the timeout below it, which the nodes, measuring on their own clock
        after their own delivery delay on a loaded host, can see past it. Sets ``host_stall_s`` and
        ``stall_kind``; returns a sentence for the message, or ''."""
        timeout = self.card.machine.emulator.sync_timeout_s
        if timeout <= 0:
            return ""
        faulted = [n for n in self.card.backend.nodes if n.faulted]
        if not faulted or any(n.last_emcy is None or n.last_emcy[0] != EmcyCode.RPDO_TIMEOUT for n in faulted):
            return ""                                 # a fault that is not a watchdog trip is never a stall
        T = self.period_s
        first = max(0, k - int(timeout / T) - 10)
        late = self._late_rec[first:k + 1]
        worst = max(late)
        gap = worst + T
        j = first + late.index(worst)
        if gap > timeout:
            self.host_stall_s, self.stall_kind = gap, "sync_gap"
            return (f"; tick {j}'s SYNC left {worst * 1e3:.1f} ms late (this process was held up: a host stall), so "
                    f"the nodes saw no SYNC for {gap * 1e3:.1f} ms, longer than the machine's SYNC timeout "
                    f"({timeout * 1e3:g} ms)")
        if gap > timeout * (1.0 - NEAR_STALL_FRACTION):
            self.host_stall_s, self.stall_kind = gap, "near_sync_gap"
            return (f"; tick {j}'s SYNC left {worst * 1e3:.1f} ms late (this process was held up: a host stall), a "
                    f"gap of {gap * 1e3:.1f} ms, just under the machine's SYNC timeout ({timeout * 1e3:g} ms), which "
                    "the nodes, with their own delivery delays on this loaded host, saw past it")
        return ""

    def _result(self, status: RunStatus, message: str, k: int) -> RunResult:
        positions = np.array(self._pos_rec).T[:k] if self._pos_rec else np.zeros((k, 0))
        return RunResult(status=status, message=message, ticks=k, positions_mm=positions,
                         fresh=np.array(self._fresh_rec[:k], dtype=bool), lateness_s=np.array(self._late_rec[:k]),
                         compute_s=np.array(self._compute_rec[:k]), rtt_s=np.array(self._rtt_rec[:k]),
                         handoff_s=np.array(self._handoff_rec[:k]), command_delay_s=np.array(self._delay_rec[:k]),
                         missed_slots=self.missed_slots, loop_s=self.loop_s, host_stall_s=self.host_stall_s,
                         stall_kind=self.stall_kind, stopped_by=dict(self.stopped_by))
