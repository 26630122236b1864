"""CiA 402 homing methods as search phases over the axis's switches and index pulse.

One statement of what each method does, for both sides: the emulated drive runs it in homing
mode (``emulator/drive_motion.py``), the driver runs it itself on card nodes
(``driver/control/homing.py``).

A method is a list of phases, chosen by the state of its switch when homing starts: each phase
moves in one direction at the switch search speed (0x6099:1) or the zero search speed (0x6099:2)
until its event: a limit switch or the home switch going active or inactive, or (the last phase of
the index methods) an index pulse passed in the phase's direction. The home position is where the
last event happened: the latched index count, or the encoder count at the sample the switch
changed state (the zero search speed sets that resolution: 1 mm/s gives 1 um at 1 ms). The final
edge is always approached at the zero search speed: a method that meets it first at the switch
speed backs off and approaches again, as drives do.

* 1, 2: negative / positive limit switch, then the first index pulse after leaving it;
  17, 18 the same without the index (home = where the switch goes inactive).
* 3, 4: a positive home switch (active on the positive side of its edge), the index pulse on the
  edge's negative (3) or positive (4) side; 5, 6 a negative home switch (active on the negative
  side), index on the positive (5) or negative (6) side; 19-22 the same without the index.
* 33, 34: the first index pulse in the negative / positive direction.
* 35, 37: the current position is home; nothing moves.

A limit switch met by a method that does not search it is a homing error, as is a method
started on a switch it needs to see change.
"""

from __future__ import annotations

from enum import Enum

from driver.protocol.cia402 import DI_HOME_SWITCH as HOME_SWITCH      # 0x60FD bits (the card's status bits 8-10 alike)
from driver.protocol.cia402 import DI_NEGATIVE_LIMIT as NEGATIVE_LIMIT
from driver.protocol.cia402 import DI_POSITIVE_LIMIT as POSITIVE_LIMIT
from driver.protocol.cia402 import HomingMethod as M


class Event(Enum):
    """What a homing step waits for: a switch turning on or off, or the encoder's index pulse."""
    NEG_ON = (NEGATIVE_LIMIT, True)
    NEG_OFF = (NEGATIVE_LIMIT, False)
    POS_ON = (POSITIVE_LIMIT, True)
    POS_OFF = (POSITIVE_LIMIT, False)
    HOME_ON = (HOME_SWITCH, True)
    HOME_OFF = (HOME_SWITCH, False)
    INDEX = (0, True)

    def happened(self, inputs: int, index_seen: bool) -> bool:
        """The event is the case now: its switch bit at its level in ``inputs``, or for the index,
        ``index_seen``.
        """
        bit, level = self.value
        if not bit:
            return index_seen
        return bool(inputs & bit) is level


SWITCH, ZERO = 1, 2                       # which speed of 0x6099
Phase = tuple[int, int, Event]            # direction (+1 / -1), speed sub-index, event that ends it


def _edge_phases(method: int, inputs: int) -> list[Phase]:
    """The phases up to the final edge of methods 17-22 (and so of 1-6)."""
    home = bool(inputs & HOME_SWITCH)
    if method == M.NEGATIVE_LIMIT:
        first = [] if inputs & NEGATIVE_LIMIT else [(-1, SWITCH, Event.NEG_ON)]
        return first + [(+1, ZERO, Event.NEG_OFF)]
    if method == M.POSITIVE_LIMIT:
        first = [] if inputs & POSITIVE_LIMIT else [(+1, SWITCH, Event.POS_ON)]
        return first + [(-1, ZERO, Event.POS_OFF)]
    on, off = Event.HOME_ON, Event.HOME_OFF
    if method == M.POSITIVE_HOME_LEFT:           # edge met moving negative, switch going inactive
        return ([(-1, SWITCH, off), (+1, ZERO, on), (-1, ZERO, off)] if home
                else [(+1, SWITCH, on), (-1, ZERO, off)])
    if method == M.POSITIVE_HOME_RIGHT:          # edge met moving positive, switch going active
        return ([(-1, SWITCH, off), (+1, ZERO, on)] if home
                else [(+1, SWITCH, on), (-1, ZERO, off), (+1, ZERO, on)])
    if method == M.NEGATIVE_HOME_RIGHT:          # edge met moving positive, switch going inactive
        return ([(+1, SWITCH, off), (-1, ZERO, on), (+1, ZERO, off)] if home
                else [(-1, SWITCH, on), (+1, ZERO, off)])
    if method == M.NEGATIVE_HOME_LEFT:           # edge met moving negative, switch going active
        return ([(+1, SWITCH, off), (-1, ZERO, on)] if home
                else [(-1, SWITCH, on), (+1, ZERO, off), (-1, ZERO, on)])
    raise ValueError(f"homing method {method}: not an edge method (17-22)")


INDEX_TWINS = {M.NEGATIVE_LIMIT_INDEX: M.NEGATIVE_LIMIT, M.POSITIVE_LIMIT_INDEX: M.POSITIVE_LIMIT,
               M.POSITIVE_HOME_INDEX_LEFT: M.POSITIVE_HOME_LEFT, M.POSITIVE_HOME_INDEX_RIGHT: M.POSITIVE_HOME_RIGHT,
               M.NEGATIVE_HOME_INDEX_RIGHT: M.NEGATIVE_HOME_RIGHT, M.NEGATIVE_HOME_INDEX_LEFT: M.NEGATIVE_HOME_LEFT}
IN_PLACE = (M.CURRENT_POSITION, M.CURRENT_POSITION_OBSOLETE)
METHODS = tuple(int(m) for m in M)


def phases(method: int, inputs: int) -> list[Phase]:
    """The search phases of ``method`` (one of ``METHODS``) started with the switches at ``inputs``."""
    if method in IN_PLACE:
        return []
    if method == M.NEGATIVE_INDEX:
        return [(-1, ZERO, Event.INDEX)]
    if method == M.POSITIVE_INDEX:
        return [(+1, ZERO, Event.INDEX)]
    if method in INDEX_TWINS:
        edge = _edge_phases(int(INDEX_TWINS[method]), inputs)
        return edge + [(edge[-1][0], ZERO, Event.INDEX)]
    return _edge_phases(method, inputs)


def searched_limits(method: int) -> int:
    """The limit switches ``method`` homes on (0x60FD bits): the others are errors when met."""
    if method in (M.NEGATIVE_LIMIT, M.NEGATIVE_LIMIT_INDEX):
        return NEGATIVE_LIMIT
    if method in (M.POSITIVE_LIMIT, M.POSITIVE_LIMIT_INDEX):
        return POSITIVE_LIMIT
    return 0


class HomingStatus(Enum):
    """Statusword bits 13, 12, 10 in homing mode (CiA 402)."""
    IN_PROGRESS = (False, False, False)
    INTERRUPTED = (False, False, True)        # or not started
    ATTAINED = (False, True, False)           # home found, not yet at rest
    COMPLETED = (False, True, True)
    ERROR_MOVING = (True, False, False)
    ERROR_AT_REST = (True, False, True)
