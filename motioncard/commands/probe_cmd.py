"""``motioncard probe``: start the nodes on a bus, run SYNC cycles, report what every node says."""

from __future__ import annotations

import argparse
import json
import sys
import time

from .common import add_machine_arg, load_machine_arg

HELP = "start the nodes, run SYNC cycles with zero commands, print each node's state, feedback and counters"

EPILOG = """\
Exits 0 when every node of the machine answered every cycle; 1 when a node did not answer (no
heartbeat, or cycles without feedback); 2 on bad arguments. The SYNC-to-all-feedback round trip is
reported as percentiles over the cycles run. The nodes are left in PRE-OPERATIONAL.

examples:
  motioncard probe                          # same default bus as `motioncard emulate`
  motioncard probe -i local -c mc0 --cycles 10000 --json
"""


def add_parser(sub) -> None:
    from driver.bus.config import add_bus_args
    p = sub.add_parser("probe", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_machine_arg(p)
    add_bus_args(p)
    p.add_argument("--cycles", type=int, default=100, help="SYNC cycles to run (default 100)")
    p.add_argument("--timeout-s", type=float, default=0.5,
                   help="how long to wait for a cycle's feedback and for heartbeats (default 0.5 s)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def _percentiles(samples_s: list[float]) -> dict[str, float]:
    if not samples_s:
        return {}
    from driver.analysis.statistics import percentiles
    return {**percentiles(samples_s, ("p50", "p99", "max"), scale=1e6), "n": len(samples_s)}


def run(args: argparse.Namespace) -> int:
    from driver.bus.config import choose_bus, open_bus
    from driver.card.can_backend import CanBackend
    from driver.card.motion_card import FeedbackStatus, MotionCard
    from machine.errors import MotionCardError

    if args.cycles < 1:
        raise MotionCardError(f"--cycles {args.cycles}: must be >= 1")
    if not args.timeout_s > 0:
        raise MotionCardError(f"--timeout-s {args.timeout_s}: must be > 0")
    machine = load_machine_arg(args)
    choice = choose_bus(args)
    if not args.json:
        print(choice.describe(), file=sys.stderr)
    bus = open_bus(choice)
    backend = CanBackend(bus, [a.node_id for a in machine.axes])
    card = MotionCard(backend, machine)
    fresh_cycles = [0] * len(machine.axes)
    rtt: list[float] = []
    try:
        card.service(min(args.timeout_s, 0.3))
        operational = card.bring_up(max(args.timeout_s, 0.3) * 2)    # again and again: a node may boot late
        # by SDO once the nodes are there (a slow one boots late), before any command: no watchdog is armed
        identities = [_identity(backend, i, args.timeout_s) for i in range(len(machine.axes))]
        for n in backend.nodes:
            n.counters = None
        done = 0
        keep_until = time.monotonic() + max(args.timeout_s, 0.3) + 2 * machine.emulator.heartbeat_period_s
        # the requested cycles, then on (zero commands, nothing counted) until every node's counters
        # came with its heartbeat: a pause while a command is held would trip the node's SYNC watchdog
        while done < args.cycles or (any(n.counters is None for n in backend.nodes) and time.monotonic() < keep_until):
            t0 = time.perf_counter()
            card.sync()
            status = card.read_feedback(args.timeout_s)
            if done < args.cycles:
                if status is FeedbackStatus.FRESH:
                    rtt.append(time.perf_counter() - t0)
                for i, f in enumerate(card.fresh):
                    fresh_cycles[i] += f
                done += 1
            for i in range(len(machine.axes)):
                card.write_code(i, 0)
            if done >= args.cycles:
                card.service(0.001)
        report = _report(args.cycles, choice, machine, card, fresh_cycles, rtt, operational)
        for node, identity in zip(report["nodes"], identities):
            node["identity"] = identity
    finally:
        card.stop()
        card.service(0.05)
        bus.shutdown()
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        _print(report)
    return 0 if all(n["answered"] for n in report["nodes"]) else 1


IDENTITY_OBJECTS = (("device_type", 0x1000, 0), ("vendor_id", 0x1018, 1), ("product_code", 0x1018, 2),
                    ("revision", 0x1018, 3), ("serial", 0x1018, 4))


def _identity(backend, axis: int, timeout_s: float) -> dict:
    """Device type, identity, name and TPDO1 mapping by SDO; an object the node lacks is None (real
    drives leave out many), a node without an SDO server says so."""
    from driver.protocol.sdo import SdoAbort

    def read(index, sub):
        try:
            return backend.sdo_upload(axis, index, sub, timeout_s)
        except SdoAbort:
            return None
    first = read(0x1000, 0)
    if first is None:
        return {"sdo": "no answer"}
    out = {"sdo": "ok", "device_type": int.from_bytes(first, "little")}
    for key, index, sub in IDENTITY_OBJECTS[1:]:
        raw = read(index, sub)
        out[key] = None if raw is None else int.from_bytes(raw, "little")
    name = read(0x1008, 0)
    out["name"] = None if name is None else name.decode("latin-1").rstrip("\0")
    count = read(0x1A00, 0)
    mapping = [read(0x1A00, k) for k in range(1, count[0] + 1)] if count else []
    out["tpdo1_mapping"] = [f"0x{int.from_bytes(m, 'little'):08X}" for m in mapping if m is not None]
    return out


def _report(cycles, choice, machine, card, fresh_cycles, rtt, operational) -> dict:
    from driver.protocol.ids import StatusWord
    report = {"bus": {"interface": choice.interface, "channel": choice.channel}, "cycles": cycles,
              "operational": operational, "rtt_us": _percentiles(rtt), "nodes": []}
    for i, ax in enumerate(machine.axes):
        node = card.node(i)
        fb = card.backend.feedback[i]
        counters = node.counters
        report["nodes"].append({
            "axis": ax.name, "node_id": node.node_id,
            "answered": node.state is not None and fresh_cycles[i] == cycles,
            "state": node.state.name if node.state is not None else "NO HEARTBEAT",
            "fresh_cycles": fresh_cycles[i], "count": card.counts[i], "position_mm": card.position_mm[i],
            "status": [s.name for s in StatusWord if s.value and fb.status & s.value],
            "boot_count": node.boot_count, "emcy_count": node.emcy_count,
            "counters": None if counters is None else dict(zip(
                ("malformed", "missed_commands", "watchdog_trips", "consecutive_misses", "state"), counters)),
        })
    return report


def _print(report: dict) -> None:
    r = report["rtt_us"]
    bus = report["bus"]
    cycles = report["cycles"]
    print(f"{cycles} cycles on {bus['interface']}:{bus['channel']}; SYNC-to-all-feedback round trip "
          + (f"p50 {r['p50']:.0f} us, p99 {r['p99']:.0f} us, max {r['max']:.0f} us" if r else "n/a"))
    for n in report["nodes"]:
        c = n["counters"]
        print(f"node {n['node_id']} (axis {n['axis']}): {n['state']}, feedback {n['fresh_cycles']}/{cycles} "
              f"cycles, count {n['count']} ({n['position_mm']:.4f} mm), status {'|'.join(n['status']) or 'none'}"
              + (f", malformed {c['malformed']}, missed {c['missed_commands']}, trips {c['watchdog_trips']}"
                 if c else ", no counters received")
              + ("" if n["answered"] else "  <-- DID NOT ANSWER"))
        ident = n.get("identity", {})
        if ident.get("sdo") == "ok":
            def hx(v):
                return "-" if v is None else f"0x{v:08X}"
            print(f"  identity: device type {hx(ident['device_type'])}, vendor {hx(ident['vendor_id'])}, product "
                  f"{hx(ident['product_code'])}, revision {hx(ident['revision'])}, serial {ident['serial']}; "
                  f"{ident['name'] or 'no name'}; TPDO1 maps {', '.join(ident['tpdo1_mapping']) or 'nothing'}")
        elif ident:
            print("  identity: no SDO answer (a node without an SDO server)")
