"""python-can file plugins for ``.mcap``: ``can.logger``, ``can.player`` and ``can.logconvert`` read and
write the raw-frame channel (``/can``, schema ``motioncard.CanFrame``) of motioncard's recordings.

Registered under the entry point groups ``can.io.message_writer`` and ``can.io.message_reader`` with
the key ``.mcap``. The reader reads any motioncard recording, unfinished ones included (it keeps what
``driver.recording.reader`` recovers); the writer writes a file that the reader, ``motioncard export`` and
Foxglove understand.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterator

import can
from can.io.generic import MessageReader, SizedMessageWriter
from mcap.writer import CompressionType, Writer

from driver.recording import schema as logschema
from driver.recording.frames import frame_json, frame_message
from driver.recording.reader import read_log

_dumps = json.JSONEncoder(separators=(",", ":")).encode


class McapWriter(SizedMessageWriter):
    """``can.Logger("x.mcap")``: every message to the ``/can`` channel of a new MCAP file."""

    def __init__(self, file: Any, **kwargs: Any) -> None:
        from machine.version import __version__
        self._close = isinstance(file, (str, Path))
        self.file = open(file, "wb") if self._close else file
        self._mcap = Writer(self.file, compression=CompressionType.ZSTD)
        self._mcap.start(profile="", library=f"motioncard {__version__} (python-can writer)")
        schema = self._mcap.register_schema("motioncard.CanFrame", "jsonschema",
                                            logschema.schema_bytes("motioncard.CanFrame"))
        self._channel = self._mcap.register_channel(logschema.CAN_TOPIC, "json", schema)
        self._mcap.add_metadata("software", {"writer": "motioncard python-can MCAP writer", "python-can": can.__version__})
        self._finished = False

    def on_message_received(self, msg: can.Message) -> None:
        """Write ``msg`` to the file (python-can's ``Listener`` interface), at its own timestamp."""
        t_ns = int(round(msg.timestamp * 1e9))
        channel = "" if msg.channel is None else str(msg.channel)
        self._mcap.add_message(self._channel, log_time=t_ns, publish_time=t_ns,
                               data=_dumps(frame_json(msg, t_ns, channel)).encode())

    def file_size(self) -> int:
        """Bytes written so far (python-can's size-based rotation asks)."""
        return self.file.tell()

    def stop(self) -> None:
        """Finish the file (summary and footer) and close it."""
        if not self._finished:
            self._finished = True
            self._mcap.finish()
            if self._close:
                self.file.close()


class McapReader(MessageReader):
    """``can.LogReader("x.mcap")``: the raw frames of a motioncard recording, in time order."""

    def __init__(self, file: Any, **kwargs: Any) -> None:
        path = file if isinstance(file, (str, Path)) else getattr(file, "name", None)
        if path is None:
            raise ValueError("the MCAP reader needs a file name")
        self.contents = read_log(path, {logschema.CAN_TOPIC})

    def __iter__(self) -> Iterator[can.Message]:
        frames = sorted(self.contents.decoded(logschema.CAN_TOPIC), key=lambda m: m["timestamp_ns"])
        for m in frames:
            yield frame_message(m)

    def stop(self) -> None:
        """Nothing to release: the file was read when iterated."""
        pass
