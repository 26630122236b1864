"""Exports of a recording: CSV per channel, and raw frames as a candump ``-L`` log.

candump ``-L`` lines are ``(seconds.microseconds) interface ID#DATA`` (``ID##FDATA`` for CAN FD with
the flags nibble F, ``ID#R`` for remote frames; 3 hex digits for 11-bit identifiers, 8 for 29-bit),
which can-utils' ``canplayer`` replays and ``cantools decode`` decodes. python-can's
``CanutilsLogWriter`` writes them.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import Any

from can.io.canutils import CanutilsLogWriter

from driver.recording.frames import frame_message
from driver.recording.reader import LogContents
from driver.recording.schema import CAN_TOPIC
from machine.errors import MotionCardError

INTERFACE_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,14}$")


def _flatten(obj: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in obj.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def export_csv(contents: LogContents, out_dir: str | Path) -> list[Path]:
    """One CSV per channel (``/axis/x`` -> ``axis_x.csv``), columns log_time_ns, publish_time_ns, fields."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MotionCardError(f"{out}: cannot create: {exc.strerror or exc}") from None
    files = []
    for topic, msgs in contents.messages.items():
        if not msgs:
            continue
        rows = [_flatten(m.json()) for m in msgs]
        fields = list(rows[0])
        for r in rows[1:]:
            for k in r:
                if k not in fields:
                    fields.append(k)
        path = out / (topic.strip("/").replace("/", "_") + ".csv")
        with open(path, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["log_time_ns", "publish_time_ns", *fields])
            for m, r in zip(msgs, rows):
                w.writerow([m.log_time_ns, m.publish_time_ns, *(r.get(k, "") for k in fields)])
        files.append(path)
    return files


def export_candump(contents: LogContents, path: str | Path, interface: str = "vcan0",
                   directions: tuple[str, ...] = ("rx", "tx")) -> int:
    """Write the raw frames in ``directions`` as a candump ``-L`` log on ``interface``, with python-can's
    own ``CanutilsLogWriter`` (each line ends in R or T, the direction, which canplayer and cantools
    ignore); return how many were written."""
    if not INTERFACE_RE.match(interface):
        raise MotionCardError(f"interface name {interface!r}: must look like a Linux interface name (e.g. vcan0)")
    frames = sorted((m for m in contents.decoded(CAN_TOPIC) if m["direction"] in directions),
                    key=lambda m: m["timestamp_ns"])
    try:
        with CanutilsLogWriter(path, channel=interface) as writer:
            for m in frames:
                writer.on_message_received(frame_message(m, keep_channel=False))
    except OSError as exc:
        raise MotionCardError(f"{path}: cannot write: {exc.strerror or exc}") from None
    return len(frames)
