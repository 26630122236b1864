"""Homing: each axis's machine zero, by the driver's own sequence on card nodes, by the drive's homing
mode (6) on CiA 402 drives; both as a ``Watch`` of one scheduler run (``Scheduler(watch=...)``), so a
homing is paced, stopped (limit switch, E-stop, Ctrl-C) and logged like any run.

The axes home one after the other, in ``[axes.<n>.homing] sequence`` order (then file order). Before
homing an axis's position is the power-on one, so a homing run checks no soft limits.

* ``CardHoming`` (card nodes): the method's search phases (``driver.protocol.homing.phases``, chosen
  by the switches as the axis starts) run as moves of the axis in the 1 ms loop, each at the search
  or the latch velocity with the homing acceleration's raised-cosine ramps, over at most
  ``search_distance_mm`` / ``latch_distance_mm``. A phase ends on its event: a switch edge (the card's
  status word bits 8-10, sampled with the count at each SYNC) or an index pulse (bit 12 toggles with
  every latch; 0x2016 holds the count latched on the Z edge): the axis then stops in a controlled way
  (``Scheduler._begin_stop``) and the next phase starts from rest. The home is the latched index
  count (index methods), else the count at the last switch edge (to the latch velocity x 1 ms).
  ``apply_card_homes`` then sets each node's 0x2018 (the offset it subtracts from every count it
  reports) so that the home reads ``home_offset_mm``, and 0x2019 (homed), which the node clears when
  it boots or is reset.
* ``CardHoming`` also homes ``cia406`` axes (a CiA 401 module and CiA 406 encoders): their switches
  come in the same status bits from the module's inputs (driver/card/io_backend.py); the encoders
  latch no index pulse, so only the methods without one (``machine.model.ENCODER_HOMING_METHODS``:
  the machine loader refuses the others).
  ``apply_encoder_presets`` then writes each encoder's preset 0x6003 so that the home reads
  ``home_offset_mm``; the emulated encoder's 0x2019 says homed from then on.
* ``DriveHoming`` (CiA 402): the drive was given the method, speeds, acceleration and home offset
  by SDO (``configure_drive_homing``) and mode 6; in OPERATION ENABLED bit 4 of the controlword
  starts it, and the statusword's bits 13, 12, 10 (``HomingStatus``) say when it is done or failed.
  The drive moves itself: the run follows no reference and checks no following error.

Pure except for what the card and the backend hand over (status words, counts, SDO).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

from driver.card.configuration import POSITION_OBJECTS, u32
from driver.control.scheduler import RunStatus
from driver.motion.trajectory import ramp_profile
from driver.protocol import cia402
from driver.protocol.homing import IN_PLACE, INDEX_TWINS, SWITCH, Event, HomingStatus, phases
from driver.protocol.ids import INPUT_STATUS_SHIFT, SW_INDEX_TOGGLE
from driver.protocol.sdo import SdoAbort
from machine.errors import MotionCardError
from machine.model import HomingSpec, Machine

CARD_METHODS = (3, 4, 5, 6, 19, 20, 21, 22, 33, 34, 35, 37)   # the driver's sequence: not the limit-switch methods
INPUT_BITS = 0x7                        # status word bits 8-10 (>> 8): the 0x60FD bits of the switches
START_TICKS = 20                        # the run's first ticks at rest, before the first phase
DRIVE_EDGE_TICKS = 3                    # a drive's statusword is trusted this many ticks after bit 4 rose
HOMED_OBJECT = 0x2019                   # both profiles: 1 = homed since the node booted / was reset
OFFSET_OBJECT = 0x2018                  # card: the count offset the node subtracts
LATCH_OBJECT, LATCHES_OBJECT = 0x2016, 0x2017
EVENT_NAMES = {Event.NEG_ON: "negative limit on", Event.NEG_OFF: "negative limit off", Event.POS_ON: "positive limit on",
               Event.POS_OFF: "positive limit off", Event.HOME_ON: "home switch on", Event.HOME_OFF: "home switch off",
               Event.INDEX: "index pulse"}


@dataclass
class AxisHoming:
    """What homing one axis did (``as_dict`` for ``--json``); counts are the node's as it reported them."""
    axis: str
    node_id: int
    method: int
    ok: bool = False
    message: str = "not started"
    home_count: int | None = None           # machine zero: the encoder count (power-on counting) that reads home_offset_mm
    switch_count: int | None = None         # where the last switch edge was seen
    index_count: int | None = None          # the index pulse latched as home
    position_mm: float | None = None        # where the axis reads after homing (machine coordinates)
    start_tick: int = 0
    end_tick: int = 0
    duration_s: float = 0.0
    phases: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        """The axis's homing for JSON and the log."""
        return {k: getattr(self, k) for k in ("axis", "node_id", "method", "ok", "message", "home_count", "switch_count",
                                              "index_count", "position_mm", "duration_s", "phases")}


