"""CAN identifiers and protocol constants (CANopen CiA 301 framing, 11-bit identifiers).

Every COB-ID base, NMT code, status and control bit is named here once; nothing else writes
``0x180 + node_id`` inline. One node per servo pack, node id = axis index + 1.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

# -- COB-ID bases (CiA 301 pre-defined connection set) ------------------------------------------
NMT_ID = 0x000
SYNC_ID = 0x080
EMCY_BASE = 0x080          # + node id
TPDO1_BASE = 0x180         # feedback: encoder count, status, SYNC echo
RPDO1_BASE = 0x200         # command: D/A code, control word, cycle
TPDO2_BASE = 0x280         # high-resolution position (float64 mm), only with encoder quantization off
TPDO3_BASE = 0x380         # node counters, sent with every heartbeat while operational
TPDO4_BASE = 0x480         # card: limit/home inputs and the encoder's index latch (off unless enabled by SDO)
HEARTBEAT_BASE = 0x700     # + node id
SDO_TX_BASE = 0x580        # SDO server -> client (response), + node id
SDO_RX_BASE = 0x600        # SDO client -> server (request), + node id

MIN_NODE_ID = 1
MAX_NODE_ID = 127

SYNC_COUNTER_MAX = 240     # CiA 301: the SYNC counter runs 1 .. overflow value (2 .. 240)


def cob_id(base: int, node_id: int) -> int:
    """The identifier of a node's object: ``base`` + ``node_id``; a node id outside 1-127 is refused."""
    if not MIN_NODE_ID <= node_id <= MAX_NODE_ID:
        raise ValueError(f"node id {node_id}: must be in [{MIN_NODE_ID}, {MAX_NODE_ID}]")
    return base + node_id


def next_sync_counter(counter: int) -> int:
    """1, 2, ..., 240, 1, ... (CiA 301 synchronous counter)."""
    return 1 if counter >= SYNC_COUNTER_MAX else counter + 1


class NmtCommand(IntEnum):
    """The NMT command specifiers (CiA 301)."""
    START = 0x01                 # -> OPERATIONAL
    STOP = 0x02                  # -> STOPPED
    ENTER_PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


NMT_ALL_NODES = 0


class NmtState(IntEnum):
    """The NMT state a heartbeat carries (CiA 301 Table 51)."""
    BOOT_UP = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


class ControlWord(IntFlag):
    """Bits of the command frame's control word."""
    NONE = 0
    ENABLE = 0x0001              # drive enabled: the D/A code is applied
    FAULT_RESET = 0x0080         # rising edge clears a latched fault (as in CiA 402)


CONTROL_WORD_KNOWN = int(ControlWord.ENABLE | ControlWord.FAULT_RESET)
# plain ints for the per-tick paths (IntFlag arithmetic costs a microsecond a time)
CW_ENABLE = int(ControlWord.ENABLE)
CW_FAULT_RESET = int(ControlWord.FAULT_RESET)


class StatusWord(IntFlag):
    """Bits of the feedback frame's status word."""
    NONE = 0
    ENABLED = 0x0001             # the command is applied to the servo pack
    FAULT = 0x0002               # watchdog fault latched: output ramps to / stays at zero
    COMMAND_HELD = 0x0004        # no fresh command arrived for this cycle: the last one was held
    SATURATED = 0x0008           # the D/A code was outside the converter's range and was clipped
    RAMPING = 0x0010             # output ramping to zero after a watchdog trip
    MALFORMED_SEEN = 0x0020      # a malformed frame arrived since the previous feedback frame
    NEGATIVE_LIMIT = 0x0100      # the machine's inputs at the latch (0x2015 << 8): negative limit switch,
    POSITIVE_LIMIT = 0x0200      # positive limit switch,
    HOME_SWITCH = 0x0400         # home switch,
    ESTOP = 0x0800               # E-stop pressed
    INDEX_TOGGLE = 0x1000        # toggles with every index pulse latched (0x2017 bit 0): a lost frame hides none


SW_ENABLED = int(StatusWord.ENABLED)
SW_FAULT = int(StatusWord.FAULT)
SW_COMMAND_HELD = int(StatusWord.COMMAND_HELD)
SW_SATURATED = int(StatusWord.SATURATED)
SW_RAMPING = int(StatusWord.RAMPING)
SW_MALFORMED_SEEN = int(StatusWord.MALFORMED_SEEN)
SW_NEGATIVE_LIMIT = int(StatusWord.NEGATIVE_LIMIT)
SW_POSITIVE_LIMIT = int(StatusWord.POSITIVE_LIMIT)
SW_ESTOP = int(StatusWord.ESTOP)
SW_HOME_SWITCH = int(StatusWord.HOME_SWITCH)
SW_INDEX_TOGGLE = int(StatusWord.INDEX_TOGGLE)
SW_STOP_INPUTS = SW_NEGATIVE_LIMIT | SW_POSITIVE_LIMIT | SW_ESTOP     # inputs that stop a run
INPUT_STATUS_SHIFT = 8           # status word bits 8-11 = 0x2015 bits 0-3


class EmcyCode(IntEnum):
    """CiA 301 emergency error codes used by the servo nodes."""
    NO_ERROR = 0x0000            # error reset
    GENERIC = 0x1000
    PDO_LENGTH = 0x8210          # PDO not processed due to length error
    RPDO_TIMEOUT = 0x8250        # command watchdog: N consecutive missed commands
    PROTOCOL = 0x8200            # protocol error (unknown command, bad field)


class ErrorRegister(IntFlag):
    """The error register's bits (0x1001, CiA 301) that the nodes set."""
    NONE = 0
    GENERIC = 0x01
    COMMUNICATION = 0x10
