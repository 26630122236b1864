"""Shared test rigs: a simulated clock and an in-process emulator behind the real driver."""

from __future__ import annotations

import dataclasses

from driver.card.can_backend import CanBackend
from driver.card.motion_card import MotionCard
from emulator.loopback import LoopbackBus
from machine.model import Machine, load_machine


class SimClock:
    """A clock that only moves when told to."""

    def __init__(self, t0: float = 1000.0):
        self.t = t0

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


class WallClock:
    """A simulated wall clock for real-time mode: only sleeping and spinning move it (1 us per read);
    ``sleep`` overshoots by ``overshoot[n]`` on its n-th call (1-based), like a late wake-up."""

    def __init__(self, t0: float = 1000.0, overshoot: dict[int, float] | None = None):
        self.t = t0
        self.overshoot = overshoot or {}
        self.sleeps = 0

    def __call__(self) -> float:
        self.t += 1e-6
        return self.t

    def sleep(self, dt: float) -> None:
        self.sleeps += 1
        self.t += dt + self.overshoot.get(self.sleeps, 0.0)


def ideal(machine: Machine | None = None, **emulator_changes) -> Machine:
    """The machine with every emulated effect off (and any other emulator setting changed)."""
    m = machine or load_machine()
    em = dataclasses.replace(m.emulator, friction=False, disturbance=False, noise=False, mismatch=False,
                             encoder_quantization=False)
    return dataclasses.replace(m, emulator=dataclasses.replace(em, **emulator_changes))


class Rig:
    """MotionCard -> CanBackend -> LoopbackBus -> Emulator, all on one simulated clock."""

    def __init__(self, machine: Machine | None = None, exact: bool | None = None, clock=None, **backend_kw):
        self.machine = machine or load_machine()
        self.clock = clock or SimClock()
        self.bus = LoopbackBus(self.machine, self.clock)
        self.emulator = self.bus.emulator
        exact = (not self.machine.emulator.encoder_quantization) if exact is None else exact
        self.backend = CanBackend(self.bus, [a.node_id for a in self.machine.axes], self.clock,
                                  exact_positions=exact, **backend_kw)
        self.card = MotionCard(self.backend, self.machine)

    def cycle(self, volts=None, timeout_s: float = 0.0005):
        """One cycle: SYNC (the simulated clock moves one period), feedback, commands."""
        self.card.sync()
        status = self.card.read_feedback(timeout_s)
        for i in range(len(self.machine.axes)):
            self.card.write_volts(i, 0.0 if volts is None else volts[i])
        self.card.service(0.0)
        return status

    def start(self, enable: bool = True):
        self.card.start()
        if enable:
            self.card.enable()
        self.card.service(self.machine.emulator.heartbeat_period_s)


def at_call(n: int, action):
    """A ``should_stop`` that never stops and calls ``action()`` on its n-th call (the scheduler asks
    once before the start, then before every tick: call n >= 2 comes before tick n - 2): something
    that happens to the rig mid-run."""
    calls = [0]

    def should_stop() -> bool:
        calls[0] += 1
        if calls[0] == n:
            action()
        return False
    return should_stop


class TickSpy:
    """A scheduler sink that calls ``on_tick(record)`` with the scheduler's TickRecord after every tick
    and ignores events."""

    def __init__(self, on_tick):
        self.on_tick = on_tick

    def tick(self, record) -> None:
        self.on_tick(record)

    def event(self, level, name, message) -> None:
        pass


def run_scheduler(machine: Machine | None = None, case: str = "C", feed: float = 5000.0, radius: float = 30.0,
                  turns: float = 1.0, sink=None, rig: "Rig | None" = None, should_stop=lambda: False,
                  trajectory=None, design_doc=None, config=None, sleep=None, feedback_gap=None, **traj_kw):
    """A run of the real scheduler over the in-process loopback, on the rig's simulated clock: lockstep
    with a short feedback wait unless ``config`` says otherwise (and ``sleep`` for real-time mode)."""
    from design.document import build_document
    from design.machine_design import design_machine
    from driver.analysis.metrics import path_errors
    from driver.control.cases import Case
    from driver.control.controller import Controller, FeedbackGap
    from driver.control.scheduler import Mode, Scheduler, SchedulerConfig
    from driver.motion.trajectory import circle_test
    rig = rig or Rig(machine)
    m = rig.machine
    traj = trajectory or circle_test(m, radius, feed, turns=turns, **traj_kw)
    doc = design_doc or build_document(design_machine(m))
    config = config or SchedulerConfig(mode=Mode.LOCKSTEP, lockstep_timeout_s=0.0005, disable_gc=False)
    controller = Controller(m, doc, Case(case), feedback_gap or FeedbackGap.MODEL)
    sched = Scheduler(rig.card, controller, traj, config, sink=sink, clock=rig.clock,
                      **({"sleep": sleep} if sleep else {}))
    result = sched.run(should_stop)
    return rig, sched, result, path_errors(traj, result.positions_mm, sched.ref, result.fresh)


