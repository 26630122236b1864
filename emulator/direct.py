"""The emulated axes stepped directly, without nodes or frames: the pure simulation.

``DirectAxes`` holds one ``AxisPlant`` per axis (the same plant, seeds and encoder as the emulator's
nodes) and satisfies the driver's ``SteppedAxes`` protocol (driver/card/stepped_backend.py) by
shape, not by import: ``SteppedBackend(DirectAxes(machine), node_ids, clock)`` is a motion card whose
axes are this model, which is how ``motioncard bench`` measures the pure-simulation throughput.
"""

from __future__ import annotations

from typing import Sequence

from machine.model import Machine

from .plant import AxisPlant, axis_seed


class DirectAxes:
    """The machine's emulated axes, stepped directly (``SteppedAxes`` for a ``SteppedBackend``)."""

    def __init__(self, machine: Machine):
        self.plants = [AxisPlant(a, machine.emulator, machine.period_s, axis_seed(machine.emulator.seed, a.index))
                       for a in machine.axes]
        self.node_ids = [a.node_id for a in machine.axes]
        self.exact = not machine.emulator.encoder_quantization
        self.counts = [0] * len(self.plants)          # int32 encoder counts after the latest step
        self.positions_mm = [0.0] * len(self.plants)  # measured positions after the latest step, mm

    def step(self, codes: Sequence[int], enabled: Sequence[bool]) -> None:
        """One sampling period for every axis: plant i driven by D/A code ``codes[i]`` when ``enabled[i]``."""
        counts, positions = self.counts, self.positions_mm
        for i, p in enumerate(self.plants):
            p.step(codes[i], enabled[i])
            counts[i] = p.count                       # already wrapped to int32 by the encoder
            positions[i] = p.measured_mm

    def reset(self) -> None:
        """Every plant back to rest at position zero."""
        for p in self.plants:
            p.reset()
