"""The DBC description of the bus protocol, generated from the codec's own layout.

``driver/protocol/data/motioncard.dbc`` is this module's output (``python -m driver.protocol.codec.dbc > driver/protocol/data/motioncard.dbc``);
a test keeps the two identical and decodes captured traffic with cantools against ``driver.protocol.codec``.
Signals are little-endian (``@1``); ``-`` marks signed fields, and the float64 position is declared
with ``SIG_VALTYPE_ ... : 2``.
"""

from __future__ import annotations

import sys
from importlib import resources

from driver.protocol import ids

DBC_NODES = 8          # messages are listed for nodes 1..8 (axes of one machine)

# (name, start bit, length, signed, unit, minimum, maximum)
_COMMAND = [("dac_code", 0, 32, True, "code"), ("control_word", 32, 16, False, ""), ("cycle", 48, 8, False, ""),
            ("reserved", 56, 8, False, "")]
_FEEDBACK = [("encoder_count", 0, 32, True, "counts"), ("status_word", 32, 16, False, ""),
             ("sync_echo", 48, 8, False, ""), ("consecutive_misses", 56, 8, False, "")]
_POSITION = [("position_mm", 0, 64, True, "mm")]
_COUNTERS = [("malformed_frames", 0, 16, False, ""), ("missed_commands", 16, 16, False, ""),
             ("watchdog_trips", 32, 16, False, ""), ("consecutive_misses", 48, 8, False, ""),
             ("nmt_state", 56, 8, False, "")]
_EMCY = [("error_code", 0, 16, False, ""), ("error_register", 16, 8, False, ""), ("detail", 24, 8, False, ""),
         ("count", 32, 16, False, ""), ("sync_counter", 48, 8, False, ""), ("reserved", 56, 8, False, "")]
_HEARTBEAT = [("nmt_state", 0, 8, False, "")]
_NMT = [("nmt_command", 0, 8, False, ""), ("nmt_node_id", 8, 8, False, "")]
_SYNC = [("sync_counter", 0, 8, False, "")]

_STATE_VALUES = " ".join(f'{s.value} "{s.name}"' for s in ids.NmtState)
_NMT_VALUES = " ".join(f'{c.value} "{c.name}"' for c in ids.NmtCommand)


def _range(length: int, signed: bool) -> tuple[int, int]:
    return (-(1 << (length - 1)), (1 << (length - 1)) - 1) if signed else (0, (1 << length) - 1)


def _message(can_id: int, name: str, size: int, sender: str, signals, receivers: str) -> list[str]:
    out = [f"BO_ {can_id} {name}: {size} {sender}"]
    for sig, start, length, signed, unit in signals:
        lo, hi = _range(length, signed)
        if sig == "position_mm":
            lo, hi = -1e9, 1e9
        out.append(f' SG_ {sig} : {start}|{length}@1{"-" if signed else "+"} (1,0) [{lo}|{hi}] "{unit}" {receivers}')
    return out + [""]


def render() -> str:
    nodes = [f"Node{n}" for n in range(1, DBC_NODES + 1)]
    all_nodes = ",".join(nodes)
    lines = ['VERSION "motioncard 1"', "", "NS_ :", "", "BS_:", "", f"BU_: Controller {' '.join(nodes)}", ""]
    lines += _message(ids.NMT_ID, "NMT", 2, "Controller", _NMT, all_nodes)
    lines += _message(ids.SYNC_ID, "SYNC", 1, "Controller", _SYNC, all_nodes)
    comments = ['CM_ BO_ 0 "NMT node control (CiA 301): command, node id (0 = all nodes)";',
                'CM_ BO_ 128 "SYNC: starts cycle k; the counter runs 1..240";']
    valtypes, values = [], [f"VAL_ {ids.NMT_ID} nmt_command {_NMT_VALUES} ;"]
    for n in range(1, DBC_NODES + 1):
        node = f"Node{n}"
        cmd, fb, pos = (ids.cob_id(b, n) for b in (ids.RPDO1_BASE, ids.TPDO1_BASE, ids.TPDO2_BASE))
        cnt, emcy, hb = (ids.cob_id(b, n) for b in (ids.TPDO3_BASE, ids.EMCY_BASE, ids.HEARTBEAT_BASE))
        lines += _message(cmd, f"COMMAND_{n}", 8, "Controller", _COMMAND, node)
        lines += _message(fb, f"FEEDBACK_{n}", 8, node, _FEEDBACK, "Controller")
        lines += _message(pos, f"POSITION_{n}", 8, node, _POSITION, "Controller")
        lines += _message(cnt, f"COUNTERS_{n}", 8, node, _COUNTERS, "Controller")
        lines += _message(emcy, f"EMCY_{n}", 8, node, _EMCY, "Controller")
        lines += _message(hb, f"HEARTBEAT_{n}", 1, node, _HEARTBEAT, "Controller")
        comments += [
            f'CM_ BO_ {cmd} "RPDO1 of node {n}: D/A code, control word (bit 0 enable, bit 7 fault reset), cycle it answers";',
            f'CM_ BO_ {fb} "TPDO1 of node {n}: encoder count latched at SYNC, status word, SYNC counter echo";',
            f'CM_ BO_ {pos} "TPDO2 of node {n}: exact position (float64 mm), only with encoder quantization off";',
            f'CM_ BO_ {cnt} "TPDO3 of node {n}: node counters, sent with each heartbeat while operational";',
            f'CM_ BO_ {emcy} "EMCY of node {n} (CiA 301): 0x8250 watchdog, 0x8210 PDO length, 0x8200 protocol, 0 reset";',
            f'CM_ BO_ {hb} "Heartbeat of node {n}: NMT state (0 = boot-up)";']
        valtypes.append(f"SIG_VALTYPE_ {pos} position_mm : 2;")
        values.append(f"VAL_ {hb} nmt_state {_STATE_VALUES} ;")
        values.append(f"VAL_ {cnt} nmt_state {_STATE_VALUES} ;")
    return "\n".join(lines + comments + [""] + values + [""] + valtypes) + "\n"


def shipped_text() -> str:
    return (resources.files("driver.protocol") / "data" / "motioncard.dbc").read_text(encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(render())