def homing_order(machine: Machine, axes: list[str] | None = None) -> list[int]:
    """The indices of the axes to home (``axes`` by name, default all), by ``sequence`` then file order.
    Errors name the axis without a ``[axes.<n>.homing]`` table or not in the machine."""
    names = machine.axis_names
    chosen = list(names) if not axes else axes
    for name in chosen:
        if name not in names:
            raise MotionCardError(f"axis {name!r}: the machine has {', '.join(names)}")
        if machine.axis(name).homing is None:
            raise MotionCardError(f"axis {name}: the machine file has no [axes.{name}.homing] table (method, velocities, "
                                  "home offset): it cannot be homed")
    return sorted((names.index(n) for n in dict.fromkeys(chosen)), key=lambda i: (machine.axes[i].homing.sequence, i))


def search_move(rest_mm: list[float], axis: int, direction: int, speed_mm_s: float, distance_mm: float,
                accel_mm_s2: float, period_s: float) -> np.ndarray:
    """A rest-to-rest move of ``axis`` from ``rest_mm`` in ``direction`` (+1 / -1) at ``speed_mm_s`` over
    at most ``distance_mm``, raised-cosine ramps at ``accel_mm_s2``, the other axes held (ticks, axes)."""
    s, _ = ramp_profile(distance_mm, speed_mm_s, accel_mm_s2, period_s, hold_s=0.05)
    rows = np.tile(np.asarray(rest_mm, float), (s.size, 1))
    rows[:, axis] += direction * s
    return rows


class _AxesInTurn:
    """What both watches share: the card, the axes still to home (``queue``, in order) and one
    ``AxisHoming`` per axis (``results``)."""

    soft_limits = False

    def __init__(self, card, order: list[int]):
        self.card = card
        self.machine = card.machine
        self.period_s = card.machine.period_s
        self.queue = list(order)
        self.results = [AxisHoming(card.machine.axes[i].name, card.backend.node_ids[i], card.machine.axes[i].homing.method)
                        for i in order]


