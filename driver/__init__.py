"""The host side, one subpackage per concern, lowest first (docs/architecture.md has the import rules):

* ``driver.protocol``  frame identifiers, the byte codec, the DBC file, bus load (shared with the emulator)
* ``driver.bus``       choosing a python-can bus, the local AF_UNIX bus, the fault-injecting bus
* ``driver.card``      ``MotionCard`` (volts, millimetres), the ``CardBackend`` seam, D/A, real-time settings
* ``driver.motion``    trajectories, path segments, G-code
* ``driver.control``   the 1 ms scheduler, the per-axis controller, control blocks, PID
* ``driver.recording`` MCAP schema, shared-memory hand-off, recorder, writer process, reader, run logs
* ``driver.analysis``  metrics, ISO 230-4 circular test, reports, plots, replay, export
"""
