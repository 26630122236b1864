"""``motioncard probe``: start the nodes on a bus, run SYNC cycles, report what every node says."""

from __future__ import annotations

import argparse
import json
import sys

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
    """Add ``motioncard probe`` and its options to ``sub`` (the subparsers)."""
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


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard probe`` with its parsed ``args``; the exit status."""
    from driver.bus.config import choose_bus, open_bus
    from motioncard.run.probe import check_probe_settings, probe_machine

    check_probe_settings(args.cycles, args.timeout_s)              # before anything is opened
    machine = load_machine_arg(args)
    choice = choose_bus(args)
    if not args.json:
        print(choice.describe(), file=sys.stderr)
    bus = open_bus(choice)
    try:
        report = probe_machine(bus, machine, choice, args.cycles, args.timeout_s, args.fault_reset)
    finally:
        bus.shutdown()
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        _print(report)
    return 0 if all(n["answered"] for n in report["nodes"]) else 1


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
