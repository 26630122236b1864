"""One run of the main job: emulator process, bus, recorder, scheduler, metrics.

``run_case`` is what ``motioncard run`` and ``motioncard table1`` call; it owns the order of things
(open the bus, fork the log writer, start the emulator, wait for its nodes, run, stop, finish the log)
and cleans up on every way out.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

from driver.analysis.metrics import PathErrors, path_errors
from driver.bus.config import BusChoice, open_bus
from driver.card import realtime as rt
from driver.card.can_backend import CanBackend
from driver.card.cia402_backend import Cia402Backend
from driver.card.motion_card import MotionCard
from driver.card.plugins import BUILT_IN, BackendPlugin, find_backend, open_backend
from driver.card.realtime import RealtimeSettings
from driver.control.cases import Case
from driver.control.controller import Controller
from driver.control.homing import unhomed_axes
from driver.control.log_level import LogLevel
from driver.control.scheduler import Mode, RunResult, RunStatus, Scheduler, SchedulerConfig, StopRequest
from driver.motion.trajectory import Trajectory
from driver.recording.live_spec import LiveSpec
from driver.recording.recorder import Recorder, metadata_strings, software_versions
from machine.errors import MotionCardError, RunError
from machine.model import Machine, Profile, load_machine
from machine.overrides import effective_text
from motioncard.run.emulator_process import EmulatorProcess

# how long a run waits for its own emulator's nodes; MOTIONCARD_EMULATOR_START_TIMEOUT_S for slow
# hosts (CI's vcan-vm is a qemu TCG guest, ~15x slower, and slower still when its host is busy)
EMULATOR_START_TIMEOUT_S = float(os.environ.get("MOTIONCARD_EMULATOR_START_TIMEOUT_S", "60"))
SPIN_S = 300e-6          # local bus: poll this long for feedback before sleeping (see driver.bus.local)
REALTIME_LOST_AFTER_S = 0.1    # real time: silence must also last this long (a virtual CPU may stall for tens of ms)


@dataclass
class RunSpec:
    """What to run: a case on a trajectory, in a mode, logged where, and how (attach, real-time
    settings, faults, the live view).
    """
    case: Case
    trajectory: Trajectory
    mode: Mode
    log_path: Path
    attach: bool = False                  # use an emulator (or real nodes) already on the bus
    label: str = ""
    realtime: RealtimeSettings = RealtimeSettings()       # the controller's measures (realtime mode)
    emulator_cpu: int | None = None       # the emulator's CPU when it runs with --rt (privileged realtime runs)
    emulator_args: list[str] = field(default_factory=list)
    inject: str = ""                      # FaultBus spec (driver/bus/fault_injection.py): faults on the driver's bus
    resume_after_reboot: bool = False     # re-home and go on when a node reboots mid-run
    live: LiveSpec | None = None          # serve the run to Foxglove viewers (driver/recording/live.py)
    dry_run: bool = False                 # the drives stay disabled: the commands are computed and sent, nothing moves
    needs_homing: bool = True             # refused on a ``require_homing`` machine with an axis not homed
    homed_required: bool = False          # refused with an axis not homed on any machine (G28 / G30 / G53)
    session: Any = None                   # a run beyond the reference (homing): ``before(backend)`` after the
                                          # nodes are configured, ``watch(card)`` for the scheduler,
                                          # ``after(backend, result)`` at rest, before the log is closed
    backend: str = BUILT_IN               # the card: the CAN nodes on the bus, or a backend plug-in's name


@dataclass
class RunOutcome:
    """What a run gave: its result and errors, its log and what it held, the measures in effect and the
    emulator's exit.
    """
    spec: RunSpec
    result: RunResult
    errors: PathErrors
    log_path: Path
    log_stats: dict[str, int]
    in_effect: dict[str, str]
    emulator_exit: int | None
    fault_stats: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """The run completed."""
        return self.result.status.ok

    def summary(self) -> dict[str, Any]:
        """The run's figures for JSON and the command's output."""
        e = self.errors
        return {"contour_rms_mm": e.contour_rms_mm, "contour_max_mm": e.contour_max_mm,
                "tracking_rms_mm": e.tracking_rms_mm, "tracking_max_mm": e.tracking_max_mm,
                "log": str(self.log_path), "status": self.result.status.value, "message": self.result.message,
                "samples": e.samples, "stale_samples": e.stale,
                "log_lost_ticks": self.log_stats.get("lost_ticks", 0), "log_lost_frames": self.log_stats.get("lost_frames", 0),
                **({"injected_faults": self.fault_stats} if self.spec.inject else {}),
                **({"stopped_by": self.result.stopped_by} if self.result.stopped_by else {})}


class StopFlag:
    """What SIGINT and SIGTERM ask of a run; the scheduler polls it once per tick (``StopRequest``).

    The first signal asks for a controlled stop (the axes slow down along the path, then the drives
    are disabled), a second one for disabling at once. SIGTERM (what a service manager or a CI script
    sends) is always handled; SIGINT unless this process inherited it ignored (a background job of a
    non-interactive shell: a Ctrl-C at the terminal is not meant for it)."""

    def __init__(self) -> None:
        self.count = 0
        self.signals: list[str] = []
        self._old: dict[int, Any] = {}

    @property
    def set(self) -> bool:
        """A stop was asked for."""
        return self.count > 0

    def __call__(self) -> StopRequest:
        if self.count == 0:
            return StopRequest.NONE
        return StopRequest.CONTROLLED if self.count == 1 else StopRequest.IMMEDIATE

    def __enter__(self) -> "StopFlag":
        for sig in (signal.SIGINT, signal.SIGTERM):
            if sig == signal.SIGINT and signal.getsignal(sig) == signal.SIG_IGN:
                continue
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.count += 1
        self.signals.append(signal.Signals(signum).name)

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def private_channel(choice: BusChoice, explicit_channel: bool) -> BusChoice:
    """A run that starts its own emulator on the local bus gets a channel of its own."""
    if choice.interface != "local" or explicit_channel:
        return choice
    config = dict(choice.config, channel=f"run-{os.getpid()}-{secrets.token_hex(2)}")
    return BusChoice(config=config, reason=choice.reason + "; a private channel for this run's emulator")


def emulator_machine_file(machine: Machine, scratch_dir: Path | None = None) -> str:
    """The file the emulator process is given: it must describe this very machine, or controller and
    emulator would disagree without a word (a machine changed in memory after loading). A machine
    with command-line overrides (``--profile``) is written with them to ``scratch_dir`` first."""
    path = Path(machine.source)
    if not path.is_file():
        raise RunError(f"machine {machine.name!r} has no file ({machine.source}) for the emulator process "
                              "to load; write it to a TOML file first")
    if machine.overrides and scratch_dir is not None:
        effective = Path(scratch_dir) / f"{path.stem}-effective.toml"
        effective.parent.mkdir(parents=True, exist_ok=True)
        effective.write_text(effective_text(machine), encoding="utf-8")
        if replace(load_machine(effective), source=machine.source, overrides=machine.overrides) == machine:
            return str(effective)
    if load_machine(path) != machine:
        raise RunError(f"{path}: the machine in memory differs from this file (changed after loading); "
                              "the emulator process would run the file, so the run is refused")
    return str(path)


def _driver_bus(spec: RunSpec, choice: BusChoice):
    """The driver's bus for the run: (bus, the FaultBus on it or None, its outages (start_s, duration_s))."""
    bus = open_bus(choice, **({"spin_s": SPIN_S} if choice.interface == "local" else {}))
    if not spec.inject:
        return bus, None, []
    from driver.bus.fault_injection import FaultBus, parse_spec
    try:
        opts = parse_spec(spec.inject)
    except ValueError as exc:
        bus.shutdown()
        raise MotionCardError(f"--inject: {exc}") from None
    outages = opts.pop("outages")
    faults = FaultBus(bus, **opts)
    return faults, faults, outages


