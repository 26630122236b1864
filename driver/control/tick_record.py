"""What the scheduler hands its sink (the recorder) after every tick.

One ``TickRecord`` per scheduler, filled in place each tick and never reallocated: the timing of the
tick as scalars, and live views of the per-axis state (the controller's axes, the card's D/A codes,
positions, freshness and status words). A sink reads it inside ``tick`` and must copy what it keeps:
the next tick overwrites it.
"""

from __future__ import annotations

from typing import Sequence

from driver.card.motion_card import FeedbackStatus, MotionCard
from driver.control.controller import AxisController, Controller


class TickRecord:
    """One tick, as the scheduler hands it to its sink (see the module docstring)."""
    __slots__ = ("tick", "sync", "t_planned_s", "t_sync_s", "t_feedback_s", "t_commands_s", "handoff_s",
                 "feedback", "missed_slots", "axes", "signals", "codes", "positions_mm", "fresh", "status")

    def __init__(self, card: MotionCard, controller: Controller):
        self.tick = 0                       # tick index in the trajectory
        self.sync = 0                       # SYNC counter of the tick (1..240)
        self.t_planned_s = 0.0              # planned SYNC time (scheduler clock, s)
        self.t_sync_s = 0.0                 # when the SYNC left
        self.t_feedback_s = 0.0             # when the feedback was in (or the wait ended)
        self.t_commands_s = 0.0             # when the last command left
        self.handoff_s = 0.0                # duration of the previous tick's hand-off to the sink
        self.feedback = FeedbackStatus.TIMEOUT
        self.missed_slots = 0               # real-time grid slots skipped so far
        self.axes: Sequence[AxisController] = controller.axes   # reference, shaped, position, error, ...
        self.signals = controller.sig       # the same signals as rows: (axes, kernels.N_SIG), columns G_*
        self.codes: Sequence[int] = card.codes                  # D/A codes written this tick
        self.positions_mm: Sequence[float] = card.position_mm   # measured positions, mm
        self.fresh: Sequence[bool] = card.fresh                 # per axis: the value belongs to this tick
        self.status: Sequence[int] = card.status                # per axis: the node's latest status word
