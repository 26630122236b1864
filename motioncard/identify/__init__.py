"""``motioncard identify``: excite the axes over the bus, fit their velocity loops, write the machine file."""
