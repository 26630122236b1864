"""The node's SDO server, byte by byte (CiA 301): expedited and segmented uploads, the abort codes of
every refusal, the live error register and history, NMT gating, and fuzzed requests that never
crash a node or move its axis."""

import random
import struct

import pytest

from driver.protocol import codec as protocol
from driver.protocol import ids
from driver.protocol.dictionary import dictionary
from driver.protocol.ids import ControlWord, NmtCommand
from emulator.node import ServoNode
from emulator.sdo import SdoResponder
from machine.model import load_machine
from tests.emulator.test_node import Sent, cycle, start

M = load_machine()
SDO_TX = ids.SDO_TX_BASE + 1


@pytest.fixture
def rig():
    sent = Sent()
    od = dictionary(M, "x", node_id=1)
    node = ServoNode(M.axes[0], M.emulator, M.period_s, sent, seed=1, dictionary=od)
    return node, SdoResponder(node, od, sent), sent


def request(sdo, data: bytes):
    sdo.on_request(data, 0.0)


def responses(sent):
    return [d for c, d in sent if c == SDO_TX]


def upload(sdo, sent, index, sub):
    request(sdo, struct.pack("<BHB4x", 0x40, index, sub))
    return responses(sent)[-1]


def test_expedited_upload_of_the_identity_is_the_cia301_frame(rig):
    node, sdo, sent = rig
    assert upload(sdo, sent, 0x1018, 2) == bytes([0x43, 0x18, 0x10, 0x02, 0x01, 0x00, 0x43, 0x4D])   # 0x4D430001
    assert upload(sdo, sent, 0x1018, 4) == bytes([0x43, 0x18, 0x10, 0x04, 0x01, 0, 0, 0])           # serial = node id
    assert upload(sdo, sent, 0x1017, 0) == bytes([0x4B, 0x17, 0x10, 0x00, 100, 0, 0, 0])             # U16: 2 bytes


def test_segmented_upload_of_the_device_name_toggles_and_ends(rig):
    node, sdo, sent = rig
    first = upload(sdo, sent, 0x1008, 0)
    assert first[0] == 0x41 and first[1:4] == bytes([0x08, 0x10, 0])      # size indicated, not expedited
    size = struct.unpack_from("<I", first, 4)[0]
    text, toggle = b"", 0
    while True:
        request(sdo, bytes([0x60 | toggle]) + bytes(7))
        seg = responses(sent)[-1]
        assert seg[0] & 0x10 == toggle
        text += seg[1:8 - ((seg[0] >> 1) & 7)]
        toggle ^= 0x10
        if seg[0] & 1:
            break
    assert len(text) == size and text.decode() == "motioncard emulated servo pack (card profile), axis x"


@pytest.mark.parametrize("frame, code", [
    (struct.pack("<BHB4x", 0x40, 0x1234, 0), 0x06020000),                           # no such object
    (struct.pack("<BHB4x", 0x40, 0x1018, 9), 0x06090011),                           # no such sub-index
    (struct.pack("<BHBI", 0x23, 0x1000, 0, 0), 0x06010002),                         # write to const
    (struct.pack("<BHB4x", 0x2B, 0x1003, 0), 0x06070010),                           # 2 bytes into a U8
    (struct.pack("<BHBI", 0x23, 0x2000, 0, 5), 0x08000021),                         # command object: RPDO only
    (struct.pack("<BHBB3x", 0x2F, 0x1003, 0, 1), 0x06090030),                       # history: only 0 clears
    (bytes([0xE0]) + bytes(7), 0x05040001),                                         # unknown command specifier
])
def test_every_refusal_is_the_right_abort_code(rig, frame, code):
    node, sdo, sent = rig
    request(sdo, frame)
    (answer,) = responses(sent)
    assert answer[0] == 0x80 and struct.unpack_from("<I", answer, 4)[0] == code


def test_error_register_and_history_follow_the_watchdog(rig):
    node, sdo, sent = rig
    assert upload(sdo, sent, 0x1001, 0)[4] == 0 and upload(sdo, sent, 0x1003, 0)[4] == 0
    start(node)
    cycle(node, 1)
    for k in range(2, 2 + M.emulator.watchdog_misses + 1):
        cycle(node, k, send=False)                                   # missed commands trip the watchdog
    assert upload(sdo, sent, 0x1001, 0)[4] == 0x11                   # generic | communication
    assert upload(sdo, sent, 0x1003, 0)[4] == 1
    assert struct.unpack_from("<I", upload(sdo, sent, 0x1003, 1), 4)[0] == 0x8250
    request(sdo, struct.pack("<BHBB3x", 0x2F, 0x1003, 0, 0))         # clear
    assert responses(sent)[-1][0] == 0x60
    assert upload(sdo, sent, 0x1003, 0)[4] == 0
    node.on_command(protocol.encode_command(0, int(ControlWord.FAULT_RESET), node.last_sync), 0.0)
    assert upload(sdo, sent, 0x1001, 0)[4] == 0


