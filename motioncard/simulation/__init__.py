"""Simulation without a bus: the batch simulator, many members per compiled step (batch)."""
