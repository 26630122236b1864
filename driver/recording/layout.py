"""The record layout of the log hand-off: what the control loop packs and the writer process unpacks.

One tick record is the scheduler's timing (``TICK_FIELDS``) followed by one ``AXIS_DTYPE`` row per
axis, packed with a single ``struct.pack_into``; a frame record is one raw CAN frame; an event
record one ``foxglove.Log`` line. The ``C_*`` slots index the shared control block through which
the recorder asks the writer to stop and the writer reports its counters. Producer
(driver/recording/recorder.py) and consumer (driver/recording/writer.py) both read this module and
not each other.
"""

from __future__ import annotations

import struct

import numpy as np

TICK_FORMAT = "<qqdddddqqq"
TICK_FIELDS = [("tick", "<i8"), ("sync", "<i8"), ("t_planned", "<f8"), ("t_sync", "<f8"), ("t_feedback", "<f8"),
               ("t_commands", "<f8"), ("handoff", "<f8"), ("fresh_axes", "<i8"), ("feedback", "<i8"), ("missed", "<i8")]
AXIS_FORMAT = "11dqqq"
AXIS_DTYPE = np.dtype([("ref", "<f8"), ("shaped", "<f8"), ("pos", "<f8"), ("perr", "<f8"), ("vel", "<f8"),
                       ("u", "<f8"), ("dhat", "<f8"), ("applied", "<f8"), ("volts", "<f8"), ("friction", "<f8"),
                       ("coupling", "<f8"), ("code", "<i8"), ("fresh", "<i8"), ("status", "<i8")])
N_TICK_VALUES = len(TICK_FIELDS)
N_AXIS_VALUES = len(AXIS_DTYPE.names)

FRAME = struct.Struct("<qIBBBx64s")
FRAME_DTYPE = np.dtype([("t_ns", "<i8"), ("id", "<u4"), ("flags", "u1"), ("dlc", "u1"), ("len", "u1"),
                        ("pad", "u1"), ("data", "V64")])
F_EXTENDED, F_REMOTE, F_ERROR, F_FD, F_BRS, F_ESI, F_TX = 1, 2, 4, 8, 16, 32, 64

EVENT = struct.Struct("<qB7x32s216s")
EVENT_DTYPE = np.dtype([("t_ns", "<i8"), ("level", "u1"), ("pad", "V7"), ("name", "S32"), ("message", "S216")])
EVENT_NAME_BYTES, EVENT_MESSAGE_BYTES = 32, 216

# the ``feedback`` field of a tick record: FeedbackStatus by index
FEEDBACK_NAMES = ("fresh", "partial", "timeout")

# the shared control block: requests and the writer's report; C_LIVE* report the live view's start
# (C_LIVE: LIVE_PENDING until the writer has tried, then LIVE_SERVING or LIVE_FAILED; C_LIVE_PORT the
# port it serves on; C_LIVE_ERRNO why it failed, 0 unknown; C_LIVE_SENT messages queued for viewers)
(C_STOP, C_DONE, C_MESSAGES, C_LOST_TICKS, C_LOST_FRAMES, C_LOST_EVENTS, C_FLUSHES, C_ERROR,
 C_LIVE, C_LIVE_PORT, C_LIVE_ERRNO, C_LIVE_SENT) = range(12)
CONTROL_SLOTS = 12
LIVE_PENDING, LIVE_SERVING, LIVE_FAILED = 0, 1, 2


def tick_layout(n_axes: int) -> tuple[struct.Struct, np.dtype]:
    """The packed ``struct`` and the matching numpy dtype of one tick record for ``n_axes`` axes."""
    return (struct.Struct(TICK_FORMAT + AXIS_FORMAT * n_axes),
            np.dtype(TICK_FIELDS + [("axes", AXIS_DTYPE, (n_axes,))]))
