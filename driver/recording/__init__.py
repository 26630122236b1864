"""MCAP recording: channel schemas, the shared-memory hand-off and its record layout, the recorder, the
writer process, the reader, the python-can ``.mcap`` plugin and the run description read back from a log."""
