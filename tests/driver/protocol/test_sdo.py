"""The driver's SDO upload (CiA 301 client side), byte level and against the in-process emulator on a
simulated clock: expedited and segmented answers, aborts, silence."""

import can
import pytest

from driver.protocol import sdo
from driver.protocol.ids import NmtCommand
from tests.helpers import Rig


def test_answer_frames_decode_by_the_size_bits():
    assert sdo.upload_request(0x1018, 2) == bytes([0x40, 0x18, 0x10, 0x02, 0, 0, 0, 0])
    assert sdo.initiate_answer(bytes([0x4F, 0x01, 0x10, 0, 0x11, 0, 0, 0]), 0x1001, 0).data == b"\x11"
    assert sdo.initiate_answer(bytes([0x4B, 0x17, 0x10, 0, 100, 0, 0, 0]), 0x1017, 0).data == b"d\x00"
    assert sdo.initiate_answer(bytes([0x43, 0x18, 0x10, 2, 1, 0, 0x43, 0x4D]), 0x1018, 2).data == b"\x01\x00CM"
    seg = sdo.initiate_answer(bytes([0x41, 0x08, 0x10, 0, 20, 0, 0, 0]), 0x1008, 0)
    assert seg.data is None and seg.size == 20
    assert sdo.initiate_answer(bytes([0x43, 0x18, 0x10, 3, 1, 0, 0, 0]), 0x1018, 2) is None     # another object
    with pytest.raises(sdo.SdoAbort, match=r"0x06020000 \(object does not exist\) for 0x1234:00"):
        sdo.initiate_answer(bytes([0x80, 0x34, 0x12, 0, 0, 0, 2, 6]), 0x1234, 0)
    assert sdo.segment_answer(bytes([0x07]) + b"abcd" + bytes(3), 0, 0x1008, 0) == (b"abcd", True)   # 3 unused, last
    assert sdo.segment_answer(bytes([0x10]) + b"abcdefg", 0, 0x1008, 0) is None                 # wrong toggle


def test_upload_from_the_emulated_node():
    rig = Rig()
    rig.card.service(0.2)
    b = rig.backend
    assert b.sdo_upload(0, 0x1018, 2) == (0x4D430001).to_bytes(4, "little")
    assert b.sdo_upload(1, 0x1018, 4) == (2).to_bytes(4, "little")
    assert b.sdo_upload(0, 0x1008, 0).decode() == "motioncard emulated servo pack (card profile), axis x"
    with pytest.raises(sdo.SdoAbort) as exc:
        b.sdo_upload(0, 0x1234, 0)
    assert exc.value.code == 0x06020000
    stray = can.Message(arbitration_id=0x581, data=bytes([0x43, 0x00, 0x10, 0, 0, 0, 0, 0]), is_extended_id=False)
    b.dispatch(stray)                           # another master's answer, between uploads: not kept
    assert b.sdo_upload(0, 0x1018, 2) == (0x4D430001).to_bytes(4, "little")
    assert not b.sdo.waiting and b.sdo.queued == 0
    b.nmt(NmtCommand.STOP)                      # a stopped node answers no SDO (CiA 301)
    t0 = rig.clock()
    assert b.sdo_upload(0, 0x1000, 0, timeout_s=0.2) is None
    assert rig.clock() - t0 == pytest.approx(0.2, abs=0.02)