def test_a_stopped_node_does_not_answer_and_a_short_request_is_malformed(rig):
    node, sdo, sent = rig
    request(sdo, struct.pack("<BHB3x", 0x40, 0x1000, 0))            # 7 bytes
    assert node.malformed == 1 and not responses(sent)
    node.on_nmt(protocol.encode_nmt(NmtCommand.STOP, 0), 0.0)
    request(sdo, struct.pack("<BHB4x", 0x40, 0x1000, 0))
    assert not responses(sent)


def test_fuzzed_sdo_frames_never_crash_a_node_or_move_its_axis(rig):
    node, sdo, sent = rig
    start(node)
    rnd = random.Random(7)
    interesting = [0x1000, 0x1001, 0x1003, 0x1008, 0x1018, 0x1400, 0x1A00, 0x2000, 0x2001, 0x2010, 0x2100]
    for i in range(3000):
        frame = bytearray(rnd.getrandbits(8) for _ in range(8))
        if i % 2:
            struct.pack_into("<H", frame, 1, rnd.choice(interesting))
        request(sdo, bytes(frame))
    assert node.code == 0 and node.plant.position_mm == 0.0 and not node.enabled
    assert sdo.library_errors == 0
    assert upload(sdo, sent, 0x1018, 2)[4:] == bytes([0x01, 0x00, 0x43, 0x4D])   # still answers correctly


def download(sdo, sent, index, sub, value, fmt="<I"):
    size = struct.calcsize(fmt)
    request(sdo, struct.pack("<BHB", 0x23 | ((4 - size) << 2), index, sub) + struct.pack(fmt, value).ljust(4, b"\0"))
    answer = responses(sent)[-1]
    return None if answer[0] == 0x60 else struct.unpack("<I", answer[4:])[0]


def test_the_card_pdos_are_remapped_by_sdo_in_pre_operational_and_reset_by_nmt(rig):
    node, sdo, sent = rig
    start(node)
    assert download(sdo, sent, 0x1800, 1, 0x80000181) == 0x08000022               # OPERATIONAL: refused
    node.on_nmt(protocol.encode_nmt(NmtCommand.ENTER_PRE_OPERATIONAL, 1), 0.0)
    for index, sub, value, fmt in ((0x1800, 1, 0x80000181, "<I"), (0x1A00, 0, 0, "<B"), (0x1A00, 1, 0x20100020, "<I"),
                                   (0x1A00, 2, 0x20120008, "<I"), (0x1A00, 0, 2, "<B"), (0x1800, 1, 0x181, "<I"),
                                   (0x1400, 1, 0x80000201, "<I"), (0x1600, 0, 0, "<B"), (0x1600, 1, 0x20000020, "<I"),
                                   (0x1600, 2, 0x20010010, "<I"), (0x1600, 0, 2, "<B"), (0x1400, 1, 0x201, "<I")):
        assert download(sdo, sent, index, sub, value, fmt) is None, (hex(index), sub)
    assert download(sdo, sent, 0x1600, 1, 0x20100020) == 0x06010000                # mapping in use
    assert node.remapped and upload(sdo, sent, 0x1A00, 0)[4] == 2
    start(node)
    route = node.receive_routes()[0x201]
    sent.clear()
    for k in range(1, 4):
        node.on_sync(protocol.encode_sync(k), 0.0)
        route(struct.pack("<iH", 3000, int(ControlWord.ENABLE)), 0.0)             # code, control: no cycle
    feedback = [d for c, d in sent if c == 0x181]
    assert len(feedback) == 3 and all(len(f) == 5 for f in feedback)               # count i32 + echo u8
    assert [struct.unpack("<iB", f)[1] for f in feedback] == [1, 2, 3]
    assert node.enabled and node.code == 3000 and node.watchdog.name == "ARMED"
    node.on_nmt(protocol.encode_nmt(NmtCommand.RESET_COMMUNICATION, 1), 0.0)
    assert not node.remapped and list(node.receive_routes()) == [0x201]             # the card layout again
