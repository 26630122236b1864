"""The emulated axes stepped directly, without nodes or frames: the pure simulation.

``DirectAxes`` holds one ``AxisPlant`` per axis (the same plant, seeds and encoder as the emulator's
nodes), all of them lanes of one pair of plant-kernel arrays (``plant_lanes``): a step is one
compiled ``plant_kernel.tick`` of every axis. It satisfies the driver's ``SteppedAxes`` protocol
(driver/card/stepped_backend.py) by shape, not by import: ``SteppedBackend(DirectAxes(machine),
node_ids, clock)`` is a motion card whose axes are this model, which is how ``motioncard bench``
measures the pure-simulation throughput.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from machine.model import Machine

from .plant import AxisPlant, axis_seed, plant_lanes
from .plant_kernel import X_COUNT, X_MEASURED, tick


class DirectAxes:
    """The machine's emulated axes, stepped directly (``SteppedAxes`` for a ``SteppedBackend``)."""

    def __init__(self, machine: Machine):
        """Parameters
        ----------
        machine : Machine
            The machine whose axes are modelled (as the emulator models them, without a bus).
        """
        self.plants = [AxisPlant(a, machine.emulator, machine.period_s, axis_seed(machine.emulator.seed, a.index))
                       for a in machine.axes]
        self.par, self.st = plant_lanes(self.plants)
        self.node_ids = [a.node_id for a in machine.axes]
        self.exact = not machine.emulator.encoder_quantization
        n = len(self.plants)
        self._codes, self._enabled, self._reported = np.zeros(n), np.zeros(n), np.zeros(n)
        self.counts = [0] * n                         # int32 encoder counts after the latest step
        self.positions_mm = [0.0] * n                 # measured positions after the latest step, mm

    def step(self, codes: Sequence[int], enabled: Sequence[bool]) -> None:
        """One sampling period for every axis: plant i driven by D/A code ``codes[i]`` when ``enabled[i]``."""
        self._codes[:] = codes
        self._enabled[:] = enabled
        tick(self.par, self.st, self._codes, self._enabled, self._reported)
        self.counts = [int(c) for c in self.st[:, X_COUNT].tolist()]   # already wrapped to int32 by the encoder
        self.positions_mm = self.st[:, X_MEASURED].tolist()

    def reset(self) -> None:
        """Every plant back to rest at position zero."""
        for p in self.plants:
            p.reset()
