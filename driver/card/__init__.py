"""``MotionCard`` (D/A volts out, encoder millimetres in), the ``CardBackend`` seam and its CAN backend,
the D/A converter model and the real-time process settings."""
