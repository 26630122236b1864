"""``motioncard probe``: start the nodes on a bus, run SYNC cycles, report what every node says."""

from __future__ import annotations

import argparse
import json
import sys
import time

from .common import add_machine_arg, load_machine_arg

HELP = ("identify the nodes by SDO, start them, run SYNC cycles with zero commands, print each node's "
        "identity, mapping, state, feedback and counters")

EPILOG = """\
First each node's device type (0x1000), identity (0x1018), name (0x1008) and SYNC counter overflow
(0x1019) are read by SDO. The device types pick the backend: CiA 402 drives (0x1000 low word
0x0192) are configured for cyclic synchronous velocity as a run would configure them (RPDO1 0x6040
+ 0x60FF, TPDO1 0x6041 + 0x6064, mode 9), card nodes keep their layout; RPDO1 and TPDO1 are printed
as the node has them. Then the nodes are started and the cycles run with zero commands, outputs disabled
(a drive goes to READY TO SWITCH ON and no further: probe never enables a drive).

What the machine needs before it can move is reported too ("needs"): a pressed E-stop, an axis on
a limit switch (and the direction to jog it off), a drive fault (the last EMCY; CiA 402: 0x603F).
`--fault-reset` sends a fault reset with the first cycle (the driver never resets a fault unasked);
`motioncard status` is the same command.

Exits 0 when every node of the machine answered every cycle; 1 when a node did not answer (no
heartbeat, or cycles without feedback); 2 on bad arguments. The SYNC-to-all-feedback round trip is
reported as percentiles over the cycles run. The nodes are left in PRE-OPERATIONAL.

examples:
  motioncard probe                          # same default bus as `motioncard emulate`
  motioncard probe -i local -c mc0 --cycles 10000 --json
"""


def add_parser(sub) -> None:
    from driver.bus.config import add_bus_args
    p = sub.add_parser("probe", aliases=["status"], help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_machine_arg(p)
    add_bus_args(p)
    p.add_argument("--cycles", type=int, default=100, help="SYNC cycles to run (default 100)")
    p.add_argument("--timeout-s", type=float, default=0.5,
                   help="how long to wait for a cycle's feedback and for heartbeats (default 0.5 s)")
    p.add_argument("--fault-reset", action="store_true",
                   help="reset the nodes' faults (watchdog trip, drive fault) with the first cycle")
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
    from driver.card.cia402_backend import Cia402Backend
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
    node_ids = [a.node_id for a in machine.axes]
    card = None
    try:
        # by SDO, in PRE-OPERATIONAL, before any command (no watchdog armed); a slow node boots late
        scout = CanBackend(bus, node_ids)
        MotionCard(scout, machine).service(min(args.timeout_s, 0.3))
        identities = _identities(scout, args.timeout_s, time.monotonic() + max(args.timeout_s, 0.3) * 2)
        backend = _backend_for(bus, machine, identities, args.timeout_s)
        for axis, identity in enumerate(identities):
            if identity.get("sdo") == "ok":
                identity["mapping"] = _mappings(backend, axis, args.timeout_s)
        card = MotionCard(backend, machine)
        fresh_cycles = [0] * len(machine.axes)
        rtt: list[float] = []
        operational = card.bring_up(max(args.timeout_s, 0.3) * 2)    # again and again: a node may boot late
        for n in backend.nodes:
            n.counters = None
        if args.fault_reset:
            card.fault_reset()                        # a rising FAULT_RESET with the first cycle's commands
        done = 0
        keep_until = time.monotonic() + max(args.timeout_s, 0.3) + 2 * machine.emulator.heartbeat_period_s
        # the requested cycles, then on (zero commands, nothing counted) until every card node's counters
        # came with its heartbeat: a pause while a command is held would trip the node's SYNC watchdog
        wants_counters = type(backend) is CanBackend          # card nodes send them; drives and I/O do not
        while done < args.cycles or (wants_counters and any(n.counters is None for n in backend.nodes)
                                     and time.monotonic() < keep_until):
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
        if card is not None:
            card.stop()
            card.service(0.05)
        bus.shutdown()
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        _print(report)
    return 0 if all(n["answered"] for n in report["nodes"]) else 1


def _identities(backend, timeout_s: float, deadline: float) -> list[dict]:
    """Each node's identity (``driver.card.configuration.read_identity``) and name (0x1008), asked
    again until ``deadline`` while a node does not answer (it may boot late)."""
    from driver.card.configuration import read_identity
    from driver.protocol.sdo import SdoAbort
    out: list[dict | None] = [None] * len(backend.node_ids)
    while True:
        for axis in range(len(out)):
            if out[axis] is None:
                out[axis] = read_identity(backend, axis, timeout_s)
        if all(out) or time.monotonic() >= deadline:
            break
    for axis, info in enumerate(out):
        if info:
            try:
                name = backend.sdo_upload(axis, 0x1008, 0, timeout_s)
            except SdoAbort:
                name = None
            info["name"] = None if name is None else name.decode("latin-1").rstrip("\0")
    return [dict(i, sdo="ok") if i else {"sdo": "no answer"} for i in out]


def _backend_for(bus, machine, identities: list[dict], timeout_s: float):
    """The backend the device types call for: CiA 402 drives are configured by SDO for CSV (as a
    run does); card nodes, and nodes that do not answer SDO, get the card backend (beside drives:
    as the card axes of a mixed machine)."""
    from driver.card.can_backend import CanBackend
    from driver.card.cia402_backend import Cia402Backend
    from motioncard.runner import watchdog_ms
    node_ids = [a.node_id for a in machine.axes]
    from machine.model import Profile
    if any(a.profile is Profile.CIA406 for a in machine.axes):      # a CiA 401 module and CiA 406 encoders (and others)
        from driver.card.io_backend import IoBackend
        backend = IoBackend(bus, machine)
        backend.prepare(time.monotonic() + max(timeout_s, 0.3) * 2, watchdog_ms(machine))
        return backend
    drives = [i.get("profile") is Profile.CIA402 for i in identities]
    if any(drives):
        backend = Cia402Backend(bus, node_ids, period_s=machine.period_s, drives=drives)
        backend.prepare(time.monotonic() + max(timeout_s, 0.3) * 2, watchdog_ms(machine))
        drive_identities = [i for i, d in zip(identities, drives) if d]
        for identity, configured in zip(drive_identities, backend.identities):
            identity["not_set"] = configured["skipped"]
        return backend
    return CanBackend(bus, node_ids)


def _mappings(backend, axis: int, timeout_s: float) -> dict:
    """RPDO1 and TPDO1 of the node as it is configured now (COB-ID, type, mapped objects)."""
    from driver.card.configuration import read_mapping
    from driver.protocol.sdo import SdoAbort
    out = {}
    for name, comm in (("rpdo1", 0x1400), ("tpdo1", 0x1800)):
        try:
            out[name] = read_mapping(backend, axis, comm, timeout_s)
        except SdoAbort as e:
            out[name] = {"error": str(e)}
    return out


def _report(cycles, choice, machine, card, fresh_cycles, rtt, operational) -> dict:
    from driver.control.homing import read_homed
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
            "drive_state": _drive_state(card.backend, i),
            "counters": None if counters is None else dict(zip(
                ("malformed", "missed_commands", "watchdog_trips", "consecutive_misses", "state"), counters)),
            "inputs": sorted(card.backend.active_inputs[i]),
            "last_emcy": None if node.last_emcy is None else f"0x{node.last_emcy[0]:04X}",
            "faulted": bool(fb.status & StatusWord.FAULT),
            "homed": read_homed(card.backend, i),      # 0x2019; None: the node cannot say
        })
        if report["nodes"][-1]["faulted"] and node.last_emcy is None:    # the EMCY came before this probe
            report["nodes"][-1]["last_emcy"] = _newest_error(card.backend, i)
        report["nodes"][-1]["needs"] = needs(ax.name, report["nodes"][-1], machine.require_homing)
    return report