class _SyncTimedBackend(CanBackend):
    """A CanBackend whose every SYNC attempt moves the simulated clock one period, whether or not the
    frame reaches the emulator (a fault bus may swallow it)."""

    def __init__(self, *args, period_s: float, **kwargs):
        super().__init__(*args, **kwargs)
        self.period_s = period_s

    def latch(self, cycle: int) -> float:
        self.clock.advance(self.period_s)
        return super().latch(cycle)


class FaultRig(Rig):
    """A Rig whose driver side goes through a fault-injecting bus."""

    def __init__(self, machine: Machine | None = None, lost_after_s: float = 0.0, **faults):
        from driver.bus.fault_injection import FaultBus
        self.machine = machine or load_machine()
        self.clock = SimClock()
        # time must pass even when the fault bus swallows a SYNC: the driver's SYNC attempts move it,
        # not the emulator's receipt of them
        self.loop = LoopbackBus(self.machine, self.clock, advance_on_sync=False)
        self.emulator = self.loop.emulator
        self.faults = []
        self.bus = FaultBus(self.loop, clock=self.clock, on_fault=lambda k, d, m: self.faults.append((k, d)), **faults)
        self.backend = _SyncTimedBackend(self.bus, [a.node_id for a in self.machine.axes], self.clock,
                                         lost_after_s=lost_after_s, period_s=self.machine.period_s)
        self.card = MotionCard(self.backend, self.machine)


def default_sigint() -> None:
    """For a child the test stops with SIGINT (``preexec_fn``): SIGINT's default action, whatever this
    runner inherited (a job a shell started in the background ignores SIGINT, children inherit that,
    and python then installs no KeyboardInterrupt: seen when CI was started with nohup ... &)."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def localbus_env(tmp_path) -> dict:
    """The environment of a test's motioncard processes: its own local-bus directory, no CAN_INTERFACE."""
    import os
    env = dict(os.environ, MOTIONCARD_LOCALBUS_DIR=str(tmp_path / "lb"))
    env.pop("CAN_INTERFACE", None)
    return env


def motioncard_cli(env, *args, timeout=600, module="motioncard.cli", **kw):
    """``python -m motioncard.cli ARGS`` (or another ``module``) with ``env`` (None: this process's),
    its output captured as text; ``kw`` goes to ``subprocess.run`` (``cwd``, ``input`` ...). The one
    way tests run the command as a user does (the root conftest's ``cli`` fixture wraps it)."""
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, env=env,
                          timeout=timeout, **kw)


def wait_until(condition, timeout_s: float, what: str, interval_s: float = 0.02):
    """Poll ``condition()`` until it returns something true, and return that; fail naming ``what``
    after ``timeout_s``. The one way a test waits for another process: for the thing itself, not
    for a fixed time that a slow or busy host may not honour."""
    import time
    deadline = time.monotonic() + timeout_s
    while True:
        got = condition()
        if got:
            return got
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(interval_s)


def public_members(cls) -> list[tuple[str, object]]:
    """The public methods and properties class ``cls`` defines itself (not inherited, not dataclass
    fields), each as the object whose ``__doc__`` is its docstring: the property, or the function."""
    import inspect
    out = []
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(value, property):
            out.append((name, value))
        elif inspect.isfunction(getattr(value, "__func__", value)):
            out.append((name, getattr(value, "__func__", value)))
    return out


def has_docstring(obj) -> bool:
    """``obj`` has a docstring of its own: not empty, and for a dataclass not only the signature it
    writes for itself."""
    import dataclasses
    doc = (obj.__doc__ or "").strip()
    return bool(doc) and not (dataclasses.is_dataclass(obj) and doc.startswith(obj.__name__ + "("))