class CardHoming(_AxesInTurn):
    """The driver's homing sequence on card nodes, a ``Watch`` (module docstring)."""

    following_error = True

    def __init__(self, card, order: list[int]):
        for i in order:
            spec = card.machine.axes[i]
            if spec.homing.method not in CARD_METHODS:
                raise MotionCardError(f"axis {spec.name}: homing method {spec.homing.method} (a limit-switch method) is not "
                                      f"in the driver's card sequence; card nodes home with {', '.join(map(str, CARD_METHODS))}")
        super().__init__(card, order)
        self._result: AxisHoming | None = None
        self.axis = -1
        self.plan: list = []                # phases left for the current axis
        self.phase = None                   # (direction, speed, event) being searched
        self.armed_from = START_TICKS       # events count from this tick (the phase's move has begun)
        self.toggle = False
        self.started = False

    def check(self, k: int):
        """The ``Watch`` check at tick ``k``: a controlled stop when the searched switch or index event has
        happened.
        """
        if k < self.armed_from:
            return None
        if not self.started:                # at rest after the bring-up: start the first axis
            self.started = True
            return RunStatus.COMPLETED, "homing: start", {"reason": "homing"}, True
        phase = self.phase
        if phase is None:
            return None
        i = self.axis
        card = self.card
        if not card.fresh[i]:
            return None
        status = card.status[i]
        event = phase[2]
        seen = bool(status & SW_INDEX_TOGGLE) != self.toggle
        if not event.happened((status >> INPUT_STATUS_SHIFT) & INPUT_BITS, seen):
            return None
        count, position = card.counts[i], card.position_mm[i]
        what = EVENT_NAMES[event]
        self._result.phases.append({"event": what, "tick": k, "count": count, "position_mm": position})
        if event is not Event.INDEX:
            self._result.switch_count = count
        self.phase = None
        return (RunStatus.COMPLETED, f"homing {self._result.axis}: {what} at {position:.4f} mm (count {count}, tick {k})",
                {"reason": "homing", "axis": self._result.axis, "event": what}, True)

    def next_reference(self, rest_mm: list[float], start_tick: int):
        """The ``Watch``'s next reference from ``rest_mm`` at ``start_tick``: the next search move of the
        axis being homed, the next axis's, or None when every axis is done.
        """
        while True:
            if self.plan:
                direction, speed, event = self.phase = self.plan.pop(0)
                h = self.machine.axes[self.axis].homing
                v = (h.search_velocity_mm_min if speed == SWITCH else h.latch_velocity_mm_min) / 60.0
                distance = h.search_distance_mm if speed == SWITCH else h.latch_distance_mm
                self.toggle = bool(self.card.status[self.axis] & SW_INDEX_TOGGLE)
                self.armed_from = start_tick
                return search_move(rest_mm, self.axis, direction, v, distance, h.acceleration_mm_s2, self.period_s)
            if self._result is not None:    # the current axis found its last event
                self._finish(start_tick)
            if not self.queue:
                return None
            self.axis = self.queue.pop(0)
            self._result = self.results[len(self.results) - len(self.queue) - 1]
            self._result.start_tick = start_tick
            method = self.machine.axes[self.axis].homing.method
            inputs = (self.card.status[self.axis] >> INPUT_STATUS_SHIFT) & INPUT_BITS
            try:
                self.plan = phases(method, inputs)
            except ValueError as exc:
                self._result.message = str(exc)
                return None
            if not self.plan:               # 35, 37: here is home
                self._result.phases.append({"event": "current position", "tick": start_tick,
                                            "count": self.card.counts[self.axis],
                                            "position_mm": self.card.position_mm[self.axis]})

    def _finish(self, tick: int) -> None:
        r = self._result
        r.end_tick = tick
        r.duration_s = (tick - r.start_tick) * self.period_s
        r.ok = True
        r.message = "home found"
        if not r.phases or r.phases[-1]["event"] != EVENT_NAMES[Event.INDEX]:
            r.home_count = r.phases[-1]["count"] if r.phases else None
        self._result = None

    def unfinished(self, ticks: int) -> None:
        """After the run: an axis whose phase ran out of distance (or was stopped) did not home."""
        r, phase = self._result, self.phase
        if r is not None and not r.ok:
            r.end_tick = ticks
            r.duration_s = (ticks - r.start_tick) * self.period_s
            if phase is not None:
                h = self.machine.axes[self.axis].homing
                distance = h.search_distance_mm if phase[1] == SWITCH else h.latch_distance_mm
                r.message = (f"no {EVENT_NAMES[phase[2]]} within {distance:g} mm moving "
                             f"{'positive' if phase[0] > 0 else 'negative'} (search_distance_mm / latch_distance_mm)")


def _read_int(backend, axis: int, index: int, signed: bool = True) -> int:
    try:
        data = backend.sdo_upload(axis, index, 0, timeout_s=0.5)
    except SdoAbort as e:
        raise MotionCardError(f"node {backend.node_ids[axis]}: reading 0x{index:04X}: {e}") from None
    if data is None:
        raise MotionCardError(f"node {backend.node_ids[axis]} does not answer SDO (0x{index:04X})")
    return int.from_bytes(data[:4].ljust(4, b"\0"), "little", signed=signed)


def _write(backend, axis: int, index: int, sub: int, fmt: str, value: int) -> None:
    try:
        ok = backend.sdo_download(axis, index, sub, struct.pack(fmt, value), timeout_s=0.5)
    except SdoAbort as e:
        raise MotionCardError(f"node {backend.node_ids[axis]}: writing 0x{index:04X}:{sub} = {value}: {e}") from None
    if not ok:
        raise MotionCardError(f"node {backend.node_ids[axis]}: no SDO answer writing 0x{index:04X}:{sub}")


