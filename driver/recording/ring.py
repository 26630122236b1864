"""Single-producer, single-consumer rings in anonymous shared memory, for the log hand-off.

The control loop (producer) writes a record into the next slot and bumps a counter: no lock, no
allocation, no system call, never a wait. The writer process (consumer, forked after the ring was
made, so it shares the mapping) copies out what is new. When the consumer falls more than a ring's
capacity behind, the oldest records are overwritten and counted as lost: the control loop never
waits on the logger.
"""

from __future__ import annotations

import mmap
import struct

import numpy as np

HEADER_BYTES = 64


class ShmRing:
    """Records of one ``struct`` layout; ``dtype`` is the same layout for the consumer's numpy view."""

    def __init__(self, layout: struct.Struct, dtype: np.dtype, capacity: int):
        if capacity < 2 or capacity & (capacity - 1):
            raise ValueError(f"ring capacity {capacity}: must be a power of two >= 2")
        self.dtype = np.dtype(dtype)
        if self.dtype.itemsize != layout.size:
            raise ValueError(f"ring record: struct is {layout.size} bytes, dtype {self.dtype.itemsize}")
        self.layout = layout
        self.capacity = capacity
        self._mask = capacity - 1
        self._mem = mmap.mmap(-1, HEADER_BYTES + layout.size * capacity, flags=mmap.MAP_SHARED | mmap.MAP_ANONYMOUS)
        self._head = np.frombuffer(self._mem, dtype=np.uint64, count=1, offset=0)   # records written
        self.records = np.frombuffer(self._mem, dtype=self.dtype, count=capacity, offset=HEADER_BYTES)
        self._written = 0                                     # producer-side copy of the counter
        self._pack_into = layout.pack_into
        self._size = layout.size

    # -- producer ---------------------------------------------------------------------------------
    def put(self, *values) -> None:
        """Write one record (one ``struct.pack_into``) and publish it."""
        n = self._written
        self._pack_into(self._mem, HEADER_BYTES + (n & self._mask) * self._size, *values)
        n += 1
        self._written = n
        self._head[0] = n

    # -- consumer ---------------------------------------------------------------------------------
    @property
    def written(self) -> int:
        """How many records were ever written (the head)."""
        return int(self._head[0])

    def read_since(self, seen: int) -> tuple[np.ndarray, int, int]:
        """(copy of the records written after ``seen``, new seen count, records lost to overrun)."""
        head = int(self._head[0])
        lost = 0
        if head - seen > self.capacity:
            lost = head - seen - self.capacity
            seen = head - self.capacity
        n = head - seen
        if n <= 0:
            return self.records[:0].copy(), seen, 0
        start = seen & self._mask
        end = start + n
        if end <= self.capacity:
            out = self.records[start:end].copy()
        else:
            out = np.concatenate([self.records[start:], self.records[: end - self.capacity]])
        # records the producer overwrote while we copied are unusable: re-check the head
        head2 = int(self._head[0])
        if head2 - seen > self.capacity:
            spoiled = head2 - seen - self.capacity
            out = out[spoiled:]
            lost += spoiled
        return out, head, lost