def _refuse_busy_nodes(card: MotionCard, choice: BusChoice) -> None:
    """A run that starts its own emulator refuses a bus on which nodes already answer."""
    card.service(0.3)
    busy = [n.node_id for n in card.backend.nodes if n.state is not None]
    if busy:
        raise RunError(f"node(s) {busy} already answer on {choice.interface}:{choice.channel}; "
                              "use --attach to run against them, or another channel")


def run_metadata(spec: RunSpec, machine: Machine, design_doc: dict[str, Any], choice: BusChoice | None,
                 run_info: dict[str, Any] | None, plugin: BackendPlugin | None = None) -> dict[str, dict[str, str]]:
    """The MCAP metadata of a run: machine, design, software and run records; a run on a backend
    plug-in records the plug-in (name, factory, distribution and version) as ``backend``."""
    bus = f"backend:{plugin.name}" if plugin is not None else f"{choice.interface}:{choice.channel}"
    extra = {"backend": metadata_strings(plugin.metadata())} if plugin is not None else {}
    return {**extra, "machine": {"name": machine.name, "source": machine.source, "toml": effective_text(machine)},
            "design": {"json": json.dumps(design_doc)},
            "software": software_versions(),
            "run": metadata_strings({"case": spec.case.value, **_case_plugin(spec.case), "mode": spec.mode.value,
                                     "trajectory": spec.trajectory.description,
                                     "params": json.dumps(spec.trajectory.params),
                                     "bus": bus, "attach": str(spec.attach),
                                     "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                                     **(run_info or {})})}


def _case_plugin(case) -> dict[str, str]:
    """A plug-in case's origin, as the run metadata records it (``case_plugin``: distribution and
    version, ``case_entry_point``: module:attribute)."""
    plugin = case.plugin
    if plugin is None:
        return {}
    return {"case_plugin": f"{plugin.distribution} {plugin.version}", "case_entry_point": plugin.target}


def _emulator_process_args(spec: RunSpec) -> list[str]:
    """Arguments of the run's own emulator process beyond bus and machine."""
    if spec.mode is Mode.LOCKSTEP:
        # the next SYNC follows at once, and pauses of the controller are not deaths
        args = ["--idle-poll-us", "300", "--sync-timeout-ms", "10000"]
    elif spec.realtime.privileged:
        args = ["--rt"] + (["--cpu", str(spec.emulator_cpu)] if spec.emulator_cpu is not None else [])
    else:
        args = []
    return args + list(spec.emulator_args)


def make_backend(bus, machine: Machine, **kw) -> CanBackend:
    """The backend the machine file's profiles call for: ``CanBackend`` when every axis is a card
    node, ``IoBackend`` when any axis is on the CiA 401 module (its other axes drives or card nodes),
    else ``Cia402Backend`` when any axis is on a CiA 402 drive (the card axes of a mixed machine
    are card nodes in it; ``prepare`` checks the devices); with ``[bus] master_node_id`` it sends
    the driver's heartbeat and the nodes are set to watch it."""
    profiles = {a.profile for a in machine.axes}
    node_ids = [a.node_id for a in machine.axes]
    if Profile.CIA406 in profiles:                   # a CiA 401 module and encoders, beside drives and card nodes
        from driver.card.io_backend import IoBackend
        backend = IoBackend(bus, machine, **kw)
    elif Profile.CIA402 in profiles:
        backend = Cia402Backend(bus, node_ids, period_s=machine.period_s,
                                drives=[a.profile is Profile.CIA402 for a in machine.axes], **kw)
    else:
        backend = CanBackend(bus, node_ids, **kw)
    if machine.master_node_id:
        backend.produce_heartbeat(machine.master_node_id, machine.master_heartbeat_s)
    return backend


def prepare_backend(backend: CanBackend, machine: Machine, deadline_s: float) -> None:
    """Identify and configure the nodes by SDO before the scheduler starts (``prepare``)."""
    from driver.protocol.dictionary import dictionary
    defaults = [dictionary(machine, a.name, Profile.CARD, a.node_id) if a.profile is Profile.CARD else None
                for a in machine.axes]
    backend.prepare(deadline_s, watchdog_ms(machine), defaults=defaults)


def describe_identity(info: dict) -> str:
    """One line on a configured node: identity, and the optional settings it does not have."""
    text = (f"node {info['node_id']}: device type 0x{info['device_type']:08X}, vendor 0x{info['vendor_id'] or 0:08X}, "
            f"product 0x{info['product_code'] or 0:08X}, revision 0x{info['revision'] or 0:08X}, "
            f"serial 0x{info['serial'] or 0:08X}, SYNC {'with' if info['sync_counter_overflow'] else 'without'} counter")
    if info.get("skipped"):
        text += "; not set (optional): " + ", ".join(info["skipped"])
    return text


def watchdog_ms(machine: Machine) -> int:
    """The command deadline the driver gives a drive: the card's watchdog, in ms."""
    return max(1, int(round(machine.emulator.watchdog_misses * machine.period_s * 1e3)))


def _program_events(recorder, trajectory) -> None:
    """A part program's words for equipment the card does not drive, and its pause, as /events."""
    params = getattr(trajectory, "params", {}) or {}
    for line, word, text in params.get("program_events", []):
        recorder.event(LogLevel.INFO, "program.word", f"{params.get('source', 'program')}:{line}: {word} not driven ({text})")
    paused = params.get("paused")
    if paused:
        recorder.event(LogLevel.INFO, "program.paused", f"{params.get('source', 'program')}:{paused['line']}: "
                       f"{paused['code']}: the run ends here")


def run_case(spec: RunSpec, machine: Machine, design_doc: dict[str, Any], choice: BusChoice,
             stop: Callable[[], bool], run_info: dict[str, Any] | None = None, controller: Any = None) -> RunOutcome:
    """One run: open the bus, fork the log writer, start the emulator (unless ``spec.attach``), wait
    for its nodes, run the scheduler, stop, finish the log. Every way out closes what was opened.
    ``controller``: one with the interface of ``Controller`` (an identification run's); default the
    case's controller from ``design_doc``."""
    plugin = None if spec.backend == BUILT_IN else find_backend(spec.backend)
    if plugin is not None and (spec.attach or spec.inject or spec.session is not None):
        raise MotionCardError(f"backend {plugin.name!r}: --attach, --inject and homing are for the CAN card "
                              f"({BUILT_IN!r})")
    machine_file = None if spec.attach or plugin is not None else emulator_machine_file(machine, spec.log_path.parent)
    controller = controller if controller is not None else Controller(machine, design_doc, spec.case)
    design_doc = getattr(controller, "design_doc", design_doc)      # with a plug-in case's own design
    if plugin is None:
        bus, faults, outages = _driver_bus(spec, choice)
        backend = make_backend(bus, machine, lost_after_s=REALTIME_LOST_AFTER_S if spec.mode is Mode.REALTIME else 0.0)
    else:
        bus, faults, outages = None, None, []
        backend = open_backend(plugin, machine, clock=time.monotonic, realtime=spec.mode is Mode.REALTIME)
    card = MotionCard(backend, machine)
    emulator = None
    recorder = None
    try:
        if not spec.attach and plugin is None:
            _refuse_busy_nodes(card, choice)
        gap = getattr(controller, "feedback_gap", None)             # how its ticks without feedback were run
        run_info = {**(run_info or {}), **({"feedback_gap": gap.value} if gap is not None else {})}
        recorder = Recorder(spec.log_path, list(machine.axis_names),
                            run_metadata(spec, machine, design_doc, choice, run_info, plugin), spec.trajectory,
                            channel=f"backend:{plugin.name}" if plugin else f"{choice.interface}:{choice.channel}",
                            live=spec.live,
                            period_s=machine.period_s, live_name=f"motioncard {spec.label or spec.case.value}",
                            live_avoid_cpus=frozenset({spec.realtime.cpu}) if spec.mode is Mode.REALTIME
                            and spec.realtime.cpu is not None else frozenset())
        recorder.start()
        if recorder.live_url:
            import sys
            print(f"live: {recorder.live_url} ({spec.label or spec.case.value}; Foxglove: Open connection, "
                  "Foxglove WebSocket)", file=sys.stderr, flush=True)
        recorder.attach_backend(backend)
        _program_events(recorder, spec.trajectory)
        if faults is not None:
            faults.on_fault = lambda kind, direction, msg: recorder.event(
                LogLevel.WARNING, f"fault.{kind}", f"{direction} 0x{msg.arbitration_id:03X} {bytes(msg.data).hex()}")
            t0 = time.monotonic()
            for start, duration in outages:
                faults.outage(t0 + start, duration)
        if not spec.attach and plugin is None:
            emulator = EmulatorProcess(choice, machine_file, _emulator_process_args(spec))
            emulator.wait_ready(card, EMULATOR_START_TIMEOUT_S)
        if plugin is None:
            prepare_backend(backend, machine, backend.clock() + EMULATOR_START_TIMEOUT_S)
        for info in getattr(backend, "identities", []):
            recorder.event(LogLevel.INFO, "canopen.configured", describe_identity(info))
        for axis, pdos in enumerate(getattr(backend, "restored", [])):
            if pdos:
                recorder.event(LogLevel.WARNING, "canopen.restored",
                               f"node {backend.node_ids[axis]}: remapped by another master, card layout written "
                               f"again: {', '.join(pdos)}")
        session = spec.session
        if session is not None:
            session.before(backend)
        homing = (machine.require_homing and spec.needs_homing) or spec.homed_required
        if homing and plugin is not None:
            unhomed = [f"{', '.join(machine.axis_names)} (backend {plugin.name!r} has no homing: home on the CAN card)"]
        else:
            unhomed = unhomed_axes(backend, machine) if homing else []
        in_effect = rt.apply(spec.realtime) if spec.mode is Mode.REALTIME and not unhomed else {}
        config = SchedulerConfig(mode=spec.mode, lockstep_expect_losses=bool(spec.inject), enable_drives=not spec.dry_run)
        sched = Scheduler(card, controller, spec.trajectory, config, sink=recorder,
                          watch=session.watch(card) if session is not None else None)
        if unhomed:
            why = "the program addresses machine coordinates" if spec.homed_required else "require_homing"
            result = sched.refuse(f"{why}: axis {', '.join(unhomed)} not homed since its node booted or was "
                                  "reset: run `motioncard home` first; nothing moved")
        else:
            result = sched.run(stop)
        while result.status is RunStatus.NODE_REBOOTED and spec.resume_after_reboot and not stop():
            result = sched.resume(stop)
        if session is not None:
            session.after(backend, result, recorder)
        errors = path_errors(spec.trajectory, result.positions_mm, sched.ref, result.fresh)
    finally:
        if spec.mode is Mode.REALTIME:
            rt.reset_inherited()          # what the process computes next runs normally (see reset_inherited)
        stats = recorder.close() if recorder is not None else {}
        exit_code = emulator.stop() if emulator is not None else None
        if bus is not None:
            bus.shutdown()
        else:
            backend.close()
    return RunOutcome(spec=spec, result=result, errors=errors, log_path=spec.log_path, log_stats=stats,
                      in_effect=in_effect, emulator_exit=exit_code,
                      fault_stats={k: v for k, v in faults.stats.items() if v} if faults is not None else {})


NEAR_STALL_RETRIES = 1     # a trip after a SYNC gap just under the timeout is run again once, not more


def retry_host_stalls(run_once: Callable[[], RunOutcome], log_path: Path, retries: int, stop: Callable[[], bool],
                      label: str) -> tuple[RunOutcome, int]:
    """``run_once()``, and again while a host stall tripped the nodes' watchdog (a NODE_FAULT with
    ``host_stall_s``): this shared host may hold a process up for tens of ms whatever its priority. A
    gap past the SYNC timeout ("sync_gap") is retried up to ``retries`` times, one just under it
    ("near_sync_gap") once; a trip that was not a stall never. Each stalled log is kept under
    ``stalled/`` beside ``log_path``. Returns (the last outcome, retries made)."""
    import sys
    attempt = near = 0
    while True:
        outcome = run_once()
        r = outcome.result
        if r.status is not RunStatus.NODE_FAULT or not r.host_stall_s or attempt >= retries or stop():
            return outcome, attempt
        if r.stall_kind == "near_sync_gap":
            if near >= NEAR_STALL_RETRIES:
                return outcome, attempt
            near += 1
        kept = log_path.parent / "stalled" / f"{log_path.stem}-{attempt + 1}.mcap"
        kept.parent.mkdir(parents=True, exist_ok=True)
        log_path.rename(kept)
        what = ("past the nodes' SYNC timeout" if r.stall_kind == "sync_gap" else
                "just under the nodes' SYNC timeout (retried once)")
        print(f"{label}: a host stall ({r.host_stall_s * 1e3:.1f} ms without SYNC, {what}) tripped the nodes' "
              f"watchdog at tick {r.ticks}; running it again (log kept as {kept})", file=sys.stderr, flush=True)
        attempt += 1


EXIT_CODES = {RunStatus.COMPLETED: 0, RunStatus.REFUSED: 2, RunStatus.SOFT_LIMIT: 3, RunStatus.LIMIT: 4,
              RunStatus.ESTOP: 5, RunStatus.HOMING_FAILED: 6, RunStatus.INTERRUPTED: 130}


def exit_code_for(status: RunStatus) -> int:
    """The command's exit status for how a run ended: 0 completed, 2 refused before anything moved (a
    soft limit, an active limit switch or E-stop, an axis not homed), 3 stopped at a soft limit, 4 by a limit
    switch, 5 by the E-stop, 6 homing failed, 130 interrupted (Ctrl-C / SIGTERM), 1 any other fault."""
    return EXIT_CODES.get(status, 1)
