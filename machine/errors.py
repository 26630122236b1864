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
