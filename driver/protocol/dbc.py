"""The DBC description of the bus protocol, generated from the codec's own layout.

``driver/protocol/data/motioncard.dbc`` is this module's output (``python -m driver.protocol.dbc > driver/protocol/data/motioncard.dbc``);
a test keeps the two identical and decodes captured traffic with cantools against ``driver.protocol.codec``.
Signals are little-endian (``@1``); ``-`` marks signed fields, and the float64 position is declared
with ``SIG_VALTYPE_ ... : 2``. The layout is written here once; cantools' ``Database`` writes the DBC
syntax.
"""

from __future__ import annotations

import sys
from importlib import resources

from driver.protocol import ids

DBC_NODES = 8          # messages are listed for nodes 1..8 (axes of one machine)

# (name, start bit, length, signed, unit)
_COMMAND = [("dac_code", 0, 32, True, "code"), ("control_word", 32, 16, False, ""), ("cycle", 48, 8, False, ""),
            ("reserved", 56, 8, False, "")]
_FEEDBACK = [("encoder_count", 0, 32, True, "counts"), ("status_word", 32, 16, False, ""),
             ("sync_echo", 48, 8, False, ""), ("consecutive_misses", 56, 8, False, "")]
_POSITION = [("position_mm", 0, 64, True, "mm")]
_COUNTERS = [("malformed_frames", 0, 16, False, ""), ("missed_commands", 16, 16, False, ""),
             ("watchdog_trips", 32, 16, False, ""), ("consecutive_misses", 48, 8, False, ""),
             ("nmt_state", 56, 8, False, "")]
_INPUTS = [("negative_limit", 0, 1, False, ""), ("positive_limit", 1, 1, False, ""), ("home_switch", 2, 1, False, ""),
           ("estop", 3, 1, False, ""), ("index_latch", 8, 32, True, "counts"), ("index_latches", 40, 8, False, ""), ("sync_echo", 48, 8, False, "")]
_EMCY = [("error_code", 0, 16, False, ""), ("error_register", 16, 8, False, ""), ("detail", 24, 8, False, ""),
         ("count", 32, 16, False, ""), ("sync_counter", 48, 8, False, ""), ("reserved", 56, 8, False, "")]
_HEARTBEAT = [("nmt_state", 0, 8, False, "")]
_NMT = [("nmt_command", 0, 8, False, ""), ("nmt_node_id", 8, 8, False, "")]
_SYNC = [("sync_counter", 0, 8, False, "")]

def _range(length: int, signed: bool) -> tuple[int, int]:
    return (-(1 << (length - 1)), (1 << (length - 1)) - 1) if signed else (0, (1 << length) - 1)


def _message(can_id: int, name: str, size: int, sender: str, fields, receivers: list[str], comment: str):
    from cantools.database.can import Message, Signal
    from cantools.database.conversion import BaseConversion
    signals = []
    for sig, start, length, signed, unit in fields:
        is_float = sig == "position_mm"
        lo, hi = (-1e9, 1e9) if is_float else _range(length, signed)
        choices = ({s.value: s.name for s in ids.NmtState} if sig == "nmt_state" else
                   {c.value: c.name for c in ids.NmtCommand} if sig == "nmt_command" else None)
        signals.append(Signal(sig, start, length, byte_order="little_endian", is_signed=signed,
                              conversion=BaseConversion.factory(scale=1, offset=0, choices=choices, is_float=is_float),
                              minimum=lo, maximum=hi, unit=unit, receivers=list(receivers)))
    return Message(can_id, name, size, signals, senders=[sender], comment=comment)


def render() -> str:
    """The DBC text, built as a cantools ``Database`` (cantools, a test dependency, writes the syntax)."""
    from cantools.database.can import Database, Node
    nodes = [f"Node{n}" for n in range(1, DBC_NODES + 1)]
    messages = [
        _message(ids.NMT_ID, "NMT", 2, "Controller", _NMT, nodes,
                 "NMT node control (CiA 301): command, node id (0 = all nodes)"),
        _message(ids.SYNC_ID, "SYNC", 1, "Controller", _SYNC, nodes, "SYNC: starts cycle k; the counter runs 1..240")]
    for n in range(1, DBC_NODES + 1):
        node = f"Node{n}"
        cmd, fb, pos = (ids.cob_id(b, n) for b in (ids.RPDO1_BASE, ids.TPDO1_BASE, ids.TPDO2_BASE))
        cnt, emcy, hb = (ids.cob_id(b, n) for b in (ids.TPDO3_BASE, ids.EMCY_BASE, ids.HEARTBEAT_BASE))
        inputs = ids.cob_id(ids.TPDO4_BASE, n)
        messages += [
            _message(cmd, f"COMMAND_{n}", 8, "Controller", _COMMAND, [node],
                     f"RPDO1 of node {n}: D/A code, control word (bit 0 enable, bit 7 fault reset), cycle it answers"),
            _message(fb, f"FEEDBACK_{n}", 8, node, _FEEDBACK, ["Controller"],
                     f"TPDO1 of node {n}: encoder count latched at SYNC, status word, SYNC counter echo"),
            _message(pos, f"POSITION_{n}", 8, node, _POSITION, ["Controller"],
                     f"TPDO2 of node {n}: exact position (float64 mm), only with encoder quantization off"),
            _message(cnt, f"COUNTERS_{n}", 8, node, _COUNTERS, ["Controller"],
                     f"TPDO3 of node {n}: node counters, sent with each heartbeat while operational"),
            _message(inputs, f"INPUTS_{n}", 7, node, _INPUTS, ["Controller"],
                     f"TPDO4 of node {n} (enabled by SDO): limit and home switches, encoder count at the last "
                     "index pulse, latches counted, SYNC counter echo"),
            _message(emcy, f"EMCY_{n}", 8, node, _EMCY, ["Controller"],
                     f"EMCY of node {n} (CiA 301): 0x8250 watchdog, 0x8210 PDO length, 0x8200 protocol, 0 reset"),
            _message(hb, f"HEARTBEAT_{n}", 1, node, _HEARTBEAT, ["Controller"],
                     f"Heartbeat of node {n}: NMT state (0 = boot-up)")]
    db = Database(messages, [Node("Controller"), *(Node(n) for n in nodes)], version="motioncard 1")
    return db.as_dbc_string().replace("\r\n", "\n")        # cantools writes CRLF; the shipped file is LF


def shipped_text() -> str:
    """The DBC file of the protocol as shipped (driver/protocol/data/motioncard.dbc)."""
    return (resources.files("driver.protocol") / "data" / "motioncard.dbc").read_text(encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(render())
