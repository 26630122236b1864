"""``motioncard bench --live``: what serving a run live costs the run, with the worst viewer there is.

Four variants of the same real-time run (case circles, the emulator a separate process on the
local bus, MCAP logging on), interleaved over ``repeats`` rounds (the order turns each round, so a
drift of the shared host does not favour one):
* ``off``: no live view;
* ``serving``: ``--live`` (100 Hz per topic) with no viewer;
* ``stalled``: ``--live`` (100 Hz per topic) and a viewer (motioncard/viewer/stalled.py, another
  process) that subscribes to every topic and then reads nothing for ``stall_s``;
* ``stalled_full``: the same at the full tick rate and with /can (``--live-rate 1000 --live-can``),
  ten times the messages and the raw frames: the stress case.
Per variant: the medians over the rounds of each run's lateness percentiles and its misses; their
ratios to ``off``, and the median over the rounds of each round's own ratio (a host that is busier
in one round than the next weighs on both runs of that round); and the log's check: every tick of every run in its MCAP
file (/axis/x and /timing one message per tick, none lost by the writer).
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np
from mcap.reader import make_reader

from driver.bus.config import choose_bus
from driver.card import realtime as rt
from driver.control.cases import Case
from driver.control.scheduler import Mode
from driver.recording.live_spec import LiveSpec
from machine.model import Machine
from motioncard.bench.realtime import BENCH_SYNC_TIMEOUT_S, _traj_for, realtime_summary
from motioncard.run.runner import RunSpec, private_channel, run_case

VARIANTS = ("off", "serving", "stalled", "stalled_full")
STALLED = ("stalled", "stalled_full")
STALL_S = 10.0
VIEWER_CONNECT_S = 120.0


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def topic_counts(path: Path) -> dict[str, int]:
    """How many messages each topic of the MCAP file ``path`` holds."""
    out: dict[str, int] = {}
    with open(path, "rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            out[channel.topic] = out.get(channel.topic, 0) + 1
    return out


def _one_run(variant: str, machine: Machine, doc: dict, seconds: float, case: Case, realtime, emulator_cpu,
             sync_timeout_s: float, log_path: Path, stall_s: float) -> dict[str, Any]:
    live, viewer = None, None
    if variant != "off":
        port = free_port()
        full, stalled = variant == "stalled_full", variant in STALLED
        live = LiveSpec(port=port, rate_hz=1.0 / machine.period_s if full else 100.0, can=full,
                        wait_s=VIEWER_CONNECT_S if stalled else 0.0)
        if stalled:
            viewer = subprocess.Popen([sys.executable, "-m", "motioncard.viewer.stalled", f"ws://127.0.0.1:{port}",
                                       "--stall-s", f"{stall_s:g}", "--connect-s", f"{VIEWER_CONNECT_S:g}"],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    spec = RunSpec(case=case, trajectory=_traj_for(machine, seconds), mode=Mode.REALTIME, log_path=log_path,
                   realtime=realtime, emulator_cpu=emulator_cpu, label=f"bench live {variant}",
                   emulator_args=["--sync-timeout-ms", f"{sync_timeout_s * 1e3:g}"], live=live)
    try:
        outcome = run_case(spec, machine, doc, private_channel(choose_bus(None, interface="local"), False),
                           lambda: False, {"bench": f"live-{variant}"})
    finally:
        viewer_said = []
        if viewer is not None:
            out, _ = viewer.communicate(timeout=stall_s + VIEWER_CONNECT_S + 30)
            viewer_said = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    summary = realtime_summary(outcome.result, machine.period_s)
    counts = topic_counts(log_path)
    ticks = outcome.result.ticks
    summary["log"] = {"ticks": ticks, "axis_x_messages": counts.get("/axis/x", 0), "timing_messages": counts.get("/timing", 0),
                      "lost_ticks": outcome.log_stats.get("lost_ticks", 0), "lost_frames": outcome.log_stats.get("lost_frames", 0),
                      "complete": counts.get("/axis/x", 0) == ticks == counts.get("/timing", 0)
                      and not outcome.log_stats.get("lost_ticks") and not outcome.log_stats.get("lost_frames"),
                      "live_sent": outcome.log_stats.get("live_sent", 0)}
    if viewer is not None:
        summary["viewer"] = {"subscribed": len(viewer_said[0]["subscribed"]) if viewer_said else 0,
                             "stalled_s": viewer_said[1]["stalled_s"] if len(viewer_said) > 1 else 0.0,
                             "exit": viewer.returncode}
    return summary


def live_bench(machine: Machine, doc: dict, seconds: float, case: Case = Case.C, fifo: bool = True, repeats: int = 3,
               progress: Callable[[str], None] = lambda s: None, sync_timeout_s: float = BENCH_SYNC_TIMEOUT_S,
               workdir: Path | None = None, stall_s: float = STALL_S) -> dict[str, Any]:
    """``motioncard bench --live``: real-time runs of ``seconds`` of ``case`` without and with the live
    view (and its viewers), ``repeats`` times each, and what the view costs the loop.
    """
    tmp = workdir or Path(tempfile.mkdtemp(prefix="motioncard-bench-live-"))
    ctl_cpu, emu_cpu = rt.cpu_split() if fifo else (None, None)
    realtime = rt.RealtimeSettings.controller(ctl_cpu) if fifo else rt.RealtimeSettings()
    runs: dict[str, list[dict]] = {v: [] for v in VARIANTS}
    for r in range(repeats):
        order = VARIANTS if r % 2 == 0 else VARIANTS[::-1]
        for variant in order:
            progress(f"round {r + 1}/{repeats}: real-time run, {seconds:g} s, live {variant}")
            runs[variant].append(_one_run(variant, machine, doc, seconds, case, realtime, emu_cpu, sync_timeout_s,
                                          tmp / f"live-{variant}-{r + 1}.mcap", stall_s))
    rt.reset_inherited()

    def median(variant: str, key: str, sub: str | None = None) -> float:
        vals = [run[key][sub] if sub else run[key] for run in runs[variant]]
        return float(np.median(vals))
    keys = ("p50", "p99", "p999", "max")
    per_variant = {v: {"lateness_us": {k: median(v, "lateness_us", k) for k in keys},
                       "late_500us_fraction": median(v, "late_500us_fraction"),
                       "missed_deadlines": int(sum(run["missed_deadlines"] for run in runs[v])),
                       "status": sorted({run["status"] for run in runs[v]}),
                       "log_complete": all(run["log"]["complete"] for run in runs[v]),
                       "live_sent": int(sum(run["log"]["live_sent"] for run in runs[v]))}
                   for v in VARIANTS}
    base = per_variant["off"]["lateness_us"]
    ratios = {v: {k: per_variant[v]["lateness_us"][k] / base[k] if base[k] else float("nan") for k in keys}
              for v in VARIANTS[1:]}

    def paired(v: str, k: str) -> float:              # each round against the run without, in that same round
        r = [run["lateness_us"][k] / off["lateness_us"][k] for run, off in zip(runs[v], runs["off"]) if off["lateness_us"][k]]
        return float(np.median(r)) if r else float("nan")
    paired_ratios = {v: {k: paired(v, k) for k in ("p99", "p999", "max")} for v in VARIANTS[1:]}
    return {"variants": per_variant, "ratio_to_off": ratios, "paired_ratio_to_off": paired_ratios, "runs": runs, "repeats": repeats, "seconds": seconds,
            "stall_s": stall_s, "case": case.value, "axes": len(machine.axes), "logs": str(tmp),
            "viewer": [run.get("viewer") for v in STALLED for run in runs[v]]}
