"""The SDO server of a node: its object dictionary (``driver.protocol.dictionary``) behind canopen's.

``canopen.LocalNode`` gives an SDO server (expedited and segmented, both ways; block transfers
aborted), the object store and the abort codes of CiA 301 (unknown object 0x06020000, unknown
sub-index 0x06090011, write to read-only 0x06010002, read of write-only 0x06010001, wrong length
0x06070010). It is used here without its ``Network``: requests come from the emulator's router and
responses leave through the node's own ``send``, so the node still never sees a bus. What it lacks
is the node's live state: every read asks the node first (``sdo_read``: error register, error
history, heartbeats, PDO records, process values), every write of a numeric object goes to the node
(``sdo_write``), which applies it or names the abort code (the command objects of the card, written
only by its RPDO: 0x08000021 local control; the PDO rules of ``emulator/pdo.py``; values out of
range: 0x06090030). A node answers SDO in PRE-OPERATIONAL and OPERATIONAL, not when STOPPED (CiA
301); a request that is not 8 bytes is malformed (counted, EMCY). Measured gap in the library,
closed here: an unknown command specifier as the first request made its abort fail (no index yet:
``struct.error`` out of ``on_request``, which would have ended the emulator); the responder sets
the multiplexer from the request first, and any exception the library still raises is counted
(``library_errors``) and reported as a malformed frame, never raised. A second one: its NMT slave
takes every write of 0x1017 to start a heartbeat thread on a ``Network``; without one the write
failed with abort 0x08000000 (general error), so that callback is removed and the node produces
its heartbeat itself (``emulator/device.py``). The PDO records are the node's (``emulator/pdo.py``).
"""

from __future__ import annotations

from canopen import LocalNode
from canopen import objectdictionary as od
from canopen.sdo import SdoAbortedError

from driver.protocol import ids
from driver.protocol.ids import NmtState

from .device import CanopenDevice

SEGMENT_REQUESTS = (0x00, 0x60)          # download and upload segments: no multiplexer in the frame
NUMERIC_TYPES = frozenset(od.datatypes.INTEGER_TYPES) | frozenset(od.datatypes.FLOAT_TYPES)


class _Responses:
    """What canopen's SdoServer sends through (its ``network``): the node's send."""

    def __init__(self, send):
        self._send = send

    def send_message(self, can_id: int, data, remote: bool = False) -> None:
        self._send(can_id, bytes(data))


class SdoResponder:
    """The SDO server of one node (module docstring) over its object ``dictionary``."""

    def __init__(self, node: CanopenDevice, dictionary: od.ObjectDictionary, send):
        self.node = node
        self.request_id = ids.cob_id(ids.SDO_RX_BASE, node.node_id)
        self.local = LocalNode(node.node_id, dictionary)
        self.local.sdo.network = _Responses(send)
        self.local.sdo.tx_cobid = ids.cob_id(ids.SDO_TX_BASE, node.node_id)
        # the library's NMT slave takes writes of 0x1017 to start its own heartbeat thread on a
        # Network (without one: RuntimeError, abort 0x08000000); the node produces its own heartbeat
        self.local._write_callbacks.remove(self.local.nmt.on_write)
        self.local.add_read_callback(self._read)
        self.local.add_write_callback(self._write)
        self.requests = 0
        self.library_errors = 0

    def on_request(self, data: bytes, now_s: float) -> None:
        """Answer the SDO request ``data`` received at ``now_s`` (a wrong length is reported, not
        answered).
        """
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
        return self.node.sdo_read(index, subindex)

    def _write(self, index: int, subindex: int, od, data: bytes) -> None:
        if od.data_type not in NUMERIC_TYPES:
            return
        abort = self.node.sdo_write(index, subindex, od.decode_raw(data))
        if abort is not None:
            raise SdoAbortedError(abort)
