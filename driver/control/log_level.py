"""The severity of an event, as Foxglove's ``foxglove.Log`` message numbers it (its ``level`` field)."""

from enum import IntEnum


class LogLevel(IntEnum):
    """The levels of the log's events (Foxglove's Log levels, so that its viewer shows them as such)."""
    UNKNOWN = 0
    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5