def apply_card_homes(backend, machine: Machine, watch: CardHoming) -> None:
    """After a card homing run (nodes in PRE-OPERATIONAL): each homed axis's home count (the latched index,
    read from 0x2016, for index methods), its node's new count offset 0x2018 (so that the home reads
    home_offset_mm) and 0x2019 = 1; the result gets the position the node reports then."""
    for r in watch.results:
        if not r.ok:
            continue
        axis = machine.axis_names.index(r.axis)
        spec = machine.axes[axis]
        old = _read_int(backend, axis, OFFSET_OBJECT)
        if spec.homing.method not in IN_PLACE and (spec.homing.method in INDEX_TWINS or spec.homing.method in (33, 34)):
            r.index_count = _read_int(backend, axis, LATCH_OBJECT)
            r.home_count = r.index_count
        zero = old + r.home_count                                  # in counts from power-on
        offset = zero - round(spec.homing.home_offset_mm * spec.counts_per_mm)
        _write(backend, axis, OFFSET_OBJECT, 0, "<i", offset)
        _write(backend, axis, HOMED_OBJECT, 0, "<B", 1)
        r.home_count = zero
        if r.index_count is not None:
            r.index_count += old
        if r.switch_count is not None:
            r.switch_count += old
        for p in r.phases:
            p["count"] += old
        r.position_mm = _read_int(backend, axis, 0x2010) / spec.counts_per_mm


PRESET_OBJECT, POSITION_VALUE_OBJECT = 0x6003, POSITION_OBJECTS["cia406"]      # CiA 406
STANDSTILL_READS = 20                   # reads of 0x6004 that may pass before two agree


def _standstill_count(backend, axis: int) -> int:
    """The encoder's position value once two reads in a row agree (the axis at rest after the run)."""
    last = _read_int(backend, axis, POSITION_VALUE_OBJECT)
    for _ in range(STANDSTILL_READS):
        now = _read_int(backend, axis, POSITION_VALUE_OBJECT)
        if now == last:
            return now
        last = now
    raise MotionCardError(f"node {backend.node_ids[axis]}: the position value 0x6004 still changes after "
                          f"{STANDSTILL_READS} reads: the axis is not at rest, no preset written")


def apply_encoder_presets(backend, machine: Machine, watch: CardHoming) -> None:
    """After a homing run of cia406 axes (nodes in PRE-OPERATIONAL): each homed axis's encoder gets the
    preset 0x6003 that makes its home read home_offset_mm (the axis at rest: where it stands now, less
    the home, plus the offset, in counts); the result gets the position the encoder reports then.
    Counts in the result are the encoder's before the preset."""
    for r in watch.results:
        if not r.ok:
            continue
        axis = machine.axis_names.index(r.axis)
        spec = machine.axes[axis]
        here = _standstill_count(backend, axis)
        preset = here - r.home_count + round(spec.homing.home_offset_mm * spec.counts_per_mm)
        _write(backend, axis, PRESET_OBJECT, 0, "<I", preset & 0xFFFFFFFF)
        reads = _read_int(backend, axis, POSITION_VALUE_OBJECT)
        if reads != preset:
            r.ok, r.message = False, (f"the encoder reads {reads} counts after its preset was set to {preset} "
                                      "(0x6003 / 0x6004)")
        r.position_mm = reads / spec.counts_per_mm


def drive_homing_timeout_s(h: HomingSpec) -> float:
    """How long a drive may take to home: room for every search the method can make (each distance at
    its velocity, twice), plus 5 s."""
    return 2 * (h.search_distance_mm / (h.search_velocity_mm_min / 60.0)
                + 3 * h.latch_distance_mm / (h.latch_velocity_mm_min / 60.0)) + 5.0


