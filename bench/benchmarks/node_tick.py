"""Instructions per cycle on the emulator side (valgrind callgrind): the nodes' per-SYNC path.

One cycle is what ``motioncard emulate`` does for every 1 ms tick: route the SYNC to every node
(step the plant, send the feedback), route each axis's command, poll the timers. The bus is a
null one (frames counted, not sent), so the figure is the node code, not the bus. Two cycle
counts are run and differenced, which cancels start-up. ``--profile cia402`` measures the CiA 402
drive (its default mapping: RPDO 0x6040 + 0x60FF, TPDO 0x6041 + 0x6064) in CSV; ``--modes`` in
other modes too, each axis moving all the time (CSP and IP a ramp of targets in RPDO1 remapped to
0x6040 + 0x607A / 0x60C1:1, PP a long move in its cruise, PV a velocity, homing an index search),
printed with the ratio to CSV measured in the same run. With ``--baseline-tree DIR``
the card profile is measured for an older checkout too (``git worktree add /tmp/base <commit>``).

    .venv/bin/python bench/benchmarks/node_tick.py
    .venv/bin/python bench/benchmarks/node_tick.py --profile cia402
    .venv/bin/python bench/benchmarks/node_tick.py --profile cia402 --modes csv,pp,pv,hm,ip,csp
    git worktree add /tmp/base c7deb62 && .venv/bin/python bench/benchmarks/node_tick.py --baseline-tree /tmp/base
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

SCRIPT = r'''
import struct, sys
sys.path.insert(0, sys.argv[2])
import can
from machine.model import load_machine
from driver.protocol import codec, ids
from emulator.server import Emulator


class NullBus(can.BusABC):
    def __init__(self):
        self.channel_info = "null"
        self.sent = 0
        super().__init__(channel="null")

    def send(self, msg, timeout=None):
        self.sent += 1

    def _recv_internal(self, timeout):
        return None, False


m = load_machine()
profile = sys.argv[3]
mode = sys.argv[4] if len(sys.argv) > 4 else "csv"
if profile == "cia402":
    from machine.overrides import with_overrides
    m = with_overrides(m, {f"axes.{a.name}.profile": "cia402" for a in m.axes})
t = [0.0]
emu = Emulator(NullBus(), m, clock=lambda: t[0])
MODES = {"csv": (9, None), "pp": (1, None), "pv": (3, None), "hm": (6, None), "ip": (7, 0x60C10120),
         "csp": (8, 0x607A0020)}
if profile == "cia402":
    number, target = MODES[mode]
    for node in emu.nodes:
        node.sdo_write(0x6060, 0, number)
        if target:                                          # RPDO1 = controlword + the mode's target
            cob = ids.RPDO1_BASE + node.node_id
            for index, sub, value in ((0x1400, 1, 0x80000000 | cob), (0x1600, 0, 0), (0x1600, 2, target),
                                      (0x1600, 0, 2), (0x1400, 1, cob)):
                assert node.sdo_write(index, sub, value) is None
        if mode == "pp":
            node.sdo_write(0x607A, 0, 2**31 - 1)            # far: the whole run is the move's cruise
            node.sdo_write(0x607D, 2, 2**31 - 1)
        if mode == "hm":
            node.sdo_write(0x6098, 0, 34)
            node.sdo_write(0x6099, 2, 2000)
emu.handle(can.Message(arbitration_id=0, data=codec.encode_nmt(ids.NmtCommand.START, 0), is_extended_id=False), 0.0)
ticks = int(sys.argv[1])
sync = can.Message(arbitration_id=ids.SYNC_ID, data=b"\x01", is_extended_id=False)
commands = [can.Message(arbitration_id=ids.RPDO1_BASE + a.node_id, is_extended_id=False) for a in m.axes]
counter = 0
for k in range(ticks):
    counter = ids.next_sync_counter(counter)
    t[0] += m.period_s
    sync.data = bytes([counter])
    emu.handle(sync, t[0])
    for i, msg in enumerate(commands):
        if profile == "cia402":
            control = 0x0F if k > 3 else (6, 7, 15, 15)[k]
            if mode in ("pp", "hm", "ip") and k > 4:
                control |= 0x10                              # new set-point / start homing / interpolate
            value = 1000 * (i + 1) if mode in ("csv", "pv") else (k * 10 * (i + 1) if mode in ("csp", "ip") else 0)
            msg.data = struct.pack("<Hi", control, value)
        else:
            msg.data = codec.encode_command(100 * (i + 1), 1, counter)
        emu.handle(msg, t[0])
    emu.poll_timers(t[0])
print("TICKS", ticks, "SENT", emu.bus.sent)
'''


def count(tree: Path, ticks: int, profile: str, mode: str = "csv") -> tuple[int, int]:
    out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, "-c",
                          SCRIPT, str(ticks), str(tree), profile, mode], capture_output=True, text=True, cwd="/tmp")
    if out.returncode:
        raise SystemExit(out.stderr[-2000:])
    return int(re.search(r"TICKS (\d+)", out.stdout).group(1)), int(re.search(r"Collected : (\d+)", out.stderr).group(1))


def per_tick(tree: Path, profile: str, mode: str = "csv") -> float:
    t1, i1 = count(tree, 1000, profile, mode)
    t2, i2 = count(tree, 3000, profile, mode)
    return (i2 - i1) / (t2 - t1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--profile", choices=("card", "cia402"), default="card")
    p.add_argument("--baseline-tree", type=Path, help="an older checkout to measure the same way (card profile)")
    p.add_argument("--modes", default="", help="cia402: comma-separated modes of operation to measure "
                                               "(csv, pp, pv, hm, ip, csp), each with its ratio to csv")
    args = p.parse_args()
    here = Path(__file__).resolve().parents[2]
    if args.modes:
        if args.profile != "cia402":
            p.error("--modes needs --profile cia402")
        csv = per_tick(here, "cia402", "csv")
        for mode in args.modes.split(","):
            value = csv if mode == "csv" else per_tick(here, "cia402", mode)
            print(f"cia402 {mode:4s} {value:8.0f} instructions per cycle (two axes)  {value / csv:.2f} x csv")
        return
    print(f"this tree ({args.profile}): {per_tick(here, args.profile):.0f} instructions per cycle")
    if args.baseline_tree:
        print(f"baseline (card):  {per_tick(args.baseline_tree, 'card'):.0f} instructions per cycle")


if __name__ == "__main__":
    main()
