"""``MotionCard``: D/A outputs in volts and encoder inputs in millimetres, cycle by cycle.

A cycle is ``sync()`` (latch the encoders), ``read_feedback(timeout_s)`` (wait, bounded, for the
values of this cycle), then ``write_volts`` for every axis before the next ``sync()``. Hardware is
behind the ``CardBackend`` seam (driver/card/backend.py). Positions are unwrapped across the int32
wrap-around of the encoder counters; each value carries ``fresh`` (it belongs to this cycle, by the
SYNC counter it echoes). Expected faults are counters and statuses: a timeout returns
``FeedbackStatus.TIMEOUT``, an out-of-range voltage is clamped and counted.
"""

from __future__ import annotations

from enum import Enum

from driver.card.backend import CardBackend, NodeInfo
from driver.card.dac import DacConverter
from driver.protocol.codec import wrap_int32
from driver.protocol.ids import CW_FAULT_RESET, ControlWord, NmtState, next_sync_counter
from machine.errors import MotionCardError
from machine.model import Machine

START_RETRY_S = 0.25          # NMT start again if the nodes are not OPERATIONAL by then


class FeedbackStatus(Enum):
    """What ``read_feedback`` got this cycle."""
    FRESH = "fresh"          # every axis answered this cycle
    PARTIAL = "partial"      # some did
    TIMEOUT = "timeout"      # none did before the deadline


