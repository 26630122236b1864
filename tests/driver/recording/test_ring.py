"""The log hand-off ring: records in order, overrun drops the oldest and counts them exactly."""

import struct

import numpy as np
import pytest

from driver.recording.ring import ShmRing

LAYOUT = struct.Struct("<qd")
DTYPE = np.dtype([("k", "<i8"), ("v", "<f8")])


def ring(capacity=8) -> ShmRing:
    return ShmRing(LAYOUT, DTYPE, capacity)


def test_records_come_out_in_order_and_once():
    r = ring()
    for k in range(5):
        r.put(k, k * 0.5)
    out, seen, lost = r.read_since(0)
    assert out["k"].tolist() == [0, 1, 2, 3, 4] and out["v"].tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert (seen, lost) == (5, 0)
    out, seen, lost = r.read_since(seen)                     # nothing new
    assert len(out) == 0 and (seen, lost) == (5, 0)
    for k in range(5, 11):                                   # wraps around the end of the buffer
        r.put(k, 0.0)
    out, seen, lost = r.read_since(seen)
    assert out["k"].tolist() == [5, 6, 7, 8, 9, 10] and (seen, lost) == (11, 0)


def test_overrun_keeps_the_newest_capacity_records_and_counts_the_rest():
    r = ring(8)
    for k in range(30):                                      # the consumer fell 30 behind, capacity 8
        r.put(k, float(k))
    out, seen, lost = r.read_since(0)
    assert out["k"].tolist() == list(range(22, 30))
    assert (seen, lost) == (30, 22)
    r.put(30, 30.0)                                          # and it goes on from there
    out, seen, lost = r.read_since(seen)
    assert out["k"].tolist() == [30] and (seen, lost) == (31, 0)


def test_exactly_one_capacity_behind_loses_nothing():
    r = ring(8)
    for k in range(8):
        r.put(k, 0.0)
    out, _, lost = r.read_since(0)
    assert out["k"].tolist() == list(range(8)) and lost == 0


@pytest.mark.parametrize("capacity", [0, 1, 6, 100])
def test_capacity_must_be_a_power_of_two(capacity):
    with pytest.raises(ValueError, match=f"ring capacity {capacity}: must be a power of two >= 2"):
        ring(capacity)


def test_layout_and_dtype_must_agree():
    with pytest.raises(ValueError, match="ring record: struct is 16 bytes, dtype 8"):
        ShmRing(LAYOUT, np.dtype([("k", "<i8")]), 8)
