"""Real-time measures for the control (and emulator) process, each applied only where Linux permits.

``apply(RealtimeSettings(...))`` tries, in order: timer slack of 1 ns (prctl PR_SET_TIMERSLACK: sleeps wake on time
instead of up to 50 us late), SCHED_FIFO at a given priority, CPU affinity, mlockall (no page faults
in the loop), and gc.freeze (the loop itself runs with the collector disabled, see the scheduler).
Each refusal is recorded, never raised; the returned dict says what is in effect.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
from dataclasses import dataclass
from typing import Callable

PR_SET_TIMERSLACK = 29
MCL_CURRENT, MCL_FUTURE = 1, 2
CONTROLLER_FIFO_PRIORITY = 50   # the control loop ...
EMULATOR_FIFO_PRIORITY = 60     # ... below the emulated drives, which must answer every SYNC it sends


@dataclass(frozen=True)
class RealtimeSettings:
    """The real-time measures a process asks for; ``apply`` grants each only where the kernel permits."""

    timer_slack: bool = True            # 1 ns timer slack: sleeps wake on time
    fifo_priority: int | None = None    # SCHED_FIFO at this priority (None: normal scheduling)
    cpu: int | None = None              # pin to this CPU (None: any)
    lock_memory: bool = False           # mlockall: no page faults in the loop
    freeze_gc: bool = True              # collect and freeze now (the loop runs with the collector off)

    @classmethod
    def controller(cls, cpu: int | None) -> "RealtimeSettings":
        """Everything, for the control loop on ``cpu``."""
        return cls(fifo_priority=CONTROLLER_FIFO_PRIORITY, cpu=cpu, lock_memory=True)

    @classmethod
    def emulator(cls, cpu: int | None) -> "RealtimeSettings":
        """Everything, for the emulated servo packs on ``cpu``."""
        return cls(fifo_priority=EMULATOR_FIFO_PRIORITY, cpu=cpu, lock_memory=True)

    @property
    def privileged(self) -> bool:
        """Asks for SCHED_FIFO (and so the emulator is started with ``--rt`` too)."""
        return self.fifo_priority is not None


def _libc():
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError:
        return None


def all_cpus() -> set[int]:
    """Every online CPU (not just this process's current affinity, which a pinned parent narrows)."""
    try:
        with open("/sys/devices/system/cpu/online") as f:
            spec = f.read().strip()
        cpus: set[int] = set()
        for part in spec.split(","):
            lo, _, hi = part.partition("-")
            cpus.update(range(int(lo), int(hi or lo) + 1))
        return cpus
    except (OSError, ValueError):
        return set(range(os.cpu_count() or 1))


def cpu_split() -> tuple[int | None, int | None]:
    """(controller CPU, emulator CPU): the two highest online CPUs, or (None, None) with fewer than two."""
    cpus = sorted(all_cpus())
    return (cpus[-1], cpus[-2]) if len(cpus) >= 2 else (None, None)


def reset_inherited() -> None:
    """Back to normal scheduling on every CPU: in a child of a real-time parent (it applies its own), and
    in the process itself once its real-time part is over (numpy's BLAS threads, pinned to the one CPU
    of a SCHED_FIFO thread that waits for them, would never run: a livelock)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        pass
    try:
        os.sched_setaffinity(0, all_cpus())
    except OSError:
        pass


def apply(settings: RealtimeSettings) -> dict[str, str]:
    """Apply the measures asked for; return {measure: "on" | "off: reason"}."""
    done: dict[str, str] = {}
    libc = _libc()
    timer_slack, fifo_priority, cpu = settings.timer_slack, settings.fifo_priority, settings.cpu
    lock_memory, freeze_gc = settings.lock_memory, settings.freeze_gc
    if timer_slack:
        if libc is not None and libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0:
            done["timer_slack_1ns"] = "on"
        else:
            done["timer_slack_1ns"] = f"off: prctl failed ({os.strerror(ctypes.get_errno()) if libc else 'no libc'})"
    if fifo_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
            done["sched_fifo"] = f"on (priority {fifo_priority})"
        except (OSError, AttributeError) as exc:
            done["sched_fifo"] = f"off: {getattr(exc, 'strerror', None) or exc}"
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            done["cpu_affinity"] = f"on (cpu {cpu})"
        except OSError as exc:
            done["cpu_affinity"] = f"off: {exc.strerror or exc}"
    if lock_memory:
        if libc is not None and libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            done["mlockall"] = "on"
        else:
            done["mlockall"] = f"off: {os.strerror(ctypes.get_errno()) if libc else 'no libc'}"
    if freeze_gc:
        gc.collect()
        gc.freeze()
        done["gc_freeze"] = "on (collector off inside the loop)"
    return done


def wait_until(target_s: float, clock: Callable[[], float], sleep: Callable[[float], None], spin_s: float) -> float:
    """Sleep until ``spin_s`` before ``target_s`` (on ``clock``), then spin the rest; return the time it
    is when the wait ends (>= ``target_s``). The spin absorbs the wake-up latency of the sleep: the one
    way the scheduler's grid, the benchmark's bare loop and replay wait for a point in time."""
    coarse = target_s - clock() - spin_s
    if coarse > 0:
        sleep(coarse)
    while True:
        now = clock()
        if now >= target_s:
            return now
