"""Byte-level tests of the bus protocol codec."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from driver.protocol import codec as protocol
from driver.protocol import ids
from driver.protocol.codec import FrameKind


def test_golden_bytes_of_every_frame():
    assert protocol.encode_nmt(ids.NmtCommand.START, 0) == b"\x01\x00"
    assert protocol.encode_nmt(ids.NmtCommand.RESET_NODE, 2) == b"\x81\x02"
    assert protocol.encode_sync(17) == b"\x11"
    assert protocol.encode_sync(0) == b""
    # code -2 (i32 LE), control 0x0081, cycle 5, reserved 0
    assert protocol.encode_command(-2, 0x0081, 5) == bytes.fromhex("feffffff81000500")
    # count 0x01020304, status 0x0003, echo 240, misses 300 saturates to 255
    assert protocol.encode_feedback(0x01020304, 3, 240, 300) == bytes.fromhex("0403020103 00f0ff".replace(" ", ""))
    assert protocol.encode_position(1.5) == bytes.fromhex("000000000000f83f")
    assert protocol.encode_counters(1, 2, 3, 4, 5) == bytes.fromhex("0100020003000405")
    assert protocol.encode_emcy(ids.EmcyCode.RPDO_TIMEOUT, 0x11, 5, 1, 9) == bytes.fromhex("5082110501000900")
    assert protocol.encode_heartbeat(ids.NmtState.OPERATIONAL) == b"\x05"


def test_feedback_wraps_int32():
    data = protocol.encode_feedback(2**31 + 5, 0, 1, 0)
    assert protocol.decode_feedback(data)[0] == -(2**31) + 5
    assert protocol.wrap_int32(-(2**31) - 1) == 2**31 - 1


@pytest.mark.parametrize("decoder,good_len", [
    (protocol.decode_nmt, 2), (protocol.decode_command, 8), (protocol.decode_feedback, 8),
    (protocol.decode_position, 8), (protocol.decode_counters, 8), (protocol.decode_emcy, 8),
    (protocol.decode_heartbeat, 1)])
def test_wrong_lengths_decode_to_none(decoder, good_len):
    for n in range(0, 9):
        result = decoder(bytes(n))
        assert (result is None) == (n != good_len)


def test_sync_accepts_zero_or_one_byte_only():
    assert protocol.decode_sync(b"") == 0
    assert protocol.decode_sync(b"\x07") == 7
    assert protocol.decode_sync(b"\x07\x00") is None


@pytest.mark.parametrize("can_id,kind,node", [
    (0x000, FrameKind.NMT, 0), (0x080, FrameKind.SYNC, 0), (0x081, FrameKind.EMCY, 1),
    (0x182, FrameKind.FEEDBACK, 2), (0x201, FrameKind.COMMAND, 1), (0x283, FrameKind.POSITION, 3),
    (0x381, FrameKind.COUNTERS, 1), (0x77F, FrameKind.HEARTBEAT, 127), (0x100, FrameKind.UNKNOWN, 0),
    (0x7FF, FrameKind.UNKNOWN, 0), (0x600, FrameKind.UNKNOWN, 0)])
def test_classify(can_id, kind, node):
    assert protocol.classify(can_id) == (kind, node)


def test_sync_counter_runs_1_to_240():
    c, seen = 0, []
    for _ in range(481):
        c = ids.next_sync_counter(c)
        seen.append(c)
    assert seen[0] == 1 and seen[239] == 240 and seen[240] == 1 and min(seen) == 1 and max(seen) == 240


@given(code=st.integers(-(2**31), 2**31 - 1), control=st.integers(0, 0xFFFF), cycle=st.integers(0, 255))
def test_command_round_trip(code, control, cycle):
    assert protocol.decode_command(protocol.encode_command(code, control, cycle)) == (code, control, cycle)


@given(count=st.integers(-(2**40), 2**40), status=st.integers(0, 0xFFFF), echo=st.integers(0, 255),
       misses=st.integers(0, 10**6))
def test_feedback_round_trip(count, status, echo, misses):
    assert protocol.decode_feedback(protocol.encode_feedback(count, status, echo, misses)) == (
        protocol.wrap_int32(count), status, echo, min(misses, 255))


@given(st.binary(max_size=12), st.integers(0, 0x7FF))
def test_describe_never_raises(data, can_id):
    out = protocol.describe(can_id, data)
    assert out["kind"] in {k.value for k in FrameKind}
