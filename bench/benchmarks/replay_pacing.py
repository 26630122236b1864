"""Replay pacing: python-can's ``MessageSync`` against ``driver.analysis.replay.replay_to_bus``.

Both pace the same 1000 frames, 1 ms apart; the lateness of every frame against its due time is
measured in the same run, three times each, alternating. Prints median / p99 / max in microseconds
per run. It is why ``motioncard replay --to-bus`` keeps its own pacing loop (see ``replay_to_bus``).

    .venv/bin/python bench/benchmarks/replay_pacing.py
"""

from __future__ import annotations

import statistics
import time

import can

from driver.analysis.replay import replay_to_bus

N, GAP_S = 1000, 1e-3


def _frames() -> list[tuple[int, can.Message]]:
    return [(int(k * GAP_S * 1e9), can.Message(timestamp=k * GAP_S, arbitration_id=0x80, data=[k % 240 + 1],
                                               is_extended_id=False)) for k in range(N)]


def message_sync_lateness_s() -> list[float]:
    late, start = [], None
    with can.Bus(interface="virtual", channel="replay-pacing") as bus:
        for msg in can.MessageSync([m for _, m in _frames()], timestamps=True):
            now = time.perf_counter()
            start = now if start is None else start
            late.append(now - (start + msg.timestamp))
            bus.send(msg)
    return late


class _SendTimes:
    def __init__(self) -> None:
        self.t: list[float] = []

    def send(self, msg: can.Message) -> None:
        self.t.append(time.perf_counter())


def replay_lateness_s() -> list[float]:
    bus, first = _SendTimes(), []

    def clock() -> float:
        t = time.perf_counter()
        if not first:
            first.append(t)
        return t
    replay_to_bus(_frames(), bus, clock=clock)
    start = first[0] + 0.01                      # replay_to_bus starts 10 ms after its first clock read
    return [t - (start + k * GAP_S) for k, t in enumerate(bus.t)]


def main() -> None:
    runs: dict[str, list[tuple[float, float, float]]] = {"MessageSync": [], "replay_to_bus": []}
    for _ in range(3):
        for name, measure in (("MessageSync", message_sync_lateness_s), ("replay_to_bus", replay_lateness_s)):
            late = sorted(measure())
            runs[name].append((statistics.median(late) * 1e6, late[int(0.99 * len(late))] * 1e6, late[-1] * 1e6))
    for name, rows in runs.items():
        print(f"{name:>14}: median / p99 / max lateness, us, per run:",
              ", ".join(f"{a:.1f} / {b:.1f} / {c:.1f}" for a, b, c in rows))


if __name__ == "__main__":
    main()
