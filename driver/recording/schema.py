"""Channels and JSON schemas of motioncard's MCAP recordings (docs/architecture.md, MCAP conventions).

Every channel carries JSON (``message_encoding = "json"``) with a named, registered jsonschema
schema, which Foxglove, Lichtblick and PlotJuggler decode. Times: ``log_time`` is the host receive
time, ``publish_time`` the sample time, both in ns since the Unix epoch.

| topic           | schema                  | one message per                                   |
|-----------------|-------------------------|---------------------------------------------------|
| /axis/<name>    | motioncard.AxisSample   | tick and axis                                     |
| /timing         | motioncard.TickTiming   | tick                                              |
| /path           | motioncard.PathError    | tick (contour and tracking error)                 |
| /can            | motioncard.CanFrame     | raw CAN frame, either direction                   |
| /events         | foxglove.Log            | event (fault, loss, boot-up, start, stop, ...)    |

File metadata records: ``machine`` (name, source, toml), ``design`` (json), ``software`` (versions),
``run`` (case, feed, radius, mode, bus, trajectory, start time).
"""

from __future__ import annotations

import json

NUM = {"type": "number"}
INT = {"type": "integer"}
BOOL = {"type": "boolean"}


def _object(title: str, description: str, props: dict) -> dict:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "description": description,
            "type": "object", "properties": props, "required": list(props), "additionalProperties": False}


AXIS_FIELDS = {
    "tick": INT, "sync": INT,
    "reference_mm": NUM, "shaped_reference_mm": NUM, "position_mm": NUM,
    "position_error_mm": NUM, "tracking_error_mm": NUM, "velocity_mm_s": NUM,
    "controller_output_mm_s": NUM, "disturbance_estimate_mm_s": NUM,
    "applied_command_mm_s": NUM, "friction_feedforward_mm_s": NUM, "coupling_mm_s": NUM,
    "dac_v": NUM, "dac_code": INT, "fresh": BOOL, "status": INT,
}
TIMING_FIELDS = {
    "tick": INT, "sync": INT, "planned_ns": INT, "actual_ns": INT, "lateness_us": NUM,
    "feedback_ns": INT, "rtt_us": NUM, "compute_us": NUM, "handoff_us": NUM,
    "fresh_axes": INT, "feedback": {"type": "string", "enum": ["fresh", "partial", "timeout"]},
    "missed_slots": INT,
}
PATH_FIELDS = {"tick": INT, "contour_error_mm": NUM, "tracking_error_mm": NUM, "measured": BOOL}
FRAME_FIELDS = {
    "timestamp_ns": INT, "id": INT, "extended": BOOL, "remote": BOOL, "error": BOOL, "fd": BOOL,
    "brs": BOOL, "esi": BOOL, "dlc": INT, "data": {"type": "string", "pattern": "^([0-9a-f]{2})*$"},
    "direction": {"type": "string", "enum": ["rx", "tx"]}, "channel": {"type": "string"},
}
FOXGLOVE_LOG = {
    "$schema": "https://json-schema.org/draft/2020-12/schema", "title": "foxglove.Log",
    "description": "A log message", "type": "object",
    "properties": {
        "timestamp": {"type": "object", "title": "time", "properties": {"sec": INT, "nsec": INT},
                      "required": ["sec", "nsec"]},
        "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5],
                  "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string"}, "name": {"type": "string"}, "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}

SCHEMAS = {
    "motioncard.AxisSample": _object("motioncard.AxisSample", "One axis at one control tick", AXIS_FIELDS),
    "motioncard.TickTiming": _object("motioncard.TickTiming", "Scheduler timing of one tick", TIMING_FIELDS),
    "motioncard.PathError": _object("motioncard.PathError", "Contour and tracking error of one tick", PATH_FIELDS),
    "motioncard.CanFrame": _object("motioncard.CanFrame", "One raw CAN frame", FRAME_FIELDS),
    "foxglove.Log": FOXGLOVE_LOG,
}

TIMING_TOPIC = "/timing"
PATH_TOPIC = "/path"
CAN_TOPIC = "/can"
EVENTS_TOPIC = "/events"


def axis_topic(name: str) -> str:
    """The MCAP topic of axis ``name``'s signals."""
    return f"/axis/{name}"


def topics(axis_names) -> dict[str, str]:
    """topic -> schema name, in registration order."""
    out = {axis_topic(n): "motioncard.AxisSample" for n in axis_names}
    out.update({TIMING_TOPIC: "motioncard.TickTiming", PATH_TOPIC: "motioncard.PathError",
                CAN_TOPIC: "motioncard.CanFrame", EVENTS_TOPIC: "foxglove.Log"})
    return out


def schema_bytes(name: str) -> bytes:
    """The JSON schema ``name`` as the log stores it (compact)."""
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()
