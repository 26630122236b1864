"""The SDO client on its own, byte level, against a scripted server on a simulated clock."""

import can
import pytest

from driver.card.sdo_client import SdoClient
from driver.protocol import sdo


class Server:
    """Answers each request to node 5 from a script, as a node would; records what the client sent."""

    def __init__(self, script):
        self.script = list(script)            # one answer (bytes) or None (silence) per request
        self.sent: list[tuple[int, bytes]] = []
        self.now = 0.0
        self.client = SdoClient(self.send, lambda: self.now, self.serve)
        self._due: list[bytes] = []

    def send(self, can_id, data):
        self.sent.append((can_id, bytes(data)))
        answer = self.script.pop(0)
        if answer is not None:
            self._due.append(answer)

    def serve(self, deadline_s):
        self.now = deadline_s
        self.client.offer(can.Message(arbitration_id=0x586, data=bytes(8), is_extended_id=True))   # not SDO
        while self._due:
            self.client.offer(can.Message(arbitration_id=0x585, data=self._due.pop(0), is_extended_id=False))


def test_an_expedited_upload_sends_the_request_and_returns_the_data():
    srv = Server([bytes([0x43, 0x18, 0x10, 2, 1, 0, 0x43, 0x4D])])
    assert srv.client.upload(5, 0x1018, 2) == b"\x01\x00CM"
    assert srv.sent == [(0x605, bytes([0x40, 0x18, 0x10, 2, 0, 0, 0, 0]))]
    assert not srv.client.waiting and srv.client.queued == 0


def test_a_segmented_upload_toggles_and_cuts_to_the_announced_size():
    srv = Server([bytes([0x41, 0x08, 0x10, 0, 10, 0, 0, 0]),       # segmented, 10 bytes
                  bytes([0x00]) + b"motionc",                        # toggle 0, 7 bytes, more follow
                  bytes([0x10 | 0x01 | (4 << 1)]) + b"ard" + bytes(4)])   # toggle 1, 3 bytes, last
    assert srv.client.upload(5, 0x1008, 0) == b"motioncard"
    assert [frame[0] for _, frame in srv.sent] == [0x40, 0x60, 0x70]


def test_silence_is_none_after_the_timeout_on_the_simulated_clock():
    srv = Server([None])
    assert srv.client.upload(5, 0x1000, 0, timeout_s=0.2) is None
    assert srv.now == pytest.approx(0.2)
    assert not srv.client.waiting


def test_a_refusal_raises_with_the_abort_code_and_the_transfer_ends():
    srv = Server([bytes([0x80, 0x34, 0x12, 0, 0, 0, 2, 6])])
    with pytest.raises(sdo.SdoAbort) as exc:
        srv.client.download(5, 0x1234, 0, b"\x01")
    assert exc.value.code == 0x06020000
    assert not srv.client.waiting and srv.client.queued == 0


def test_a_download_is_acknowledged_and_answers_outside_a_transfer_are_not_kept():
    srv = Server([bytes([0x60, 0x16, 0x10, 1, 0, 0, 0, 0])])
    assert srv.client.download(5, 0x1016, 1, (100 << 16 | 150).to_bytes(4, "little")) is True
    assert srv.sent == [(0x605, bytes([0x23, 0x16, 0x10, 1, 150, 0, 100, 0]))]
    late = can.Message(arbitration_id=0x585, data=bytes([0x60, 0x16, 0x10, 1, 0, 0, 0, 0]), is_extended_id=False)
    assert srv.client.offer(late) is False and srv.client.queued == 0
