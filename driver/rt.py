"""Real-time measures for the control (and emulator) process, each applied only where Linux permits.

``apply(...)`` tries, in order: timer slack of 1 ns (prctl PR_SET_TIMERSLACK: sleeps wake on time
instead of up to 50 us late), SCHED_FIFO at a given priority, CPU affinity, mlockall (no page faults
in the loop), and gc.freeze (the loop itself runs with the collector disabled, see the scheduler).
Each refusal is recorded, never raised; the returned dict says what is in effect.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os

PR_SET_TIMERSLACK = 29
MCL_CURRENT, MCL_FUTURE = 1, 2


def _libc():
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError:
        return None


def apply(*, timer_slack: bool = True, fifo_priority: int | None = None, cpu: int | None = None,
          lock_memory: bool = False, freeze_gc: bool = True) -> dict[str, str]:
    """Apply the measures asked for; return {measure: "on" | "off: reason"}."""
    done: dict[str, str] = {}
    libc = _libc()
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
            allowed = os.sched_getaffinity(0)
            if cpu not in allowed:
                raise OSError(f"cpu {cpu} not in {sorted(allowed)}")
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
