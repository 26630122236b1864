"""The one seam between ``MotionCard`` and whatever moves the axes.

``MotionCard`` (driver/card/motion_card.py) speaks volts and millimetres; a ``CardBackend`` speaks D/A
codes and encoder counts, cycle by cycle. motioncard ships ``CanBackend`` (driver/card/can_backend.py),
which talks to the emulator - or to real CANopen servo nodes - over any python-can bus, and
``SteppedBackend`` (driver/card/stepped_backend.py), which steps in-process axes. ``MotionCard``
calls only the public template methods (``start``, ``stop``, ``reset``, ``latch``, ``collect``,
``output``, ``service``), as python-can's ``BusABC.recv`` calls ``_recv_internal``; each calls one
private hook. To retrofit another card (a PCI card with D/A converters and encoder counters, a
different fieldbus), subclass ``CardBackend`` and implement the hooks; nothing above this seam changes:

* ``_start()`` / ``_stop()`` / ``_reset()``: bring the axis I/O up (outputs live), down (outputs
  dead, zero) and back to power-on state.
* ``_latch(cycle)``: begin cycle ``cycle`` (1..240): latch every encoder now (on CAN: send SYNC);
  return the latch time on the backend clock. ``latch`` has already marked every value stale.
* ``_collect(cycle, deadline_s)``: wait, at most until ``deadline_s`` on the backend's clock, for
  the encoder values of ``cycle`` and store them in ``self.feedback[i]`` (``count``, ``status``,
  ``echo``, ``misses``, ``stamp_s``, ``fresh``); return how many axes are complete. Never block past
  the deadline; a missing value is ``fresh = False``, not an exception.
* ``_output(axis, code, control, cycle)``: write D/A code ``code`` (already clamped to the
  converter) and the control word for the cycle; it takes effect at the next latch.
* ``_service(deadline_s)``: process traffic that is not cycle data (heartbeats, emergencies,
  boot-up messages) until ``deadline_s``; update ``self.nodes`` and ``emit`` what a log should carry.

Per-tick hooks (``_latch``, ``_collect``, ``_output``) must not allocate what they can reuse, must
not log synchronously and must turn expected faults into status values.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass
from typing import Callable

from driver.protocol.ids import NmtState

EVENT_QUEUE_LENGTH = 1024


class AxisFeedback:
    """The latest encoder reading of one axis (reused every cycle)."""
    __slots__ = ("count", "status", "echo", "misses", "stamp_s", "fresh", "position_mm_exact", "has_exact")

    def __init__(self) -> None:
        self.count = 0                 # int32 encoder count as sent
        self.status = 0                # StatusWord bits
        self.echo = 0                  # SYNC counter the value belongs to
        self.misses = 0                # consecutive missed commands the node reports
        self.stamp_s = 0.0             # receive time on the backend clock
        self.fresh = False             # belongs to the cycle just latched
        self.position_mm_exact = 0.0   # exact position (emulator with quantization off)
        self.has_exact = False


class NodeInfo:
    """What the backend knows of one node beyond its cycle data."""
    __slots__ = ("node_id", "state", "last_heartbeat_s", "boot_count", "rebooted", "expect_boot", "lost",
                 "missing_cycles", "heard", "last_emcy", "emcy_count", "counters", "faulted")

    def __init__(self, node_id: int) -> None:
        self.node_id = node_id
        self.state: NmtState | None = None        # from the latest heartbeat
        self.last_heartbeat_s = float("nan")
        self.boot_count = 0
        self.rebooted = False          # an unexpected boot-up was seen and not yet acknowledged
        self.expect_boot = False       # a reset was requested: its boot-up is not a surprise
        self.lost = False              # heartbeat or feedback missing beyond the limits
        self.missing_cycles = 0        # consecutive cycles in which nothing at all came from the node
        self.heard = False             # a frame from the node arrived in the current cycle
        self.last_emcy: tuple[int, int, int, int, int] | None = None
        self.emcy_count = 0
        self.counters: tuple[int, int, int, int, int] | None = None  # malformed, missed, trips, consecutive, state
        self.faulted = False           # an emergency (EMCY) that no error reset has cleared


# inputs that stop a run ("limit": a drive reported a limit switch without saying which)
STOP_INPUT_NAMES = ("negative_limit", "positive_limit", "limit", "estop")


@dataclass(frozen=True)
class InputTrip:
    """A stop input that a node reported active (a limit switch, the E-stop): the run stops on it."""
    axis: int
    name: str                          # one of STOP_INPUT_NAMES
    count: int                         # the axis's encoder count when it was reported
    time_s: float


@dataclass(frozen=True)
class Event:
    """Something that happened on the card that a log should carry (fault, loss, boot-up, ...)."""
    time_s: float
    node_id: int
    kind: str                          # "boot_up", "emcy", "emcy_reset", "lost", "found", "state"
    detail: str


class CardBackend(ABC):
    """Base of every card backend: per-axis ``feedback``, per-node ``nodes``, the ``events`` queue and
    ``alarm``, and the template methods over the private hooks (module docstring)."""

    def __init__(self, node_ids: list[int], clock: Callable[[], float]):
        """Parameters
        ----------
        node_ids : list of int
            The node of each axis, in the machine's axis order.
        clock : callable
            The backend's clock, in seconds (``time.monotonic``; a simulated clock in tests).
        """
        self.node_ids = list(node_ids)
        self.clock = clock
        self.feedback = [AxisFeedback() for _ in node_ids]
        self.nodes = [NodeInfo(n) for n in node_ids]
        self.events: deque[Event] = deque(maxlen=EVENT_QUEUE_LENGTH)
        self.alarm = False             # a node was lost or booted unexpectedly: look at ``nodes``
        self.tripped: list[InputTrip] = []   # stop inputs reported since the scheduler last took them
        self.active_inputs: list[set[str]] = [set() for _ in node_ids]   # per axis, the stop inputs active now

    def emit(self, node_id: int, kind: str, detail: str) -> None:
        """Queue an event for the log (kinds: boot_up, emcy, emcy_reset, lost, found, state, fault,
        limit, estop); a loss, boot-up, EMCY, fault or stop input also raises ``alarm``, which the
        scheduler checks once per tick.

        Parameters
        ----------
        node_id : int
            The node it concerns (0: the card itself).
        kind : str
            One of the kinds above.
        detail : str
            One line for the log.
        """
        self.events.append(Event(self.clock(), node_id, kind, detail))
        if kind in ("lost", "boot_up", "emcy", "fault", "limit", "estop"):
            self.alarm = True

    def input_changed(self, axis: int, active: set[str] | frozenset[str]) -> None:
        """The stop inputs of ``axis`` are now ``active`` (names of STOP_INPUT_NAMES): each newly active
        one is a trip (``tripped``, an event, the alarm). Called by a backend only when they change."""
        before = self.active_inputs[axis]
        self.active_inputs[axis] = set(active)
        count = self.feedback[axis].count
        for name in STOP_INPUT_NAMES:
            if name in active and name not in before:
                self.tripped.append(InputTrip(axis, name, count, self.clock()))
                self.emit(self.node_ids[axis], "estop" if name == "estop" else "limit",
                          f"{name.replace('_', ' ')} active at encoder count {count}")

    # -- the template methods MotionCard calls -----------------------------------------------------
    def start(self) -> None:
        """Outputs live: the nodes to OPERATIONAL (they stay disabled until a command enables them)."""
        self._start()

    def stop(self) -> None:
        """Outputs dead and zero: the nodes back to PRE-OPERATIONAL."""
        self._stop()

    def reset(self) -> None:
        """Every node back to its power-on state (on CAN: NMT reset; the boot-ups are expected)."""
        self._reset()

    def latch(self, cycle: int) -> float:
        """Begin cycle ``cycle`` (1..240): mark every value stale, latch every encoder now; return the
        latch time on the backend clock."""
        for f in self.feedback:
            f.fresh = False
        return self._latch(cycle)

    def collect(self, cycle: int, deadline_s: float) -> int:
        """Wait, at most until ``deadline_s`` (backend clock), for the values of ``cycle``; return how many
        axes are complete. Late or missing values are ``fresh = False`` in ``feedback``, never an error."""
        return self._collect(cycle, deadline_s)

    def output(self, axis: int, code: int, control: int, cycle: int) -> None:
        """Write D/A code ``code`` and control word ``control`` of axis ``axis`` for cycle ``cycle``; it
        takes effect at the next latch."""
        self._output(axis, code, control, cycle)

    def service(self, deadline_s: float) -> None:
        """Handle heartbeats, emergencies and boot-ups until ``deadline_s`` (backend clock)."""
        self._service(deadline_s)

    # -- the hooks a backend implements (see the module docstring) -------------------------------
    @abstractmethod
    def _start(self) -> None: ...

    @abstractmethod
    def _stop(self) -> None: ...

    @abstractmethod
    def _reset(self) -> None: ...

    @abstractmethod
    def _latch(self, cycle: int) -> float: ...

    @abstractmethod
    def _collect(self, cycle: int, deadline_s: float) -> int: ...

    @abstractmethod
    def _output(self, axis: int, code: int, control: int, cycle: int) -> None: ...

    @abstractmethod
    def _service(self, deadline_s: float) -> None: ...

    def close(self) -> None:
        """Release the backend's resources (not the bus it was given)."""
