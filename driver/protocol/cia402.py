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
    """0x6060 / 0x6061 modes of operation."""
    NO_MODE = 0
    PROFILE_POSITION = 1
    VELOCITY = 2
    PROFILE_VELOCITY = 3
    PROFILE_TORQUE = 4
    HOMING = 6
    INTERPOLATED_POSITION = 7
    CYCLIC_SYNCHRONOUS_POSITION = 8
    CYCLIC_SYNCHRONOUS_VELOCITY = 9
    CYCLIC_SYNCHRONOUS_TORQUE = 10


# what the emulated drive offers: its servo pack is a velocity loop, so no torque mode (4, 10) and
# no vl mode (2, the frequency-converter profile)
DRIVE_MODES = (Mode.PROFILE_POSITION, Mode.PROFILE_VELOCITY, Mode.HOMING, Mode.INTERPOLATED_POSITION,
               Mode.CYCLIC_SYNCHRONOUS_POSITION, Mode.CYCLIC_SYNCHRONOUS_VELOCITY)
TORQUE_MODES = (Mode.PROFILE_TORQUE, Mode.CYCLIC_SYNCHRONOUS_TORQUE)


def supported_mode_bit(mode: Mode) -> int:
    """The bit of ``mode`` in 0x6502 (supported drive modes): PP 0, PV 2, HM 5, IP 6, CSP 7, CSV 8, CST 9."""
    return 1 << (int(mode) - 1)


def supported_modes_word(modes=DRIVE_MODES) -> int:
    """0x6502 for ``modes``."""
    word = 0
    for m in modes:
        word |= supported_mode_bit(m)
    return word


class HomingMethod(IntEnum):
    """0x6098 homing methods the emulated drive implements (CiA 402 numbering)."""
    NEGATIVE_LIMIT_INDEX = 1
    POSITIVE_LIMIT_INDEX = 2
    POSITIVE_HOME_INDEX_LEFT = 3           # positive home switch, index pulse on the switch edge's negative side
    POSITIVE_HOME_INDEX_RIGHT = 4
    NEGATIVE_HOME_INDEX_RIGHT = 5
    NEGATIVE_HOME_INDEX_LEFT = 6
    NEGATIVE_LIMIT = 17
    POSITIVE_LIMIT = 18
    POSITIVE_HOME_LEFT = 19
    POSITIVE_HOME_RIGHT = 20
    NEGATIVE_HOME_RIGHT = 21
    NEGATIVE_HOME_LEFT = 22
    NEGATIVE_INDEX = 33
    POSITIVE_INDEX = 34
    CURRENT_POSITION_OBSOLETE = 35
    CURRENT_POSITION = 37


class QuickStopOption(IntEnum):
    """0x605A: how a quick stop (and a limit switch reached) stops the axis."""
    DISABLE_DRIVE = 0                      # amplifier off at once: the axis coasts
    SLOW_DOWN_RAMP = 1                     # 0x6084 deceleration, then SWITCH ON DISABLED
    QUICK_STOP_RAMP = 2                    # the quick stop ramp, then SWITCH ON DISABLED (default)
    SLOW_DOWN_RAMP_STAY = 5                # ... and stay in QUICK STOP ACTIVE
    QUICK_STOP_RAMP_STAY = 6


class MotionProfileType(IntEnum):
    """0x6086: the ramps of modes 1 and 3. Only the linear ramp (trapezoidal velocity) is offered."""
    LINEAR_RAMP = 0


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
        """The statusword bits that show the state."""
        return self.value[1]

    @classmethod
    def from_statusword(cls, statusword: int) -> "DriveState | None":
        """The state ``statusword`` shows, or None when its bits match none."""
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
CW_NEW_SET_POINT = 0x0010         # PP: new set-point (rising edge); HM: start homing; IP: enable interpolation
CW_CHANGE_SET_IMMEDIATELY = 0x0020  # PP: a new set-point replaces the one in progress at once
CW_RELATIVE = 0x0040              # PP: the target is relative to the previous target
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
SW_TARGET_REACHED = 0x0400        # PP, PV, HM, CSP: target (position, velocity, zero when halted) reached
SW_INTERNAL_LIMIT = 0x0800        # a target clipped (0x6080, 0x607F, 0x607D) or a limit switch active
SW_FOLLOWS_TARGET = 0x1000        # CSV, CSP: the drive follows the target
SW_SET_POINT_ACKNOWLEDGE = 0x1000  # PP: the set-point was taken over
SW_SPEED_ZERO = 0x1000            # PV: |velocity actual| within the threshold 0x606F
SW_HOMING_ATTAINED = 0x1000       # HM
SW_IP_ACTIVE = 0x1000             # IP: interpolation enabled
SW_FOLLOWING_ERROR = 0x2000       # PP, IP, CSP: following error beyond 0x6065 for 0x6066
SW_HOMING_ERROR = 0x2000          # HM


EMCY_FOLLOWING_ERROR = 0x8611     # position loop: following error beyond 0x6065 (a fault)
EMCY_REFERENCE_LIMIT = 0x8612     # a limit switch reached: the drive stopped itself (quick stop), no fault
EMCY_EXTERNAL = 0x9000            # external error: here the machine's E-stop input (quick stop, no fault)
DI_NEGATIVE_LIMIT = 0x1           # 0x60FD digital inputs
DI_POSITIVE_LIMIT = 0x2
DI_HOME_SWITCH = 0x4
DI_ESTOP = 0x10000                # bit 16, manufacturer-specific: the emulated drives' E-stop input


class AbortConnectionOption(IntEnum):
    """0x6007: what the drive does when its master is lost (heartbeat consumer timeout)."""
    NO_ACTION = 0
    FAULT = 1
    DISABLE_VOLTAGE = 2
    QUICK_STOP = 3
