"""The driver's emergency consumer (CiA 301 EMCY, 0x080 + id): what each emergency means for the run.

* 0x0000 clears a node's fault (an error reset);
* a bad frame reported by the node (0x8210 PDO length, 0x8200 protocol) is noted, the drive runs on;
* a CiA 402 drive's stop input (0x8612 reference limit, 0x9000 external: the E-stop) is an input,
  which the backend of the profile turns into a trip;
* anything else is a drive fault.
"""

from __future__ import annotations

import enum
from typing import Callable

from driver.card.backend import NodeInfo
from driver.protocol import cia402, ids

NOT_FAULTS = (ids.EmcyCode.NO_ERROR, ids.EmcyCode.PDO_LENGTH, ids.EmcyCode.PROTOCOL)
STOP_EMCY = (cia402.EMCY_REFERENCE_LIMIT, cia402.EMCY_EXTERNAL)


class EmcyMeaning(enum.Enum):
    """What one emergency means for the run."""
    NO_FAULT = "no_fault"           # an error reset or a reported bad frame: the node runs
    STOP_INPUT = "stop_input"       # a limit switch or the E-stop (a CiA 402 drive's input)
    FAULT = "fault"                 # the drive has faulted


def meaning(code: int) -> EmcyMeaning:
    """The meaning of emergency error code ``code`` (0x0000-0xFFFF)."""
    if code in NOT_FAULTS:
        return EmcyMeaning.NO_FAULT
    if code in STOP_EMCY:
        return EmcyMeaning.STOP_INPUT
    return EmcyMeaning.FAULT


class EmcyConsumer:
    """Record each node's emergencies and queue them as events.

    Parameters
    ----------
    emit : callable
        ``emit(node_id, kind, detail)``: queue an event (the backend's ``emit``).
    """

    def __init__(self, emit: Callable[[int, str, str], None]):
        self._emit = emit

    def receive(self, node: NodeInfo, emcy: tuple[int, int, int, int, int]) -> EmcyMeaning:
        """``emcy`` (code, register, detail, count, SYNC counter) from ``node``: update its fault
        flag (a stop input leaves it as it is), queue the event and say what it means."""
        node.last_emcy = emcy
        node.emcy_count += 1
        what = meaning(emcy[0])
        if what is EmcyMeaning.NO_FAULT:
            node.faulted = False
        elif what is EmcyMeaning.FAULT:
            node.faulted = True
        kind = "emcy_reset" if emcy[0] == ids.EmcyCode.NO_ERROR else "emcy"
        self._emit(node.node_id, kind, f"code 0x{emcy[0]:04X} register 0x{emcy[1]:02X} detail {emcy[2]} count {emcy[3]}")
        return what
