"""Reading motioncard's MCAP files, including unfinished ones (writer killed, file cut short).

``read_log`` walks the file record by record with the mcap stream reader, keeping every complete
chunk; at the first incomplete or corrupt record it stops and says how much it recovered. A file
that is not MCAP at all is a ``LogError`` with a clear message; nothing here can loop forever (every
step consumes bytes and no record may claim more than the file holds).
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from machine.errors import MotionCardError


class LogError(MotionCardError):
    """The file is not a readable MCAP recording."""


@dataclass
class Recovery:
    """How much of a file was readable."""
    size_bytes: int
    complete: bool                 # the footer was reached: the writer finished the file
    chunks: int                    # complete chunks read
    messages: int
    bytes_read: int                # up to the end of the last good record
    stopped_because: str = ""      # why reading stopped early ("" when complete)

    def describe(self) -> str:
        """How complete the file was, in one line."""
        if self.complete:
            return f"complete file: {self.messages} messages in {self.chunks} chunks"
        pct = 100.0 * self.bytes_read / self.size_bytes if self.size_bytes else 0.0
        return (f"unfinished file: recovered {self.messages} messages in {self.chunks} complete chunks, "
                f"{self.bytes_read} of {self.size_bytes} bytes ({pct:.1f} %); stopped: {self.stopped_because}")


@dataclass
class LogMessage:
    """One recorded message: topic, schema name, log and publish time (ns), JSON payload bytes."""

    topic: str
    schema: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes

    def json(self) -> Any:
        """The message's JSON payload, decoded."""
        return json.loads(self.data)


@dataclass
class LogContents:
    """What could be read of a recording: messages by topic, metadata, schemas and how complete it was.

    Attributes
    ----------
    path : str
        The file read.
    recovery : Recovery
        How complete the file was and what reading it recovered.
    metadata : dict[str, dict[str, str]]
        The MCAP metadata records by name.
    schemas : dict[str, tuple[str, bytes]]
        Name -> (encoding, data)
    channels : dict[str, str]
        Topic -> schema name.
    messages : dict[str, list[LogMessage]]
        The messages by topic, in log-time order.
    """

    path: str
    recovery: Recovery
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    schemas: dict[str, tuple[str, bytes]] = field(default_factory=dict)
    channels: dict[str, str] = field(default_factory=dict)
    messages: dict[str, list[LogMessage]] = field(default_factory=lambda: defaultdict(list))

    def topic(self, name: str) -> list[LogMessage]:
        """The messages on topic ``name``, in log order (none: an empty list)."""
        return self.messages.get(name, [])

    def decoded(self, name: str) -> list[Any]:
        """The JSON messages on topic ``name``, decoded."""
        return [m.json() for m in self.topic(name)]


class _Counting:
    """A binary stream wrapper that knows how many bytes were consumed."""

    def __init__(self, f):
        self.f = f
        self.count = 0

    def read(self, n: int = -1) -> bytes:
        b = self.f.read(n)
        self.count += len(b)
        return b

    def readable(self) -> bool:
        return True


def iter_records(path: str | Path, recovery: Recovery) -> Iterator[object]:
    """Records of the file, chunks broken up; fills ``recovery`` as it goes; never raises on truncation."""
    size = recovery.size_bytes
    with open(path, "rb") as f:
        stream = _Counting(f)
        reader = StreamReader(stream, emit_chunks=True, validate_crcs=False, record_size_limit=max(size, 1))
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception as exc:           # corrupt chunk: stop here, keep what came before
                        recovery.stopped_because = f"corrupt chunk ({type(exc).__name__})"
                        return
                    recovery.chunks += 1
                    recovery.bytes_read = stream.count
                    yield from inner
                    continue
                recovery.bytes_read = stream.count
                if isinstance(record, Footer):
                    recovery.complete = True
                yield record
        except McapError as exc:
            if recovery.bytes_read == 0 and not recovery.chunks:
                raise LogError(f"{path}: not an MCAP file ({exc})") from None
            recovery.stopped_because = f"{type(exc).__name__}: {exc}"
        except (EOFError, ValueError, UnicodeDecodeError, KeyError, IndexError, OSError) as exc:
            recovery.stopped_because = f"truncated or corrupt record ({type(exc).__name__})"
        except Exception as exc:                      # struct.error and friends from a cut record
            recovery.stopped_because = f"truncated or corrupt record ({type(exc).__name__})"


def read_log(path: str | Path, topics: set[str] | None = None) -> LogContents:
    """Everything readable in the MCAP file ``path`` (only ``topics`` when given), also of a file cut
    short or damaged: ``LogContents.recovery`` says what was recovered."""
    path = str(path)
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from None
    with open(path, "rb") as f:
        head = f.read(8)
    if head[:5] != b"\x89MCAP":
        raise LogError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
    recovery = Recovery(size_bytes=size, complete=False, chunks=0, messages=0, bytes_read=0)
    out = LogContents(path=path, recovery=recovery)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    for record in iter_records(path, recovery):
        if isinstance(record, Schema):
            schemas[record.id] = record
            out.schemas[record.name] = (record.encoding, record.data)
        elif isinstance(record, Channel):
            channels[record.id] = record
            schema = schemas.get(record.schema_id)
            out.channels[record.topic] = schema.name if schema else ""
        elif isinstance(record, Message):
            ch = channels.get(record.channel_id)
            if ch is None:
                continue
            if topics is not None and ch.topic not in topics:
                recovery.messages += 1
                continue
            out.messages[ch.topic].append(LogMessage(ch.topic, out.channels.get(ch.topic, ""), record.log_time,
                                                     record.publish_time, record.data))
            recovery.messages += 1
        elif isinstance(record, Metadata):
            out.metadata[record.name] = dict(record.metadata)
        elif isinstance(record, DataEnd):
            pass
    if not recovery.complete and not recovery.stopped_because:
        recovery.stopped_because = "end of file before the footer (writer did not finish)"
    return out
