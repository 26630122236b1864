"""The one codec between a raw CAN frame and its JSON message on the ``/can`` channel.

The layout is the ``motioncard.CanFrame`` schema of driver/recording/schema.py: timestamp in ns,
identifier, the flags as booleans, dlc, the data as hex, the direction seen from motioncard ("tx": sent
by it) and the channel it was on. The log writer, the python-can ``.mcap`` plugin, replay and the
candump export all go through here.
"""

from __future__ import annotations

from typing import Any

import can


def frame_fields(timestamp_ns: int, can_id: int, *, extended: bool, remote: bool, error: bool, fd: bool,
                 brs: bool, esi: bool, dlc: int, data: bytes, tx: bool, channel: str) -> dict[str, Any]:
    """The JSON message of one frame (``data`` empty for a remote frame)."""
    return {"timestamp_ns": timestamp_ns, "id": can_id, "extended": extended, "remote": remote, "error": error,
            "fd": fd, "brs": brs, "esi": esi, "dlc": dlc, "data": data.hex(), "direction": "tx" if tx else "rx",
            "channel": channel}


def frame_json(msg: can.Message, timestamp_ns: int, channel: str) -> dict[str, Any]:
    """The JSON message of a python-can ``Message`` (its ``is_rx`` gives the direction)."""
    return frame_fields(timestamp_ns, msg.arbitration_id, extended=bool(msg.is_extended_id),
                        remote=bool(msg.is_remote_frame), error=bool(msg.is_error_frame), fd=bool(msg.is_fd),
                        brs=bool(msg.bitrate_switch), esi=bool(msg.error_state_indicator), dlc=int(msg.dlc),
                        data=b"" if msg.is_remote_frame else bytes(msg.data), tx=not msg.is_rx, channel=channel)


def frame_message(m: dict[str, Any], keep_channel: bool = True) -> can.Message:
    """The python-can ``Message`` of a JSON frame. ``keep_channel=False`` leaves ``channel`` unset, for
    sending on another bus (socketcan sends a message with a channel to that interface)."""
    channel = (m.get("channel") or None) if keep_channel else None
    return can.Message(timestamp=m["timestamp_ns"] / 1e9, arbitration_id=m["id"], is_extended_id=m["extended"],
                       is_remote_frame=m["remote"], is_error_frame=m["error"], is_fd=m["fd"], bitrate_switch=m["brs"],
                       error_state_indicator=m["esi"], dlc=m["dlc"], data=b"" if m["remote"] else bytes.fromhex(m["data"]),
                       is_rx=m["direction"] == "rx", channel=channel)
