"""``motioncard bench``: real-time performance, measured in one run.

1. a bare loop: the scheduler's own waiting method on the absolute grid, no bus, no work;
2. the real-time run: case C circles with the emulator as a separate process on the local bus and
   MCAP logging on (tick lateness, misses, round trip, compute, log hand-off);
3. lockstep throughput over the local bus, over python-can's ``virtual`` bus in-process (emulator in
   a thread), and for the pure simulation (no bus, ``emulator.direct``), logging on in all three.

The host is shared: compare runs by medians and against the bare loop measured in the same run.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from driver.analysis import statistics
from driver.bus.config import choose_bus
from driver.card import realtime as rt
from driver.card.can_backend import CanBackend
from driver.card.motion_card import MotionCard
from driver.control.cases import Case
from driver.control.controller import Controller
from driver.control.scheduler import Mode, RunResult, Scheduler, SchedulerConfig
from driver.motion.trajectory import circle_test
from driver.recording.recorder import Recorder
from machine.errors import MotionCardError
from machine.model import Machine, Profile, load_machine, with_axis_copy
from motioncard.bench.batch import batch_figures, sweep_figures
from motioncard.run.runner import SPIN_S, RunSpec, make_backend, prepare_backend, private_channel, run_case

LATE_S = 500e-6
# The nodes' SYNC timeout during the real-time part. The machine's own (10 ms by default) is a safety
# setting; here a host stall of tens of ms (this shared VM has them) is to be measured as lateness and
# misses, not to end the measurement with a node fault.
BENCH_SYNC_TIMEOUT_S = 1.0
FEED = 5000.0
RADIUS = 30.0


def with_axes(machine: Machine, n: int, workdir: Path) -> Machine:
    """The machine with its first ``n`` axes; more than it has: extra ones copy the last (a z axis that
    holds still). A changed machine is written to ``workdir`` and read back from there, so that the
    emulator process loads the very machine the controller runs."""
    if n == len(machine.axes):
        return machine
    if n < len(machine.axes):
        raise MotionCardError(f"--axes {n}: the machine {machine.source} has {len(machine.axes)} axes; "
                              f"the bench can add axes, not remove them")
    names = [c for c in "xyzabcuvw" if c not in machine.axis_names]
    m = machine
    while len(m.axes) < n:
        m = with_axis_copy(m, m.axes[-1].name, names.pop(0))
    path = workdir / f"machine-{n}-axes.toml"
    path.write_text(m.text, encoding="utf-8")
    return load_machine(path)


def percentiles(x_s: np.ndarray, keys=("p50", "p99")) -> dict[str, float]:
    """Percentiles of durations in seconds, in microseconds (missing values skipped)."""
    return statistics.percentiles(x_s, keys, scale=1e6)


def longest_run(flags: np.ndarray) -> int:
    """The longest run of consecutive true values in ``flags``."""
    best = cur = 0
    for f in flags:
        cur = cur + 1 if f else 0
        best = max(best, cur)
    return best


def bare_loop(seconds: float, period_s: float, spin_s: float) -> np.ndarray:
    """The scheduler's waiting method alone: lateness of every wake-up on an absolute grid."""
    n = int(seconds / period_s)
    late = [0.0] * n
    clock = time.perf_counter
    t0 = clock() + 2 * period_s
    slot = 0
    for k in range(n):
        target = t0 + slot * period_s
        now = rt.wait_until(target, clock, time.sleep, spin_s)
        late[k] = now - target
        slot += 1 + (int((now - target) // period_s) if now - target >= period_s else 0)
    return np.array(late)


def host_noise(seconds: float = 2.0) -> dict[str, float]:
    """How often this CPU is taken away from a busy loop (interrupts, other guests of the host):
    the floor under every tail figure of the run."""
    clock = time.perf_counter
    t0 = last = clock()
    gaps = []
    while True:
        now = clock()
        if now - last > 5e-6:
            gaps.append(now - last)
        last = now
        if now - t0 > seconds:
            break
    g = np.array(gaps) if gaps else np.zeros(1)
    return {"gaps_per_s_over_5us": len(gaps) / seconds, "gaps_per_s_over_100us": float((g > 100e-6).sum() / seconds),
            "median_gap_us": float(np.median(g) * 1e6), "max_gap_us": float(g.max() * 1e6),
            "time_lost_percent": float(100 * g.sum() / seconds)}


def _traj_for(machine: Machine, seconds: float):
    turns = max(0.1, seconds * FEED / 60.0 / (2 * np.pi * RADIUS))
    return circle_test(machine, RADIUS, FEED, turns=turns)


def _recorder(machine, traj, tmp: Path, name: str, clock=time.perf_counter) -> Recorder:
    rec = Recorder(tmp / f"{name}.mcap", list(machine.axis_names), {"run": {"bench": name}}, traj, clock=clock)
    rec.start()
    return rec


def in_process_cps(machine: Machine, doc: dict, case: Case, ticks_s: float, tmp: Path) -> float:
    """Lockstep over python-can's virtual bus with the emulator in the same process (and thread); nodes
    of another profile than the card's are configured by SDO first, as a run does."""
    from emulator.inprocess import PumpedVirtualBus
    bus = PumpedVirtualBus(machine, time.perf_counter)
    try:
        if all(a.profile is Profile.CARD for a in machine.axes):
            backend = CanBackend(bus, [a.node_id for a in machine.axes], time.perf_counter)
        else:
            backend = make_backend(bus, machine, clock=time.perf_counter)
            prepare_backend(backend, machine, time.perf_counter() + 10.0)
        card = MotionCard(backend, machine)
        traj = _traj_for(machine, ticks_s)
        rec = _recorder(machine, traj, tmp, "in_process")
        rec.attach_backend(backend)
        result = Scheduler(card, Controller(machine, doc, case), traj, SchedulerConfig(mode=Mode.LOCKSTEP),
                           sink=rec).run()
        rec.close()
    finally:
        bus.shutdown()
    return result.ticks / result.loop_s if result.loop_s else float("nan")


def simulation_cps(machine: Machine, doc: dict, case: Case, ticks_s: float, tmp: Path) -> float:
    """Cycles per second of the pure simulation (in-process axes, with the recorder) of ``case`` over
    ``ticks_s`` seconds of reference.
    """
    from driver.card.stepped_backend import SteppedBackend
    from emulator.direct import DirectAxes
    axes = DirectAxes(machine)
    card = MotionCard(SteppedBackend(axes, axes.node_ids, time.perf_counter), machine)
    traj = _traj_for(machine, ticks_s)
    rec = _recorder(machine, traj, tmp, "simulation")
    result = Scheduler(card, Controller(machine, doc, case), traj, SchedulerConfig(mode=Mode.LOCKSTEP),
                       sink=rec).run()
    rec.close()
    return result.ticks / result.loop_s if result.loop_s else float("nan")


def grid_misses(lateness_s, missed_own, period_s: float) -> list[bool]:
    """Per grid cycle, missed or not: a wake-up late by n periods skipped the n cycles before it, then
    its own cycle counts as ``missed_own`` says."""
    out: list[bool] = []
    for late, own in zip(lateness_s, missed_own):
        if late >= period_s:
            out.extend([True] * int(late // period_s))
        out.append(bool(own))
    return out


def missed_cycles(result: RunResult, period_s: float) -> list[bool]:
    """Our misses: a tick whose commands left after the next SYNC was due missed its own cycle."""
    return grid_misses(result.lateness_s, result.command_delay_s > period_s, period_s)


def bare_missed_cycles(late_s: np.ndarray, period_s: float) -> list[bool]:
    """The bare loop's misses, counted like ours; it has no commands, so a wake-up a full period late
    missed its own cycle."""
    return grid_misses(late_s, late_s >= period_s, period_s)


def late_fraction(late_s: np.ndarray) -> float:
    """The share of wake-ups later than LATE_S."""
    return float(np.mean(late_s > LATE_S)) if late_s.size else float("nan")


def realtime_summary(result: RunResult, period_s: float) -> dict[str, Any]:
    """The real-time figures of ``result``: lateness percentiles, the share later than 500 us, missed
    deadlines and their longest run, round trip, compute and log hand-off.
    """
    late = result.lateness_s
    cycles = missed_cycles(result, period_s)
    return {
        "ticks": int(result.ticks),
        "lateness_us": percentiles(late, ("p50", "p99", "p999", "max")),
        "late_500us_fraction": late_fraction(late),
        "missed_deadlines": int(sum(cycles)),
        "max_consecutive_misses": longest_run(np.array(cycles)),
        "rtt_us": percentiles(result.rtt_s),
        "compute_us": percentiles(result.compute_s),
        "log_handoff_us": percentiles(result.handoff_s),
        "stale_ticks": int((~result.fresh).sum()),
        "status": result.status.value,
    }


def run_bench(machine: Machine, doc: dict, seconds: float, case: Case = Case.C, fifo: bool = True,
              progress: Callable[[str], None] = lambda s: None, lockstep_s: float = 5.0,
              sync_timeout_s: float = BENCH_SYNC_TIMEOUT_S, workdir: Path | None = None,
              batch_members: int = 1000, sweep_samples: int = 500) -> dict[str, Any]:
    """``motioncard bench``: a real-time run of ``seconds`` of ``case`` against the emulator beside a
    bare loop, then lockstep, pure-simulation and batch speeds; returns every figure.
    """
    tmp = workdir or Path(tempfile.mkdtemp(prefix="motioncard-bench-"))
    ctl_cpu, emu_cpu = rt.cpu_split() if fifo else (None, None)
    realtime = rt.RealtimeSettings.controller(ctl_cpu) if fifo else rt.RealtimeSettings()
    in_effect = rt.apply(realtime)
    T = machine.period_s
    progress("host noise, 2 s")
    noise = host_noise(2.0)
    progress(f"bare loop, {seconds:g} s")
    bare = bare_loop(seconds, T, SchedulerConfig().spin_s)
    progress(f"real-time run, {seconds:g} s, emulator process on the local bus, logging on")
    base = choose_bus(None, interface="local")
    spec = RunSpec(case=case, trajectory=_traj_for(machine, seconds), mode=Mode.REALTIME,
                   log_path=tmp / "realtime.mcap", realtime=realtime, emulator_cpu=emu_cpu,   # --rt for the emulator too
                   label="bench realtime",
                   emulator_args=["--sync-timeout-ms", f"{sync_timeout_s * 1e3:g}"])
    outcome = run_case(spec, machine, doc, private_channel(base, False), lambda: False, {"bench": "realtime"})
    rt_part = realtime_summary(outcome.result, T)
    progress(f"lockstep over the local bus, {lockstep_s:g} s of trajectory")
    spec_l = RunSpec(case=case, trajectory=_traj_for(machine, lockstep_s), mode=Mode.LOCKSTEP,
                     log_path=tmp / "lockstep.mcap", label="bench lockstep")
    res_l = run_case(spec_l, machine, doc, private_channel(base, False), lambda: False, {"bench": "lockstep"}).result
    progress("lockstep over the virtual bus, in process")
    cps_in = in_process_cps(machine, doc, case, lockstep_s, tmp)
    progress("lockstep pure simulation, no bus")
    cps_sim = simulation_cps(machine, doc, case, lockstep_s, tmp)
    rt.reset_inherited()                      # batch and sweep: normal scheduling on every CPU (workers inherit it)
    batch = sweep = None
    if batch_members:
        progress(f"batch simulator, {batch_members} runs of {lockstep_s:g} s at once, against the scalar simulation")
        batch = batch_figures(machine, doc, case, _traj_for(machine, lockstep_s), batch_members)
    if sweep_samples:
        progress(f"sweep: the robustness example, {2 * sweep_samples} runs, on 1 and on 2 Dask workers")
        sweep = sweep_figures(machine, sweep_samples)
    bare_p = percentiles(bare, ("p50", "p99", "p999", "max"))
    ours = rt_part["lateness_us"]
    return {
        **rt_part,
        "bare_lateness_us": bare_p,
        "bare_late_500us_fraction": late_fraction(bare),
        "bare_max_consecutive_misses": longest_run(np.array(bare_missed_cycles(bare, T))),
        "overhead_ratio": {"p50": ours["p50"] / bare_p["p50"] if bare_p["p50"] else float("nan"),
                           "p99": ours["p99"] / bare_p["p99"] if bare_p["p99"] else float("nan")},
        "lockstep_cps": {"local_bus": res_l.ticks / res_l.loop_s if res_l.loop_s else float("nan"),
                         "in_process": cps_in, "simulation": cps_sim},
        "in_effect": {"controller": in_effect, "emulator": "--rt (timer slack, SCHED_FIFO, mlockall where permitted; "
                      "SYNC anticipation and command window polling)" if fifo else "none",
                      "log_writer": "separate process, SCHED_OTHER nice 10",
                      "emulator_sync_timeout_ms": sync_timeout_s * 1e3,
                      "spin_us": SchedulerConfig().spin_s * 1e6, "feedback_spin_us": SPIN_S * 1e6},
        "host_noise": noise,
        "batch": batch, "sweep": sweep,
        "axes": len(machine.axes), "case": case.value, "seconds": seconds, "logs": str(tmp),
    }