class MotionCard:
    """The motion card a controller sees: per axis a D/A output in volts and an encoder input in mm.

    One cycle is ``sync()``, ``read_feedback(timeout_s)``, then ``write_volts`` (or ``write_code``) for
    every axis before the next ``sync()``. ``position_mm``, ``fresh``, ``status`` and ``codes`` are
    per-axis lists updated in place each cycle. Hardware is behind ``backend`` (a ``CardBackend``)."""

    def __init__(self, backend: CardBackend, machine: Machine):
        """Parameters
        ----------
        backend : CardBackend
            What moves the axes: a bus backend (``CanBackend``, ``Cia402Backend``, ``IoBackend``), a
            ``SteppedBackend`` or a plug-in's.
        machine : Machine
            The machine whose axes the backend serves, in its order: their D/A ranges and encoder scales.
        """
        if len(backend.node_ids) != len(machine.axes):
            raise MotionCardError(f"backend has {len(backend.node_ids)} nodes, machine {len(machine.axes)} axes")
        self.backend = backend
        self.machine = machine
        n = len(machine.axes)
        self.axis_names = machine.axis_names
        self.dacs = [DacConverter(a.command) for a in machine.axes]
        self._cpm = [a.counts_per_mm for a in machine.axes]
        self.cycle = 0
        self.control = int(ControlWord.NONE)
        self._reset_pending = [False] * n
        self.counts = [0] * n                 # unwrapped encoder counts
        self.position_mm = [0.0] * n
        self.fresh = [False] * n
        self.status = [0] * n                 # latest status word of each node (StatusWord bits)
        self.codes = [0] * n                  # last D/A code written
        self._raw = [0] * n
        self._have_raw = [False] * n
        self.offset_mm = [0.0] * n            # home offset: added to every position reading
        self.cycles = 0
        self.timeouts = 0
        self.partial = 0

    # -- life cycle -------------------------------------------------------------------------------
    def start(self) -> None:
        """Bring the nodes to OPERATIONAL. Outputs stay disabled until ``enable()``."""
        self.backend.start()

    def stop(self) -> None:
        """Outputs to zero and disabled, nodes back to PRE-OPERATIONAL."""
        self.control = int(ControlWord.NONE)
        for i in range(len(self.codes)):
            self.backend.output(i, 0, self.control, self.cycle)
            self.codes[i] = 0
        self.backend.stop()

    def reset_nodes(self) -> None:
        """Reset every node to its power-on state; their boot-ups are expected, not reboots."""
        self.backend.reset()
        self.rehome()

    def enable(self) -> None:
        """Set ENABLE in every following command: the drives apply the D/A codes."""
        self.control |= int(ControlWord.ENABLE)

    def disable(self) -> None:
        """Clear ENABLE in every following command: the drives ignore the D/A codes."""
        self.control &= ~int(ControlWord.ENABLE)

    def fault_reset(self) -> None:
        """Send FAULT_RESET (a rising edge) with the next command of every axis."""
        for i in range(len(self._reset_pending)):
            self._reset_pending[i] = True

    def rehome(self) -> None:
        """Forget the encoder baseline: the next reading defines the position again (after a reboot)."""
        for i in range(len(self._have_raw)):
            self._have_raw[i] = False
        for node in self.backend.nodes:
            node.rebooted = False

    def set_home(self, axis: int, reading_mm: float, position_mm: float) -> None:
        """Home axis ``axis`` (0-based): the encoder reading ``reading_mm`` (without offset) is position
        ``position_mm``."""
        self.offset_mm[axis] = position_mm - reading_mm

    # -- the cycle --------------------------------------------------------------------------------
    def sync(self) -> int:
        """Begin the next cycle: latch every encoder now; return the SYNC counter (1..240)."""
        self.cycle = next_sync_counter(self.cycle)
        self.backend.latch(self.cycle)
        return self.cycle

    def read_feedback(self, timeout_s: float) -> FeedbackStatus:
        """Wait at most ``timeout_s`` for the encoder values of this cycle; update ``position_mm`` (mm,
        unwrapped across the int32 counter, home offset added), ``fresh`` and ``status``. A missing value
        is a status, never an exception."""
        b = self.backend
        n_fresh = b.collect(self.cycle, b.clock() + timeout_s)
        self.cycles += 1
        fb = b.feedback
        for i in range(len(fb)):
            f = fb[i]
            self.fresh[i] = f.fresh
            self.status[i] = f.status
            if not f.fresh:
                continue
            raw = f.count
            if self._have_raw[i]:
                self.counts[i] += wrap_int32(raw - self._raw[i])
            else:
                self.counts[i] = raw
                self._have_raw[i] = True
            self._raw[i] = raw
            self.position_mm[i] = (f.position_mm_exact if f.has_exact else self.counts[i] / self._cpm[i]) + self.offset_mm[i]
        if n_fresh == len(fb):
            return FeedbackStatus.FRESH
        if n_fresh == 0:
            self.timeouts += 1
            return FeedbackStatus.TIMEOUT
        self.partial += 1
        return FeedbackStatus.PARTIAL

    def volts_to_code(self, axis: int, volts: float) -> int:
        """The D/A code of ``volts`` on axis ``axis``: clamped to the D/A range (counted in ``clamped``)
        and rounded to the nearest code."""
        return self.dacs[axis].code(volts)

    @property
    def clamped(self) -> list[int]:
        """Writes clamped to the D/A range, per axis."""
        return [d.clamped for d in self.dacs]

    def write_code(self, axis: int, code: int) -> None:
        """Write D/A code ``code`` (already within the converter) for ``axis``, with the control word (and a
        pending FAULT_RESET); it takes effect at the next SYNC."""
        control = self.control
        if self._reset_pending[axis]:
            control |= CW_FAULT_RESET
            self._reset_pending[axis] = False
        self.codes[axis] = code
        self.backend.output(axis, code, control, self.cycle)

    def write_volts(self, axis: int, volts: float) -> int:
        """Write ``volts`` for ``axis`` (clamped to the D/A range and counted, rounded); return the code."""
        code = self.volts_to_code(axis, volts)
        self.write_code(axis, code)
        return code

    # -- status -----------------------------------------------------------------------------------
    def node(self, axis: int) -> NodeInfo:
        """What the backend knows of the node of ``axis`` (NMT state, heartbeat, EMCY, counters)."""
        return self.backend.nodes[axis]

    def all_in_state(self, state: NmtState) -> bool:
        """Every node reported ``state`` in its latest heartbeat."""
        return all(n.state is state for n in self.backend.nodes)

    def lost_nodes(self) -> list[int]:
        """Node ids that stopped answering (no feedback for several cycles, or no heartbeat)."""
        return [n.node_id for n in self.backend.nodes if n.lost]

    def rebooted_nodes(self) -> list[int]:
        """Node ids that sent an unexpected boot-up since the last ``rehome``."""
        return [n.node_id for n in self.backend.nodes if n.rebooted]

    def faulted_nodes(self) -> list[int]:
        """Nodes that reported a drive fault (watchdog trip) by EMCY and were not reset since."""
        return [n.node_id for n in self.backend.nodes if n.faulted]

    def service(self, duration_s: float) -> None:
        """Handle heartbeats, emergencies and boot-ups for ``duration_s`` (between cycles)."""
        self.backend.service(self.backend.clock() + duration_s)

    def bring_up(self, timeout_s: float, retry_s: float = START_RETRY_S) -> bool:
        """NMT start, sent again every ``retry_s`` (a lost frame, or a node that booted after it), until
        every node reports OPERATIONAL by heartbeat (True) or ``timeout_s`` passes (False)."""
        clock = self.backend.clock
        deadline = clock() + timeout_s
        while True:
            self.start()
            if self.wait_for_state(NmtState.OPERATIONAL, min(retry_s, max(0.0, deadline - clock()))):
                return True
            if clock() >= deadline:
                return False

    def wait_for_state(self, state: NmtState, timeout_s: float, step_s: float = 0.02) -> bool:
        """Service the bus, ``step_s`` at a time, until every node reports ``state`` by heartbeat, or
        ``timeout_s`` passes; True when they all did."""
        clock = self.backend.clock
        end = clock() + timeout_s
        while not self.all_in_state(state):
            if clock() >= end:
                return False
            self.service(min(step_s, max(0.0, end - clock())))
        return True
