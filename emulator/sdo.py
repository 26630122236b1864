"""The SDO server of a node: its object dictionary (``driver.protocol.dictionary``) behind canopen's.

``canopen.LocalNode`` gives an SDO server (expedited and segmented, both ways; block transfers
aborted), the object store and the abort codes of CiA 301 (unknown object 0x06020000, unknown
sub-index 0x06090011, write to read-only 0x06010002, read of write-only 0x06010001, wrong length
0x06070010). It is used here without its ``Network``: requests come from the emulator's router and
responses leave through the node's own ``send``, so the node still never sees a bus. What it lacks
is the node's live state, added as read callbacks: the error register (0x1001) and history (0x1003,
every EMCY code the node sent, newest first; writing 0 to sub-index 0 clears it), and the values
the PDOs carry (0x2010-0x2023: the last feedback). The command objects (0x2000-0x2002) are written
only by the RPDO: an SDO write is refused with 0x08000021 (local control). A node answers SDO in
PRE-OPERATIONAL and OPERATIONAL, not when STOPPED (CiA 301); a request that is not 8 bytes is
malformed (counted, EMCY). Measured gap in the library, closed here: an unknown command specifier
as the first request made its abort fail (no index yet: ``struct.error`` out of ``on_request``,
which would have ended the emulator); the responder sets the multiplexer from the request first,
and any exception the library still raises is counted (``library_errors``) and reported as a
malformed frame, never raised.
"""

from __future__ import annotations

from canopen import LocalNode
from canopen.sdo import SdoAbortedError

from driver.protocol import ids
from driver.protocol.dictionary import card_dictionary
from driver.protocol.ids import NmtState
from machine.model import Machine

from .node import ServoNode

SEGMENT_REQUESTS = (0x00, 0x60)          # download and upload segments: no multiplexer in the frame
ABORT_LOCAL_CONTROL = 0x08000021
ABORT_VALUE_RANGE = 0x06090030


class _Responses:
    """What canopen's SdoServer sends through (its ``network``): the node's send."""

    def __init__(self, send):
        self._send = send

    def send_message(self, can_id: int, data, remote: bool = False) -> None:
        self._send(can_id, bytes(data))


class SdoResponder:
    """The SDO server of one ``ServoNode`` (module docstring)."""

    def __init__(self, node: ServoNode, machine: Machine, send):
        self.node = node
        self.request_id = ids.cob_id(ids.SDO_RX_BASE, node.node_id)
        self.local = LocalNode(node.node_id, card_dictionary(machine, node.spec, node.node_id))
        self.local.sdo.network = _Responses(send)
        self.local.sdo.tx_cobid = ids.cob_id(ids.SDO_TX_BASE, node.node_id)
        self.local.add_read_callback(self._read)
        self.local.add_write_callback(self._write)
        self.requests = 0
        self.library_errors = 0

    def on_request(self, data: bytes, now_s: float) -> None:
        if len(data) != 8:
            self.node.note_malformed(now_s)
            return
        if self.node.state not in (NmtState.PRE_OPERATIONAL, NmtState.OPERATIONAL):
            return
        self.requests += 1
        server = self.local.sdo
        if data[0] & 0xE0 not in SEGMENT_REQUESTS:
            # the multiplexer an abort must echo: canopen sets it only for requests it knows, and its
            # abort of an unknown command specifier as the first request failed on a missing index
            server._index, server._subindex = int.from_bytes(data[1:3], "little"), data[3]
        try:
            server.on_request(self.request_id, data, now_s)
        except Exception:                        # the library's own failure: never the node's end
            self.library_errors += 1
            self.node.note_malformed(now_s)

    def _read(self, index: int, subindex: int, od):
        n = self.node
        if index == 0x1001:
            return n.error_register
        if index == 0x1003:
            if subindex == 0:
                return len(n.error_history)
            return n.error_history[subindex - 1] if subindex <= len(n.error_history) else 0
        plant = n.plant
        live = {0x2000: n.code, 0x2001: n.control, 0x2002: n.last_sync, 0x2010: plant.count,
                0x2012: n.last_sync, 0x2013: n.consecutive_misses, 0x2014: plant.measured_mm,
                0x2020: n.malformed, 0x2021: n.missed_total, 0x2022: n.trips, 0x2023: int(n.state)}
        if index == 0x2011:
            return n.last_status
        if index in live:
            value = live[index]
            return value & 0xFFFF if index in (0x2020, 0x2021, 0x2022) else value
        return None                                   # the dictionary's value

    def _write(self, index: int, subindex: int, od, data: bytes) -> None:
        if index == 0x1003 and subindex == 0:
            if data != b"\x00":
                raise SdoAbortedError(ABORT_VALUE_RANGE)      # only 0 may be written: clear the history
            self.node.error_history.clear()
            return
        if 0x2000 <= index <= 0x2002:
            raise SdoAbortedError(ABORT_LOCAL_CONTROL)
