"""The probe procedure behind ``motioncard probe``: identify a machine's nodes by SDO, pick and configure
the backend they call for, start them, run SYNC cycles with zero commands and report what every node
says (identity, mapping, NMT state, feedback, counters, and what the machine needs before it can move).

``probe_machine`` works on an open bus and never enables a drive; the command parses its flags, opens
the bus and prints the report.
"""

from __future__ import annotations

import time

from driver.bus.config import BusChoice
from driver.card.can_backend import CanBackend
from driver.card.cia402_backend import Cia402Backend
from driver.card.motion_card import FeedbackStatus, MotionCard
from machine.errors import MotionCardError
from machine.model import Machine, Profile
from motioncard.run.runner import watchdog_ms


def check_probe_settings(cycles: int, timeout_s: float) -> None:
    """A one-line error for a cycle count below 1 or a timeout that is not positive (s)."""
    if cycles < 1:
        raise MotionCardError(f"--cycles {cycles}: must be >= 1")
    if not timeout_s > 0:
        raise MotionCardError(f"--timeout-s {timeout_s}: must be > 0")


def probe_machine(bus, machine: Machine, choice: BusChoice, cycles: int, timeout_s: float,
                  fault_reset: bool = False) -> dict:
    """Probe ``machine``'s nodes on ``bus`` (``choice`` is how it was chosen, for the report) over
    ``cycles`` SYNC cycles, waiting ``timeout_s`` for each answer; ``fault_reset`` sends a fault reset
    with the first cycle. The report, as ``motioncard probe --json`` prints it; the nodes are left in
    PRE-OPERATIONAL."""
    check_probe_settings(cycles, timeout_s)
    node_ids = [a.node_id for a in machine.axes]
    card = None
    try:
        # by SDO, in PRE-OPERATIONAL, before any command (no watchdog armed); a slow node boots late
        scout = CanBackend(bus, node_ids)
        MotionCard(scout, machine).service(min(timeout_s, 0.3))
        identities = _identities(scout, timeout_s, time.monotonic() + max(timeout_s, 0.3) * 2)
        backend = _backend_for(bus, machine, identities, timeout_s)
        for axis, identity in enumerate(identities):
            if identity.get("sdo") == "ok":
                identity["mapping"] = _mappings(backend, axis, timeout_s)
        card = MotionCard(backend, machine)
        fresh_cycles = [0] * len(machine.axes)
        rtt: list[float] = []
        operational = card.bring_up(max(timeout_s, 0.3) * 2)    # again and again: a node may boot late
        for n in backend.nodes:
            n.counters = None
        if fault_reset:
            card.fault_reset()                        # a rising FAULT_RESET with the first cycle's commands
        done = 0
        keep_until = time.monotonic() + max(timeout_s, 0.3) + 2 * machine.emulator.heartbeat_period_s
        # the requested cycles, then on (zero commands, nothing counted) until every card node's counters
        # came with its heartbeat: a pause while a command is held would trip the node's SYNC watchdog
        wants_counters = type(backend) is CanBackend          # card nodes send them; drives and I/O do not
        while done < cycles or (wants_counters and any(n.counters is None for n in backend.nodes)
                                and time.monotonic() < keep_until):
            t0 = time.perf_counter()
            card.sync()
            status = card.read_feedback(timeout_s)
            if done < cycles:
                if status is FeedbackStatus.FRESH:
                    rtt.append(time.perf_counter() - t0)
                for i, f in enumerate(card.fresh):
                    fresh_cycles[i] += f
                done += 1
            for i in range(len(machine.axes)):
                card.write_code(i, 0)
            if done >= cycles:
                card.service(0.001)
        report = _report(cycles, choice, machine, card, fresh_cycles, rtt, operational)
        for node, identity in zip(report["nodes"], identities):
            node["identity"] = identity
    finally:
        if card is not None:
            card.stop()
            card.service(0.05)
    return report


def _percentiles(samples_s: list[float]) -> dict[str, float]:
    if not samples_s:
        return {}
    from driver.analysis.statistics import percentiles
    return {**percentiles(samples_s, ("p50", "p99", "max"), scale=1e6), "n": len(samples_s)}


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
    node_ids = [a.node_id for a in machine.axes]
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
