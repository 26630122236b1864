"""SDO client frames (CiA 301), pure: the upload requests a master sends and the answers it reads.

Only what the driver needs to identify and configure a node: initiate upload (0x40), upload segment
with toggle (0x60 | t), expedited download of 1-4 bytes (0x2F/0x2B/0x27/0x23, the unused bytes in
bits 2-3), and the server's answers: expedited (0x43/0x47/0x4B/0x4F with the size in bits 2-3),
initiate segmented with the size (0x41), segments (0x00-0x1F: toggle bit 4, unused bytes bits 1-3,
last segment bit 0), download confirmed (0x60), abort (0x80 with the CiA 301 code).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

MULTIPLEXER = struct.Struct("<BHB")
ABORT = struct.Struct("<BHBI")

ABORT_CODES = {
    0x05030000: "toggle bit not alternated", 0x05040000: "SDO protocol timed out",
    0x05040001: "command specifier not valid", 0x06010000: "unsupported access",
    0x06010001: "write-only object", 0x06010002: "read-only object", 0x06020000: "object does not exist",
    0x06040041: "object cannot be mapped", 0x06040042: "mapping exceeds the PDO length",
    0x06040043: "general parameter incompatibility", 0x06070010: "data type / length does not match",
    0x06090011: "sub-index does not exist", 0x06090030: "value range exceeded",
    0x060A0023: "resource not available", 0x08000000: "general error",
    0x08000020: "data cannot be transferred or stored", 0x08000021: "data cannot be stored: local control",
    0x08000022: "data cannot be stored: device state",
}


class SdoAbort(Exception):
    """A node refused an SDO transfer: ``index``, ``subindex`` and the CiA 301 abort ``code``."""
    def __init__(self, index: int, subindex: int, code: int):
        self.index, self.subindex, self.code = index, subindex, code
        super().__init__(f"SDO abort 0x{code:08X} ({ABORT_CODES.get(code, 'unknown code')}) "
                         f"for 0x{index:04X}:{subindex:02X}")


def upload_request(index: int, subindex: int) -> bytes:
    """The client's initiate-upload request for ``index``:``subindex``."""
    return MULTIPLEXER.pack(0x40, index, subindex) + bytes(4)


def download_request(index: int, subindex: int, data: bytes) -> bytes:
    """Expedited download of 1-4 bytes (``data`` already in the object's little-endian encoding)."""
    if not 1 <= len(data) <= 4:
        raise ValueError(f"expedited download of {len(data)} bytes: must be 1-4")
    return MULTIPLEXER.pack(0x23 | ((4 - len(data)) << 2), index, subindex) + data.ljust(4, b"\0")


def download_answer(frame: bytes, index: int, subindex: int) -> bool | None:
    """True when ``frame`` confirms the download of ``index:subindex``; None for another frame.
    Raises ``SdoAbort`` for an abort of this object."""
    command = _answer_command(frame, index, subindex)
    return True if command == 0x60 else None


def _answer_command(frame: bytes, index: int, subindex: int) -> int | None:
    """The command byte of a server answer about ``index:subindex`` (None for another frame);
    raises ``SdoAbort`` for an abort of this object."""
    if len(frame) != 8:
        return None
    command, idx, sub = MULTIPLEXER.unpack_from(frame)
    if (idx, sub) != (index, subindex):
        return None
    if command == 0x80:
        raise SdoAbort(idx, sub, ABORT.unpack(frame)[3])
    return command


def segment_request(toggle: int) -> bytes:
    """The client's upload-segment request with ``toggle`` (0x00 or 0x10)."""
    return bytes([0x60 | (toggle & 0x10)]) + bytes(7)


@dataclass(frozen=True)
class InitiateAnswer:
    """A server's answer to an initiate upload: the value, or the size of the segments to come."""
    data: bytes | None        # the value (expedited), or None: segments follow
    size: int | None          # the announced size of a segmented transfer


def initiate_answer(frame: bytes, index: int, subindex: int) -> InitiateAnswer | None:
    """The server's answer to ``upload_request(index, subindex)``; None for a frame that is not one.
    Raises ``SdoAbort`` for an abort of this object."""
    command = _answer_command(frame, index, subindex)
    if command is None or command & 0xE0 != 0x40:
        return None
    if command & 0x02:                                     # expedited
        size = 4 - ((command >> 2) & 3) if command & 0x01 else 4
        return InitiateAnswer(bytes(frame[4:4 + size]), size)
    return InitiateAnswer(None, struct.unpack_from("<I", frame, 4)[0] if command & 0x01 else None)


def segment_answer(frame: bytes, toggle: int, index: int, subindex: int) -> tuple[bytes, bool] | None:
    """(data, last) of an upload segment with ``toggle``; None for another frame. Raises ``SdoAbort``."""
    if len(frame) != 8:
        return None
    command = frame[0]
    if command == 0x80:
        _, idx, sub, code = ABORT.unpack(frame)
        raise SdoAbort(idx, sub, code)
    if command & 0xE0 != 0x00 or command & 0x10 != toggle & 0x10:
        return None
    unused = (command >> 1) & 7
    return bytes(frame[1:8 - unused]), bool(command & 0x01)