def _newest_error(backend, axis: int) -> str | None:
    """The newest entry of the node's error history (0x1003:1, its low 16 bits the EMCY code), or None."""
    from driver.card.configuration import u32
    from driver.protocol.sdo import SdoAbort
    try:
        data = backend.sdo_upload(axis, 0x1003, 1, 0.3)
    except SdoAbort:
        return None
    return f"0x{u32(data) & 0xFFFF:04X}" if data else None


def needs(axis: str, node: dict, require_homing: bool = False) -> list[str]:
    """What the node needs before the machine can move, as a user would do it."""
    out = []
    if require_homing and not node.get("homed"):
        out.append(f"home axis {axis} (require_homing): motioncard home --attach")
    for name in node["inputs"]:
        if name == "estop":
            out.append("release the E-stop")
        elif name in ("negative_limit", "positive_limit"):
            sign = "+" if name == "negative_limit" else "-"
            out.append(f"jog axis {axis} off its {name.replace('_', ' ')} switch: motioncard jog {axis} --by {sign}1 "
                       "--attach (only away from the switch)")
        else:
            out.append(f"jog axis {axis} off the limit switch its drive reported")
    if node["faulted"]:
        out.append(f"reset the fault{' (EMCY ' + node['last_emcy'] + ')' if node['last_emcy'] else ''}: "
                   "motioncard probe --fault-reset")
    return out


def _drive_state(backend, axis: int) -> str | None:
    """The CiA 402 power state the drive's statusword says (None for a card node)."""
    states = getattr(backend, "drive_states", None)
    if states is None or not backend.drives[axis]:
        return None
    return states[axis].name if states[axis] is not None else "UNKNOWN"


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
                 if c else ("" if n["drive_state"] else ", no counters received"))
              + (f", drive {n['drive_state']}" if n["drive_state"] else "")
              + {True: ", homed", False: ", not homed", None: ""}[n["homed"]]
              + ("" if n["answered"] else "  <-- DID NOT ANSWER"))
        for need in n["needs"]:
            print(f"  needs: {need}")
        ident = n.get("identity", {})
        if ident.get("sdo") == "ok":
            def hx(v):
                return "-" if v is None else f"0x{v:08X}"
            print(f"  identity: device type {hx(ident['device_type'])} ({ident['profile'] or 'unknown profile'}), "
                  f"vendor {hx(ident['vendor_id'])}, product {hx(ident['product_code'])}, revision "
                  f"{hx(ident['revision'])}, serial {ident['serial']}; {ident['name'] or 'no name'}; SYNC "
                  f"{'with' if ident['sync_counter_overflow'] else 'without'} counter")
            for name, m in ident.get("mapping", {}).items():
                if m is None or "error" in m:
                    print(f"  {name.upper()}: {'absent' if m is None else m['error']}")
                else:
                    print(f"  {name.upper()}: COB-ID 0x{m['cob_id']:03X}{'' if m['valid'] else ' (not valid)'}, "
                          f"type {m['transmission']}, maps {', '.join(m['objects']) or 'nothing'}")
            if ident.get("not_set"):
                print(f"  not set (optional, the drive lacks them): {', '.join(ident['not_set'])}")
        elif ident:
            print("  identity: no SDO answer (a node without an SDO server)")