class DriveHoming(_AxesInTurn):
    """CiA 402 drives homing themselves (mode 6), one after the other, a ``Watch`` (module docstring)."""

    following_error = False

    def __init__(self, card, order: list[int]):
        super().__init__(card, order)
        self.backend = card.backend
        self._n = 0
        self.axis = -1
        self.started_at = 0
        self.timeout_ticks = 0

    def check(self, k: int):
        """The ``Watch`` check at tick ``k``: start each drive's own homing (mode 6) in turn and end the
        run when every one has finished or failed.
        """
        backend = self.backend
        if self.axis < 0:
            if k < START_TICKS or not all(s is cia402.DriveState.OPERATION_ENABLED for s in backend.drive_states):
                return None
            return self._next(k)
        i = self.axis
        if k - self.started_at < DRIVE_EDGE_TICKS or not self.card.fresh[i]:
            return None
        word = backend.statuswords[i]
        state = HomingStatus((bool(word & cia402.SW_HOMING_ERROR), bool(word & cia402.SW_HOMING_ATTAINED),
                              bool(word & cia402.SW_TARGET_REACHED)))
        r = self.results[self._n - 1]
        if state in (HomingStatus.ERROR_MOVING, HomingStatus.ERROR_AT_REST):
            return self._fail(r, k, "the drive reported a homing error (statusword bit 13)")
        if state is HomingStatus.INTERRUPTED and k - self.started_at > 50:
            return self._fail(r, k, "the drive's homing was interrupted (statusword bits 13, 12, 10 = 0, 0, 1)")
        if k - self.started_at > self.timeout_ticks:
            return self._fail(r, k, f"not done within {self.timeout_ticks * self.period_s:.0f} s")
        if state is not HomingStatus.COMPLETED:
            return None
        backend.homing_start[i] = False
        r.ok, r.message, r.end_tick = True, "homing completed (statusword bits 12 and 10)", k
        r.duration_s = (k - r.start_tick) * self.period_s
        r.position_mm = self.card.position_mm[i]
        return self._next(k)

    def _next(self, k: int):
        if not self.queue:
            return RunStatus.COMPLETED, "homing: every axis done", {"reason": "homing"}, False
        self.axis = i = self.queue.pop(0)
        r = self.results[self._n]
        self._n += 1
        r.start_tick = self.started_at = k
        self.timeout_ticks = int(math.ceil(drive_homing_timeout_s(self.card.machine.axes[i].homing) / self.period_s))
        self.backend.homing_start[i] = True
        return None

    def _fail(self, r: AxisHoming, k: int, message: str):
        self.backend.homing_start[self.axis] = False
        r.message, r.end_tick = message, k
        r.duration_s = (k - r.start_tick) * self.period_s
        return RunStatus.HOMING_FAILED, f"homing {r.axis}: {message}", {"reason": "homing", "axis": r.axis}, False

    def unfinished(self, ticks: int) -> None:
        """After a run of ``ticks`` that ended early: mark the homings that were started and not finished."""
        for r in self.results:
            if not r.ok and r.message == "not started" and r.start_tick:
                r.message = "stopped before the drive was done"


def configure_drive_homing(backend, machine: Machine, order: list[int]) -> None:
    """Before a CiA 402 homing run (PRE-OPERATIONAL): method 0x6098, speeds 0x6099:1/2 (inc/s), acceleration
    0x609A (inc/s^2), home offset 0x607C (inc), all from ``[axes.<n>.homing]``, and mode 6 (0x6060)."""
    for i in order:
        spec = machine.axes[i]
        h, cpm = spec.homing, spec.counts_per_mm
        for index, sub, fmt, value in ((0x6098, 0, "<b", h.method),
                                       (0x6099, 1, "<I", max(1, round(h.search_velocity_mm_min / 60.0 * cpm))),
                                       (0x6099, 2, "<I", max(1, round(h.latch_velocity_mm_min / 60.0 * cpm))),
                                       (0x609A, 0, "<I", max(1, round(h.acceleration_mm_s2 * cpm))),
                                       (0x607C, 0, "<i", round(h.home_offset_mm * cpm)),
                                       (0x6060, 0, "<b", int(cia402.Mode.HOMING))):
            _write(backend, i, index, sub, fmt, value)


def finish_drive_homes(backend, machine: Machine, watch: DriveHoming) -> None:
    """After a CiA 402 homing run: each homed drive's 0x2019 must say homed, and the machine zero in
    encoder counts is 0x6063 (internal, power-on counting) - 0x6064 (machine) + the home offset."""
    for r in watch.results:
        if not r.ok:
            continue
        axis = machine.axis_names.index(r.axis)
        spec = machine.axes[axis]
        internal, actual = _read_int(backend, axis, 0x6063), _read_int(backend, axis, 0x6064)
        r.home_count = internal - actual + round(spec.homing.home_offset_mm * spec.counts_per_mm)
        r.position_mm = actual / spec.counts_per_mm
        if not read_homed(backend, axis):
            r.ok, r.message = False, "the drive finished homing but its 0x2019 does not say homed"


def read_homed(backend, axis: int) -> bool | None:
    """0x2019 of ``axis``'s node: homed since it booted or was reset (None: the node has no such object)."""
    try:
        data = backend.sdo_upload(axis, HOMED_OBJECT, 0, timeout_s=0.5)
    except SdoAbort:
        return None
    return None if data is None else bool(u32(data))


def unhomed_axes(backend, machine: Machine) -> list[str]:
    """The axes whose node does not say it was homed since it booted (or cannot say), with why."""
    out = []
    for i, a in enumerate(machine.axes):
        homed = read_homed(backend, i)
        if homed is None:
            out.append(f"{a.name} (node {a.node_id} has no 0x2019 homed flag)")
        elif not homed:
            out.append(a.name)
    return out
