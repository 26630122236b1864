"""The error types every part of motioncard raises for bad input.

Each message is one line that names the bad value and what would have been accepted; the command
line prints it after ``motioncard: error:`` and exits with status 2, without a traceback.
"""


class MotionCardError(Exception):
    """Base of every expected, user-facing error."""


class MachineError(MotionCardError):
    """A machine description (TOML) is malformed or physically impossible."""


class DesignError(MotionCardError):
    """A control design cannot be computed for the given models and settings."""


class BusError(MotionCardError):
    """The CAN bus failed the run: as python-can's ``CanInitializationError`` and ``CanOperationError``,
    told apart below, in one line."""


class BusInitializationError(BusError):
    """The bus cannot be used: its configuration names no usable interface, or it cannot be opened
    (the interface, the channel, the kernel's SocketCAN, the local bus's directory)."""


class DeviceError(MotionCardError):
    """A node on the bus is not what the machine file says it is (its device type, units, ranges or
    profile), or it does not answer its SDO."""


class PluginError(MotionCardError):
    """A plug-in (a card backend or a control case from an entry point) failed to import, to design,
    to open its card, or returned what it should not; the built-in ones still work."""


class RunError(MotionCardError):
    """A run cannot start or was lost around the control loop: the emulator process exited or its
    nodes did not answer, other nodes already answer on the bus, the machine file changed on disk."""
