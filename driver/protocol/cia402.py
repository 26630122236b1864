"""CiA 402 (drive profile) constants: controlword commands, statusword states, modes, scaling.

Shared by the emulated drive (``emulator/drive402.py``) and the master that drives real ones. The
statusword decodes to a ``DriveState`` by the mask/value pairs of CiA 402 (the same table python
``canopen``'s ``BaseNode402`` uses); a controlword encodes one command per transition.

Drive units of the emulated drive (written into its EDS): position (0x6064) in encoder increments,
velocity (0x60FF, 0x606C) in increments per second; the machine file's ``counts_per_mm`` converts.
"""

from __future__ import annotations

from enum import Enum, IntEnum

DEVICE_TYPE_SERVO = 0x00020192        # 0x1000: profile 402 (0x0192), type servo drive (0x02)
PROFILE_NUMBER = 402


class Mode(IntEnum):
    """0x6060 / 0x6061 modes of operation (the cyclic ones a 1 ms master uses)."""
    NO_MODE = 0
    CYCLIC_SYNCHRONOUS_POSITION = 8
    CYCLIC_SYNCHRONOUS_VELOCITY = 9
    CYCLIC_SYNCHRONOUS_TORQUE = 10


def supported_mode_bit(mode: Mode) -> int:
    """The bit of ``mode`` in 0x6502 (supported drive modes): CSP 7, CSV 8, CST 9."""
    return 1 << (int(mode) - 1)


class DriveState(Enum):
    """The power state machine's states, each with its statusword (mask, value)."""
    NOT_READY_TO_SWITCH_ON = (0x4F, 0x00)
    SWITCH_ON_DISABLED = (0x4F, 0x40)
    READY_TO_SWITCH_ON = (0x6F, 0x21)
    SWITCHED_ON = (0x6F, 0x23)
    OPERATION_ENABLED = (0x6F, 0x27)
    QUICK_STOP_ACTIVE = (0x6F, 0x07)
    FAULT_REACTION_ACTIVE = (0x4F, 0x0F)
    FAULT = (0x4F, 0x08)

    @property
    def bits(self) -> int:
        return self.value[1]

    @classmethod
    def from_statusword(cls, statusword: int) -> "DriveState | None":
        for s in cls:
            mask, value = s.value
            if statusword & mask == value:
                return s
        return None


# controlword bits and commands (CiA 402 Table 'device control commands')
CW_SWITCH_ON = 0x0001
CW_ENABLE_VOLTAGE = 0x0002
CW_QUICK_STOP = 0x0004            # active low: 0 requests a quick stop
CW_ENABLE_OPERATION = 0x0008
CW_FAULT_RESET = 0x0080           # rising edge
CW_HALT = 0x0100

CMD_SHUTDOWN = 0x0006
CMD_SWITCH_ON = 0x0007
CMD_ENABLE_OPERATION = 0x000F
CMD_DISABLE_VOLTAGE = 0x0000
CMD_QUICK_STOP = 0x0002
CMD_FAULT_RESET = 0x0080

# statusword bits beyond the state
SW_VOLTAGE_ENABLED = 0x0010
SW_WARNING = 0x0080
SW_REMOTE = 0x0200                # controlled over the bus
SW_TARGET_REACHED = 0x0400
SW_INTERNAL_LIMIT = 0x0800        # the target velocity was clipped to the drive's maximum
SW_FOLLOWS_TARGET = 0x1000        # CSV: the drive follows the target velocity


class AbortConnectionOption(IntEnum):
    """0x6007: what the drive does when its master is lost (heartbeat consumer timeout)."""
    NO_ACTION = 0
    FAULT = 1
    DISABLE_VOLTAGE = 2
    QUICK_STOP = 3
