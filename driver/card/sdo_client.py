"""The driver's SDO client (CiA 301, client side): one transfer at a time, to any node by its id.

Expedited download (1-4 bytes) and expedited or segmented upload. It never runs in the cycle: it is
for identification and configuration before a run, and for the clean stop. While it waits for an
answer it serves the bus through the backend (``serve``), so heartbeats and emergencies are still seen.
The frames themselves are built and parsed by driver/protocol/sdo.py.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Callable, Iterator

import can

from driver.protocol import ids, sdo

SERVE_SLICE_S = 0.01                   # how long one wait for an answer serves the bus before it looks again


class SdoClient:
    """SDO transfers over a backend's bus.

    Parameters
    ----------
    send : callable
        ``send(can_id, data)``: put one frame on the bus (the backend's, so the recorder sees it).
    clock : callable
        The backend's clock, in seconds.
    serve : callable
        ``serve(deadline_s)``: receive and dispatch frames until ``deadline_s`` on that clock.
    """

    def __init__(self, send: Callable[[int, bytes], None], clock: Callable[[], float],
                 serve: Callable[[float], None]):
        self._send = send
        self._clock = clock
        self._serve = serve
        # the answers (0x580 + id) of the node being read, only while a transfer waits: another master's
        # SDO traffic during a run is not collected (no allocation, no growth in the cycle)
        self._answer_id = -1
        self._answers: list[bytes] = []

    @property
    def waiting(self) -> bool:
        """A transfer is under way (its answers are being collected)."""
        return self._answer_id >= 0

    @property
    def queued(self) -> int:
        """Answers received and not yet parsed (0 outside a transfer)."""
        return len(self._answers)

    def offer(self, msg: can.Message) -> bool:
        """Take ``msg`` if it is an answer of the transfer under way; True when it was taken."""
        if msg.arbitration_id == self._answer_id and not msg.is_extended_id:
            self._answers.append(bytes(msg.data))
            return True
        return False

    def upload(self, node_id: int, index: int, subindex: int, timeout_s: float = 0.5) -> bytes | None:
        """Read object ``index:subindex`` of node ``node_id`` (expedited or segmented). None when the
        node does not answer within ``timeout_s`` per frame (no SDO server); raises
        ``driver.protocol.sdo.SdoAbort`` when the node refuses."""
        with self._transfer(node_id):
            first = self._exchange(node_id, sdo.upload_request(index, subindex),
                                   lambda f: sdo.initiate_answer(f, index, subindex), timeout_s)
            if first is None:
                return None
            if first.data is not None:
                return first.data
            data, toggle = b"", 0
            while True:
                seg = self._exchange(node_id, sdo.segment_request(toggle),
                                     lambda f, t=toggle: sdo.segment_answer(f, t, index, subindex), timeout_s)
                if seg is None:
                    return None
                data += seg[0]
                toggle ^= 0x10
                if seg[1]:
                    return data if first.size is None else data[:first.size]

    def download(self, node_id: int, index: int, subindex: int, data: bytes, timeout_s: float = 0.5) -> bool:
        """Write 1-4 bytes to ``index:subindex`` of node ``node_id`` (expedited). False when the node
        does not answer within ``timeout_s``; raises ``driver.protocol.sdo.SdoAbort`` when it refuses."""
        with self._transfer(node_id):
            got = self._exchange(node_id, sdo.download_request(index, subindex, data),
                                 lambda f: sdo.download_answer(f, index, subindex), timeout_s)
            return got is not None

    @contextmanager
    def _transfer(self, node_id: int) -> Iterator[None]:
        """Collect ``node_id``'s answers for the length of one transfer, and nothing after it."""
        self._answer_id = ids.cob_id(ids.SDO_TX_BASE, node_id)
        try:
            yield
        finally:
            self._answer_id = -1
            self._answers.clear()

    def _exchange(self, node_id: int, frame: bytes, parse, timeout_s: float):
        """Send one request and serve the bus until ``parse`` accepts an answer (or ``timeout_s``)."""
        answers = self._answers
        answers.clear()
        self._send(ids.cob_id(ids.SDO_RX_BASE, node_id), frame)
        deadline = self._clock() + timeout_s
        while True:
            while answers:
                got = parse(answers.pop(0))
                if got is not None:
                    return got
            if self._clock() >= deadline:
                return None
            self._serve(min(deadline, self._clock() + SERVE_SLICE_S))

